"""A full disk under a training cluster (issue 35): the learner goes on, retries with backoff, and reports it.

``RUN_DIR/checkpoints`` is a 64 KiB tmpfs, too small for one checkpoint, so every write fails with ENOSPC while the
logs, metrics and recordings beside it go on. Mid-run the tmpfs goes away (the space is back): the next retry
writes, and the run reaches its budget with a final checkpoint. Needs root's ``mount`` (skipped elsewhere)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.run.checkpoints import find_checkpoint, verify_checkpoint
from services.run.cluster import free_port
from tests.test_cluster import SETS

ROOT = Path(__file__).resolve().parents[1]


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


def test_a_learner_on_a_full_disk_trains_on_and_checkpoints_once_there_is_room(tmp_path: Path) -> None:
    run_dir = tmp_path / "full"
    ckpts = run_dir / "checkpoints"
    if not _mount_tmpfs(ckpts, "64k"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    mounted = True
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--actors", "1",
            "--max-env-steps", "3000", "--seed", "0", "--run-dir", str(run_dir), "--router",
            f"tcp/127.0.0.1:{free_port()}", "--no-progress", "--stall-timeout", "120", *SETS,
            "--set", "system.checkpoint_every_s=2"]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = run_dir / "logs" / "learner-0.log"
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and log.read_text().count("checkpoint failed") >= 2:
                break
            time.sleep(0.5)
        text = log.read_text() if log.exists() else ""
        assert text.count("checkpoint failed") >= 2, text[-3000:]
        assert "No space left on device" in text and "training goes on" in text
        assert proc.poll() is None, "the learner's cluster stopped on a full disk"
        subprocess.run(["umount", "-l", str(ckpts)], check=True)  # the space is back
        mounted = False
        out_s, err_s = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            proc.kill()
        if mounted:
            subprocess.run(["umount", "-l", str(ckpts)])
    assert proc.returncode == 0, out_s[-2000:] + err_s[-2000:]
    out = json.loads(out_s[out_s.index("{"):])
    assert out["reason"] == "budget" and out["learner"]["env_steps"] >= 3000
    assert out["learner"]["counters"].get("checkpoint_failed", 0) >= 2  # reported in its status
    newest = find_checkpoint(run_dir, "latest")
    assert verify_checkpoint(newest) is None
    assert json.loads((newest / "state.json").read_text())["env_steps"] >= 3000  # the final one, written
    assert "restarted" not in (run_dir / "logs" / "learner-0.log").read_text()


def test_a_serial_run_trains_on_when_a_checkpoint_write_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The serial runner's periodic checkpoints take the same schedule as the learner's: a write the disk refuses
    (here the first three, ENOSPC) is an alarm in the metrics, training goes on, and the next write that succeeds
    is a normal checkpoint; the run reaches its budget with its final one."""
    import errno

    from services.run import serial
    from services.run.runio import read_metrics
    from tests.test_trainer import make_cfg, train

    real, calls = serial.save_checkpoint, {"n": 0}

    def full_disk_at_first(*args: object, **kw: object) -> Path:
        calls["n"] += 1
        if calls["n"] <= 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*args, **kw)

    monkeypatch.setattr(serial, "save_checkpoint", full_disk_at_first)
    run_dir = tmp_path / "run"
    train(run_dir, make_cfg(steps=600), checkpoint_every_s=0)  # one due after every episode, retries at once
    alarms = [r for r in read_metrics(run_dir / "metrics.jsonl")
              if r.get("event") == "alarm" and r["counter"] == "checkpoint_failed"]
    assert len(alarms) == 3 and "No space left" in alarms[0]["message"]
    assert calls["n"] > 4  # the writes after the failures, and the final one
    final = find_checkpoint(run_dir, "latest")
    assert verify_checkpoint(final) is None and int(final.name.split("-")[1]) >= 600
