"""Checkpoints that survive a kill at any moment (docs/algorithm.md §5.15, issue 10).

A checkpoint is a directory ``checkpoints/ckpt-<env_steps>/`` holding ``model.safetensors``,
``state.json``, optionally ``buffer.npz`` and ``config.json``, and a ``manifest.json`` with the sha256
and size of every other file. It is written in this order, so a kill at any point leaves the newest
complete checkpoint loadable:

1. every file goes into a temporary sibling directory (``.ckpt-….tmp<pid>``), is fsynced, and is hashed;
2. the manifest is written last, then the directory is renamed into place (an older copy of the same
   name is moved aside first and deleted only after the rename, never before);
3. ``checkpoints/latest`` is replaced atomically; older checkpoints beyond ``keep`` are deleted.

Loading verifies the manifest. ``find_checkpoint(run_dir, "latest")`` takes the checkpoint ``latest``
names if it verifies, and otherwise the newest one that does, saying why. Checkpoints written before
manifests existed are accepted when their files parse. Tensors go through safetensors, counters through
JSON; nothing is pickled.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

__all__ = ["CheckpointError", "config_diff", "find_checkpoint", "load_checkpoint", "save_checkpoint",
           "verify_checkpoint"]

MANIFEST = "manifest.json"
Writer = Callable[[Path], None]


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used, with a message meant for a person."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    _fsync(tmp)
    os.replace(tmp, path)
    _fsync(path.parent)


def clean_stale(root: Path) -> list[Path]:
    """Remove temporary and set-aside directories left by processes that no longer run."""
    removed = []
    for p in root.glob(".ckpt-*"):
        pid = p.name.rsplit(".tmp", 1)[-1] if ".tmp" in p.name else p.name.rsplit(".old", 1)[-1]
        if pid.isdigit() and int(pid) != os.getpid() and _pid_alive(int(pid)):
            continue
        shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def save_checkpoint(run_dir: Path, tensors: dict[str, torch.Tensor], state: dict[str, Any], keep: int = 2,
                    extra: dict[str, Writer] | None = None, config: dict[str, Any] | None = None) -> Path:
    """Write ``ckpt-<env_steps>`` (see the module docstring) and return its path.

    ``extra`` maps file names to writers, e.g. ``{"buffer.npz": replay.save_npz}``; ``config`` is the
    resolved configuration, kept so a resume can tell what changed."""
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    clean_stale(root)
    name = f"ckpt-{int(state['env_steps']):09d}"
    tmp = root / f".{name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        _write_files(tmp, tensors, state, extra, config)
    except BaseException:  # a full or read-only disk: leave no half-written copy taking the space
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    final = root / name
    aside = root / f".{name}.old{os.getpid()}"
    if final.exists():
        shutil.rmtree(aside, ignore_errors=True)
        os.replace(final, aside)
    os.replace(tmp, final)
    _fsync(root)
    _write_text(root / "latest", name + "\n")
    shutil.rmtree(aside, ignore_errors=True)
    for old in sorted(p for p in root.glob("ckpt-*") if p.is_dir())[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def _write_files(tmp: Path, tensors: dict[str, torch.Tensor], state: dict[str, Any], extra: dict[str, Writer] | None,
                 config: dict[str, Any] | None) -> None:
    """Every file of one checkpoint into ``tmp``, fsynced and hashed, the manifest last."""
    try:
        save_file({k: v.contiguous() for k, v in tensors.items()}, str(tmp / "model.safetensors"))
    except SafetensorError as exc:  # safetensors reports a full disk as its own error, not an OSError
        raise OSError(f"writing model.safetensors: {exc}") from exc
    (tmp / "state.json").write_text(json.dumps(state, default=int))
    if config is not None:
        (tmp / "config.json").write_text(json.dumps(config, sort_keys=True))
    for fname, write in (extra or {}).items():
        write(tmp / fname)
    files = {}
    for f in sorted(tmp.iterdir()):
        _fsync(f)
        files[f.name] = {"sha256": _sha256(f), "bytes": f.stat().st_size}
    (tmp / MANIFEST).write_text(json.dumps({"files": files}, indent=1))
    _fsync(tmp / MANIFEST)
    _fsync(tmp)


class CheckpointSchedule:
    """When a long-lived role writes its periodic checkpoint, and what it does when the disk refuses.

    A checkpoint is due every ``every_s`` seconds. A write that fails with an ``OSError`` (disk full, read-only
    file system, a vanished directory) does not stop the role: the error is logged and counted, and the next try
    comes after a backoff that doubles from ``first_retry_s`` up to ``every_s``; the first write that succeeds
    returns to the plain period. ``failures`` (in a row) and ``last_error`` are what the role reports."""

    def __init__(self, every_s: float, first_retry_s: float = 5.0, clock: Callable[[], float] | None = None) -> None:
        self.every_s, self.first_retry_s = float(every_s), float(first_retry_s)
        self.clock = clock or time.monotonic
        self.next_at = self.clock() + self.every_s
        self.failures = 0
        self.last_error: str | None = None

    def due(self) -> bool:
        return self.clock() >= self.next_at

    def attempt(self, write: Callable[[], Any], warn: Callable[[str], None]) -> bool:
        """Run ``write``; True if it succeeded. An ``OSError`` is caught, reported through ``warn`` and retried."""
        try:
            write()
        except OSError as exc:
            self.failures += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            wait = min(self.every_s, self.first_retry_s * 2 ** (self.failures - 1))
            self.next_at = self.clock() + wait
            warn(f"checkpoint failed ({self.last_error}); training goes on, next try in {wait:.0f} s "
                 f"({self.failures} in a row)")
            return False
        self.failures, self.last_error = 0, None
        self.next_at = self.clock() + self.every_s
        return True


def verify_checkpoint(path: Path) -> str | None:
    """None if the checkpoint at ``path`` is complete and intact, else the reason it is not."""
    path = Path(path)
    if not path.is_dir():
        return f"{path} does not exist"
    for need in ("model.safetensors", "state.json"):
        if not (path / need).is_file():
            return f"{path.name} has no {need}"
    manifest = path / MANIFEST
    if manifest.is_file():
        try:
            files = json.loads(manifest.read_text())["files"]
        except (ValueError, KeyError, TypeError) as exc:
            return f"{path.name}: unreadable manifest ({exc})"
        for fname, meta in files.items():
            f = path / fname
            if not f.is_file():
                return f"{path.name}: {fname} is missing"
            if f.stat().st_size != meta.get("bytes"):
                return f"{path.name}: {fname} has {f.stat().st_size} bytes, the manifest says {meta.get('bytes')}"
            if _sha256(f) != meta.get("sha256"):
                return f"{path.name}: {fname} does not match its sha256 (the file was changed or damaged)"
        return None
    # written before manifests (or with its manifest deleted): accept it if every file parses and every weight is
    # finite, which is all a checkpoint the learner writes can hold (it never saves non-finite weights)
    try:
        json.loads((path / "state.json").read_text())
        bad_tensors = [k for k, v in load_file(str(path / "model.safetensors")).items()
                       if v.is_floating_point() and not bool(torch.isfinite(v).all())]
        if bad_tensors:
            return f"{path.name} has no manifest and non-finite weights ({', '.join(sorted(bad_tensors)[:3])})"
        if (path / "buffer.npz").exists():
            with zipfile.ZipFile(path / "buffer.npz") as z:
                bad = z.testzip()
            if bad is not None:
                return f"{path.name}: buffer.npz member {bad} is damaged"
    except (ValueError, OSError, SafetensorError, zipfile.BadZipFile) as exc:
        return f"{path.name}: {type(exc).__name__}: {exc}"
    return None


def find_checkpoint(run_dir: Path, which: str = "latest", note: Callable[[str], None] | None = None) -> Path:
    """``latest`` (the pointer, else the newest valid checkpoint) or an explicit checkpoint directory.

    Raises FileNotFoundError when there is none at all and :class:`CheckpointError` when none is valid;
    ``note`` hears about each damaged checkpoint that was passed over."""
    if which != "latest":
        p = Path(which)
        if not p.exists():
            raise FileNotFoundError(f"no checkpoint at {p}")
        reason = verify_checkpoint(p)
        if reason:
            raise CheckpointError(f"checkpoint {p} cannot be used: {reason}")
        return p
    root = Path(run_dir) / "checkpoints"
    pointer = root / "latest"
    named = root / pointer.read_text().strip() if pointer.is_file() else None
    candidates = sorted((p for p in root.glob("ckpt-*") if p.is_dir()), reverse=True)
    if named is not None and named in candidates:
        candidates.remove(named)
    if named is not None:
        candidates.insert(0, named)
    if not candidates:
        raise FileNotFoundError(f"no checkpoint in {root}")
    reasons = []
    for p in candidates:
        reason = verify_checkpoint(p)
        if reason is None:
            if reasons and note is not None:
                note(f"passed over {'; '.join(reasons)}; using {p.name}")
            return p
        reasons.append(reason)
    raise CheckpointError(f"no valid checkpoint in {root}: " + "; ".join(reasons))


def load_checkpoint(path: Path, verify: bool = True) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """(tensors, state) of the checkpoint at ``path``, verified first unless ``verify=False``."""
    path = Path(path)
    if verify and (reason := verify_checkpoint(path)):
        raise CheckpointError(f"checkpoint {path} cannot be used: {reason}")
    try:
        return load_file(str(path / "model.safetensors")), json.loads((path / "state.json").read_text())
    except (ValueError, OSError, SafetensorError) as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read: {type(exc).__name__}: {exc}") from None


def saved_config(path: Path) -> dict[str, Any] | None:
    """The resolved configuration a checkpoint was written with (None for checkpoints older than that)."""
    f = Path(path) / "config.json"
    return json.loads(f.read_text()) if f.is_file() else None


def config_diff(saved: dict[str, Any], current: dict[str, Any], prefix: str = "",
                ignore: tuple[str, ...] = ("max_env_steps", "run")) -> list[str]:
    """Dotted keys present in both configurations with different values, as ``key: saved → current``.

    Keys only one side has (a field added by a newer version of lesc) are not differences; nor are
    ``ignore`` (a longer budget is how a run is continued)."""
    out = []
    for k in sorted(set(saved) & set(current)):
        key = f"{prefix}{k}"
        if key in ignore:
            continue
        a, b = saved[k], current[k]
        if isinstance(a, dict) and isinstance(b, dict):
            out += config_diff(a, b, key + ".", ignore)
        elif (list(a) if isinstance(a, tuple) else a) != (list(b) if isinstance(b, tuple) else b):
            out.append(f"{key}: {a!r} → {b!r}")
    return out


def resume_checkpoint(run_dir: Path, which: str, config: dict[str, Any], force: bool = False,
                      note: Callable[[str], None] | None = None) -> Path:
    """The checkpoint to resume from, refusing one whose configuration differs unless ``force``."""
    ckpt = find_checkpoint(run_dir, which, note)
    saved = saved_config(ckpt)
    if saved is None:
        if note is not None:
            note(f"{ckpt.name} predates saved configs: its configuration cannot be compared")
        return ckpt
    diff = config_diff(saved, config)
    if diff and not force:
        raise CheckpointError(f"{ckpt} was written with another configuration:\n  " + "\n  ".join(diff)
                              + "\npass --force to resume it with the new one")
    if diff and note is not None:
        note("resuming with a changed configuration (--force): " + "; ".join(diff))
    return ckpt


def guard_fresh_start(run_dir: Path, fresh: bool) -> Path | None:
    """Refuse to start a run from zero in a run directory that holds checkpoints, unless ``fresh``:
    then the old checkpoints, metrics and run record move to ``previous-<n>/`` (nothing is deleted) and that
    directory is returned."""
    root = Path(run_dir) / "checkpoints"
    existing = sorted(p.name for p in root.glob("ckpt-*") if p.is_dir()) if root.is_dir() else []
    if not existing:
        return None
    if not fresh:
        raise CheckpointError(f"{run_dir} already holds checkpoints (newest {existing[-1]}): pass --resume latest "
                              f"to continue that run, or --fresh to start over (the old files are kept aside)")
    n = 1
    while (Path(run_dir) / f"previous-{n}").exists():
        n += 1
    dest = Path(run_dir) / f"previous-{n}"
    dest.mkdir()
    for name in ("checkpoints", "metrics.jsonl", "run.json"):
        if (Path(run_dir) / name).exists():
            os.replace(Path(run_dir) / name, dest / name)
    return dest
