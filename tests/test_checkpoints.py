"""Checkpoints survive kills, damage and mistakes (issue 10, part 3): a manifest with sha256 per file,
fallback to the newest valid checkpoint, no delete before rename, refusal of a changed config or of
a fresh start over checkpoints, a final checkpoint on SIGTERM, and kill -9 at random moments."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from bench.faults import WRITER  # the same writer the 50-kill benchmark runs
from services.run.checkpoints import (
    CheckpointError,
    CheckpointSchedule,
    clean_stale,
    config_diff,
    find_checkpoint,
    guard_fresh_start,
    load_checkpoint,
    resume_checkpoint,
    save_checkpoint,
    verify_checkpoint,
)
from services.run.runio import read_metrics

ROOT = Path(__file__).resolve().parents[1]


def _save(run_dir: Path, steps: int, buffer: bool = True) -> Path:
    tensors = {"w": torch.full((64, 64), float(steps))}
    extra = {"buffer.npz": lambda p: np.savez_compressed(p, x=np.arange(steps, steps + 5000))} if buffer else None
    return save_checkpoint(run_dir, tensors, {"env_steps": steps}, extra=extra, config={"seed": 0, "lr": 1e-3})


def test_round_trip_with_manifest_and_buffer(tmp_path: Path) -> None:
    ckpt = _save(tmp_path, 100)
    assert sorted(p.name for p in ckpt.iterdir()) == ["buffer.npz", "config.json", "manifest.json",
                                                      "model.safetensors", "state.json"]
    manifest = json.loads((ckpt / "manifest.json").read_text())["files"]
    assert set(manifest) == {"buffer.npz", "config.json", "model.safetensors", "state.json"}
    assert verify_checkpoint(ckpt) is None
    tensors, state = load_checkpoint(find_checkpoint(tmp_path))
    assert state["env_steps"] == 100 and float(tensors["w"][0, 0]) == 100.0
    assert not list((tmp_path / "checkpoints").glob(".ckpt-*"))  # no temporary left behind


@pytest.mark.parametrize("damage", ["bitflip", "truncate", "empty", "delete_buffer"])
def test_damaged_latest_falls_back_to_the_newest_valid(tmp_path: Path, damage: str) -> None:
    _save(tmp_path, 100)
    newest = _save(tmp_path, 200)
    target = newest / ("buffer.npz" if damage in ("truncate", "delete_buffer") else "model.safetensors")
    data = bytearray(target.read_bytes())
    if damage == "bitflip":
        data[len(data) // 2] ^= 0x10
        target.write_bytes(bytes(data))
    elif damage == "truncate":
        target.write_bytes(bytes(data[: len(data) // 2]))
    elif damage == "empty":
        target.write_bytes(b"")
    else:
        target.unlink()
    reason = verify_checkpoint(newest)
    assert reason is not None and newest.name in reason
    notes: list[str] = []
    assert find_checkpoint(tmp_path, note=notes.append).name == "ckpt-000000100"
    assert len(notes) == 1 and "ckpt-000000200" in notes[0] and "using ckpt-000000100" in notes[0]
    with pytest.raises(CheckpointError, match="cannot be used"):
        load_checkpoint(newest)
    with pytest.raises(CheckpointError, match="cannot be used"):
        find_checkpoint(tmp_path, str(newest))


def test_latest_naming_a_missing_directory_and_no_valid_checkpoint(tmp_path: Path) -> None:
    _save(tmp_path, 100)
    (tmp_path / "checkpoints" / "latest").write_text("ckpt-000000300\n")  # a kill between delete and rename
    assert find_checkpoint(tmp_path).name == "ckpt-000000100"
    (tmp_path / "checkpoints" / "ckpt-000000100" / "state.json").write_text("{")
    with pytest.raises(CheckpointError, match="no valid checkpoint"):
        find_checkpoint(tmp_path)
    with pytest.raises(FileNotFoundError):
        find_checkpoint(tmp_path / "elsewhere")


def test_a_checkpoint_from_before_manifests_is_still_read(tmp_path: Path) -> None:
    ckpt = _save(tmp_path, 100)
    (ckpt / "manifest.json").unlink()
    (ckpt / "config.json").unlink()
    assert verify_checkpoint(ckpt) is None
    notes: list[str] = []
    assert resume_checkpoint(tmp_path, "latest", {"seed": 1}, note=notes.append) == ckpt
    assert "cannot be compared" in notes[0]
    (ckpt / "buffer.npz").write_bytes((ckpt / "buffer.npz").read_bytes()[:100])
    assert "buffer.npz" in (verify_checkpoint(ckpt) or "") or "BadZipFile" in (verify_checkpoint(ckpt) or "")


def test_rewriting_the_same_checkpoint_never_deletes_first(tmp_path: Path) -> None:
    first = _save(tmp_path, 100)
    again = _save(tmp_path, 100)
    assert first == again and verify_checkpoint(again) is None
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["ckpt-000000100", "latest"]


def test_only_the_newest_two_are_kept_and_stale_temporaries_are_cleaned(tmp_path: Path) -> None:
    root = tmp_path / "checkpoints"
    for steps in (100, 200, 300):
        _save(tmp_path, steps, buffer=False)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = root / f".ckpt-000000400.tmp{int(dead.stdout)}"
    stale.mkdir()
    mine = root / f".ckpt-000000500.tmp{os.getppid()}"  # a live process's temporary stays
    mine.mkdir()
    assert clean_stale(root) == [stale]
    assert mine.exists()
    assert sorted(p.name for p in root.glob("ckpt-*")) == ["ckpt-000000200", "ckpt-000000300"]


def test_config_diff_and_resume_refusal(tmp_path: Path) -> None:
    saved = {"seed": 0, "run": "a", "max_env_steps": 10, "low": {"lr": 1e-3, "hidden": [256, 256]}}
    assert config_diff(saved, {**saved, "new_field": 1, "run": "b", "max_env_steps": 20}) == []
    assert config_diff(saved, {**saved, "low": {"lr": 3e-4, "hidden": (256, 256)}}) == ["low.lr: 0.001 → 0.0003"]
    _save(tmp_path, 100)
    with pytest.raises(CheckpointError, match=r"another configuration:\n  lr: 0.001 → 0.01"):
        resume_checkpoint(tmp_path, "latest", {"seed": 0, "lr": 1e-2})
    notes: list[str] = []
    assert resume_checkpoint(tmp_path, "latest", {"seed": 0, "lr": 1e-2}, force=True, note=notes.append)
    assert "--force" in notes[0]


def test_fresh_start_over_checkpoints_is_refused_or_moves_them_aside(tmp_path: Path) -> None:
    assert guard_fresh_start(tmp_path, fresh=False) is None  # nothing there yet
    _save(tmp_path, 100)
    (tmp_path / "metrics.jsonl").write_text("{}\n")
    with pytest.raises(CheckpointError, match="--resume latest"):
        guard_fresh_start(tmp_path, fresh=False)
    dest = guard_fresh_start(tmp_path, fresh=True)
    assert dest == tmp_path / "previous-1"
    assert (dest / "checkpoints" / "ckpt-000000100").is_dir() and (dest / "metrics.jsonl").exists()
    assert not (tmp_path / "checkpoints").exists()


def test_kill_9_at_random_moments_always_leaves_a_valid_newest_checkpoint(tmp_path: Path) -> None:
    """20 kill -9s of a process that writes checkpoints back to back (bench/faults.py runs 50)."""
    rng = np.random.default_rng(0)
    for k in range(20):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE,
                                text=True)
        time.sleep(float(rng.uniform(1.5, 3.0)))
        os.kill(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=10)
        done = [int(x) for x in out.split()]
        if not done:
            continue
        ckpt = find_checkpoint(tmp_path)
        _t, state = load_checkpoint(ckpt)
        # the newest completed write (or one begun after it and completed before the kill) survives
        assert state["env_steps"] >= done[-1], (k, state, done[-1])
        assert verify_checkpoint(ckpt) is None


def test_sigterm_on_a_serial_run_writes_a_final_checkpoint(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    sets = ["env_kwargs.max_episode_steps=50", "pretrain.episodes=2", "phi.round0_steps=20",
            "value.pretrain_steps=20", "plan.min_pool_episodes=2", "explore.hl_warmup_episodes=2",
            "system.checkpoint_every_s=1000", "eval.every=100000"]
    argv = [sys.executable, "-m", "services.cli", "train", "--serial", "--max-env-steps", "100000", "--run-dir",
            str(run_dir), "--no-progress", "--save-buffer", *[a for s in sets for a in ("--set", s)]]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        m = run_dir / "metrics.jsonl"
        if m.exists() and sum(r.get("kind") == "train" for r in read_metrics(m)) >= 3:
            break
        time.sleep(0.5)
    else:
        proc.kill()
        pytest.fail("the run did not reach 3 training episodes")
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out[-2000:]
    ckpt = find_checkpoint(run_dir)
    _t, state = load_checkpoint(ckpt)
    assert state["phase"] == "train" and state["env_steps"] >= 200 and (ckpt / "buffer.npz").is_file()
    # the run directory now refuses a fresh start, and resumes
    # a refusal at start-up; generous timeout: once (1 in 4 CI runs) it took > 60 s on a loaded machine
    again = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert again.returncode == 2 and "--resume latest" in again.stdout


def test_a_full_disk_leaves_no_partial_copy_and_the_schedule_retries_with_backoff(tmp_path: Path) -> None:
    """issue 35: a checkpoint the disk refuses (ENOSPC, a read-only file system) must not stop a learner. The
    write leaves no temporary copy behind, the role goes on, and the next try comes after 5, 10, 20 … s, capped
    at the period; the first success returns to the period."""
    import errno

    def full(path: Path) -> None:
        path.write_bytes(b"x" * 1000)
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    tensors, state = {"w": torch.zeros(3)}, {"env_steps": 100}
    with pytest.raises(OSError):
        save_checkpoint(tmp_path, tensors, state, extra={"buffer.npz": full})
    assert list((tmp_path / "checkpoints").iterdir()) == []  # no .tmp directory left taking the space

    now = [0.0]
    schedule = CheckpointSchedule(60.0, first_retry_s=5.0, clock=lambda: now[0])
    warnings: list[str] = []
    outcome = iter([False, False, False, False, False, True])

    def write() -> None:
        if not next(outcome):
            raise OSError(errno.ENOSPC, "No space left on device")

    waits = []
    for _ in range(6):
        now[0] = schedule.next_at
        assert schedule.due()
        start = now[0]
        schedule.attempt(write, warnings.append)
        waits.append(schedule.next_at - start)
    assert waits == [5.0, 10.0, 20.0, 40.0, 60.0, 60.0]  # the last one after the success: the plain period
    assert schedule.failures == 0 and schedule.last_error is None and len(warnings) == 5
    assert "No space left on device" in warnings[0] and "training goes on" in warnings[0]


def test_a_checkpoint_without_its_manifest_and_with_non_finite_weights_is_passed_over(tmp_path: Path) -> None:
    """issue 35: with manifest.json deleted, an overwritten checkpoint loaded silently and the learner then logged
    "non-finite weights; checkpoint skipped" forever. Without a manifest a NaN weight makes it unusable, and
    ``latest`` falls back to the newest one that is."""
    from safetensors.torch import load_file, save_file

    good = _save(tmp_path, 100)
    bad = _save(tmp_path, 200)
    (bad / "manifest.json").unlink()
    tensors = load_file(str(bad / "model.safetensors"))
    name = next(k for k, v in tensors.items() if v.is_floating_point())
    tensors[name] = torch.full_like(tensors[name], float("nan"))
    save_file(tensors, str(bad / "model.safetensors"))
    assert "non-finite weights" in (verify_checkpoint(bad) or "")
    notes: list[str] = []
    assert find_checkpoint(tmp_path, "latest", note=notes.append) == good
    assert any("non-finite" in n for n in notes)
