"""Run directories: the resolved config, ``metrics.jsonl``, and atomic checkpoints (docs/algorithm.md §5.15).

Checkpoints (``checkpoints/ckpt-<env_steps>/``) are written, verified and found by
:mod:`services.run.checkpoints`, re-exported here. Nothing is pickled.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import yaml

from lesc_core.config import ConfigError, RunConfig, resolve_config
from lesc_core.roles.ratios import update_ratios
from services.run.checkpoints import (  # noqa: F401 - re-exported: the run directory's checkpoint API
    CheckpointError,
    find_checkpoint,
    load_checkpoint,
    save_checkpoint,
)


class RunDirInUse(OSError):
    """Another trainer holds the run directory's lock."""


@contextlib.contextmanager
def run_dir_lock(run_dir: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``<run_dir>/.lock`` (``fcntl.flock``) while training, so that two
    trainers (a campaign started twice, a resume beside a live run) never write one run directory. The
    kernel drops the lock when the process ends, however it ends: no stale lock survives a kill -9.
    Raises :class:`RunDirInUse` (an ``OSError``) naming the holder's pid."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    f = (run_dir / ".lock").open("a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "pid unknown"
        f.close()
        raise RunDirInUse(f"{run_dir} is in use by another trainer ({holder}); stop it first, or use another "
                          f"--run-dir") from None
    try:
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}\n")
        f.flush()
        _HELD.append(f.fileno())
        yield
    finally:
        _HELD.remove(f.fileno())
        f.close()  # closing the descriptor releases the lock (once every role that inherited it has exited too)


_HELD: list[int] = []


def held_lock_fds() -> tuple[int, ...]:
    """The descriptors of the run-directory locks this process holds: ``lesc train`` hands them to its roles
    (``pass_fds``), so the lock holds until the last role has exited, even when ``lesc train`` itself was
    killed with SIGKILL (issue 35: a ``--resume latest`` could start beside its still-running roles)."""
    return tuple(_HELD)


def run_dir_busy(run_dir: Path) -> bool:
    """True while a trainer holds ``run_dir``'s lock (:func:`run_dir_lock`); probes without keeping it."""
    lock = Path(run_dir) / ".lock"
    if not lock.exists():
        return False
    with lock.open("a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f, fcntl.LOCK_UN)
    return False


def run_dir_holder(run_dir: Path) -> int | None:
    """The pid of the trainer holding ``run_dir`` (written into its lock file), or None when none holds it."""
    if not run_dir_busy(run_dir):
        return None
    text = (Path(run_dir) / ".lock").read_text().split()
    return int(text[1]) if len(text) == 2 and text[0] == "pid" and text[1].isdigit() else None


def run_id_of(name: str) -> str:
    """The run id ``lesc train`` gives a run directory named ``name``: [A-Za-z0-9_-] kept, anything else ``-``."""
    return "".join(ch if ch.isalnum() or ch in "_-" else "-" for ch in name) or "run"


def load_config_file(path: Path | None) -> dict[str, Any]:
    """A JSON, YAML or TOML file as a dict (empty for None); unreadable files raise ConfigError."""
    if path is None:
        return {}
    try:
        text = Path(path).read_text()
        if path.suffix == ".json":
            data = json.loads(text)
        elif path.suffix == ".toml":
            import tomllib

            data = tomllib.loads(text)
        else:
            data = yaml.safe_load(text)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read config file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping")
    data.pop("config_hash", None)  # written beside a resolved config; derived, not an input
    return data


def build_config(config_file: Path | None, overrides: list[str] | None,
                 warn: Callable[[str], None] | None = None, **top: Any) -> RunConfig:
    return resolve_config(load_config_file(config_file), overrides, warn=warn, **top)


def write_config(run_dir: Path, cfg: RunConfig) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    data = cfg.model_dump(mode="json")
    data["config_hash"] = cfg.config_hash()
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(data, sort_keys=False))


def read_run_config(run_dir: Path) -> RunConfig:
    data = yaml.safe_load((Path(run_dir) / "config.yaml").read_text())
    data.pop("config_hash", None)
    return RunConfig.model_validate(data)


def home_relative(text: str | Path) -> str:
    """``text`` with this user's home directory written ``~``: how a result file names a run directory, so that it
    holds no machine's path and the command in it reruns anywhere."""
    return str(text).replace(str(Path.home()), "~")


def atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def progress_line(rec: dict[str, Any]) -> str | None:
    """One log line for a metrics record that marks progress: an event (``fit_done``, ``phi_commit``,
    ``freeze``, ``done``, ``resume``, ``alarm``, ``malformed`` …), an evaluation, or the learner's update
    statistics (env steps, updates); None for the rest (actor episodes, liveliness)."""
    steps = rec.get("env_steps")
    at = f" at {steps:,} env steps" if isinstance(steps, int) else ""
    event = rec.get("event")
    if event is not None and not str(event).startswith("alive_"):
        keep = ("phi_version", "reason", "counter", "message", "key", "checkpoint", "updates_low", "validation")
        extra = ", ".join(f"{k} {rec[k]}" for k in keep if k in rec)
        return f"{event}{at}" + (f" ({extra})" if extra else "")
    if rec.get("role") == "evaluator" and "eval" in rec:
        rate = rec.get("eval_success_rate", rec.get("validation_success_rate"))
        return f"eval {rec['eval']}: success {rate:.2f}{at}"
    if rec.get("role") == "learner" and "updates" in rec and event is None:
        return f"train{at}, {int(rec['updates']):,} updates"
    return None


class MetricsWriter:
    """Appends one flat JSON object per line; every record gets ``time`` and a default ``role``. With
    ``tensorboard`` (the default) the numeric fields also go to ``tensorboard/<role>-<id>/`` beside it.
    With ``log``, records that mark progress (:func:`progress_line`) also go to that logger, events and
    evaluations each, the learner's update statistics at most every ``log_every_s``."""

    def __init__(self, path: Path, role: str = "learner", ident: str = "0", tensorboard: bool = True,
                 log: logging.Logger | None = None, log_every_s: float = 10.0) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = path.open("a", buffering=1)
        self._lock = threading.Lock()
        self.role, self.ident = role, ident
        self.last: dict[str, dict[str, Any]] = {}
        self._log, self._log_every_s, self._last_log = log, log_every_s, -1e9
        self._tb = None
        if tensorboard:
            from services.recording.tensorboard_sink import TensorBoardSink

            self._tb = TensorBoardSink(path.parent / "tensorboard" / f"{role}-{ident}")

    def __call__(self, record: dict[str, Any]) -> None:
        rec = {"time": time.time(), "role": self.role, "id": self.ident, **record}
        with self._lock:
            self._f.write(json.dumps(rec, default=float) + "\n")
            if self._tb is not None:
                self._tb(rec)
        self.last[str(rec.get("event") or rec["role"])] = rec
        if self._log is not None:
            self._log_progress(rec)

    def _log_progress(self, rec: dict[str, Any]) -> None:
        line = progress_line(rec)
        if line is None:
            return
        periodic = line.startswith("train")
        now = time.monotonic()
        if periodic and now - self._last_log < self._log_every_s:
            return
        if periodic:
            self._last_log = now
        (self._log.warning if rec.get("event") in ("alarm", "malformed") else self._log.info)(line)

    def close(self) -> None:
        self._f.close()
        if self._tb is not None:
            self._tb.close()


def read_metrics(path: Path, *, replayed: bool = False) -> list[dict[str, Any]]:
    """The records of a ``metrics.jsonl`` in file order, skipping a torn last line.

    A serial run killed after its newest checkpoint runs the steps past it again on ``--resume``: the file then
    holds that span twice, first as the lost run wrote it. Unless ``replayed``, each ``resume`` event at env
    step S drops the earlier records with ``env_steps`` > S, so curves and window means count every step once.
    """
    out: list[dict[str, Any]] = []
    for line in Path(path).read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a torn last line of a killed process
        if not replayed and rec.get("event") == "resume" and isinstance(rec.get("env_steps"), int):
            out = [r for r in out if not r.get("env_steps", 0) > rec["env_steps"]]
        out.append(rec)
    return out


def achieved_ratios(run_dir: Path, cfg: RunConfig) -> dict[str, float]:
    """Each component's updates per env step over the run, over its configured ratio (1.0 = exact), from the
    newest checkpoint: low, V and π_h over the train phase, RND over every step (docs/algorithm.md §3.11). The low count
    is the low learner's own (``low/checkpoints``) in a split run."""
    state = json.loads((find_checkpoint(run_dir) / "state.json").read_text())
    if (run_dir / "low" / "checkpoints").exists():
        low = json.loads((find_checkpoint(run_dir / "low") / "state.json").read_text())
        state["updates"]["low"] = low["updates_low"]
    trained = max(state["env_steps"] - state["train_start"], 1)
    u = state["updates"]
    steps = {"train": trained, "start": max(state["env_steps"], 1)}
    return {key: u.get(key, 0) / steps[r.since] / r.utd for key, r in update_ratios(cfg).items()}


def run_outputs(run_dir: Path) -> dict[str, Any]:
    """What a finished run leaves for its user: the reported evaluation curve (``[env_steps, success]``, from
    ``metrics.jsonl``) and where its files are. Added to ``lesc train``'s final summary."""
    run_dir = Path(run_dir)
    rows = read_metrics(run_dir / "metrics.jsonl") if (run_dir / "metrics.jsonl").exists() else []
    curve = [[int(r["env_steps"]), float(r["eval_success_rate"])] for r in rows
             if r.get("role") == "evaluator" and r.get("eval") == "report"]
    where = {"metrics": run_dir / "metrics.jsonl", "checkpoints": run_dir / "checkpoints",
             "recordings": run_dir / "recordings", "tensorboard": run_dir / "tensorboard", "logs": run_dir / "logs",
             "credentials": run_dir / "auth"}
    return {"eval_curve": curve, "files": {k: str(v) for k, v in where.items() if v.exists()}}

