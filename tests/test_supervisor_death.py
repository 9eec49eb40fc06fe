"""kill -9 of ``lesc train`` (issue 35): its roles used to train on unsupervised while the run directory's lock
was released, so a ``--resume latest`` ran beside them and two learners wrote one ``checkpoints/``. Now every role
gets SIGTERM when the supervisor dies (``PR_SET_PDEATHSIG``), writes its final checkpoint and exits, and the lock
(handed to every role) holds until the last of them has: a resume meanwhile is refused."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.run.checkpoints import find_checkpoint
from services.run.cluster import free_port
from services.run.runio import RunDirInUse, run_dir_busy, run_dir_lock
from tests.test_cluster import alive
from tests.test_trainer import FAST

ROOT = Path(__file__).resolve().parents[1]


def _start_time(pid: int) -> int | None:
    """Field 22 of /proc/PID/stat (clock ticks after boot): which process holds ``pid`` now."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None


def test_kill_9_of_lesc_train_ends_its_roles_and_keeps_the_lock_until_they_have(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--actors", "1",
            "--max-env-steps", "100000", "--seed", "0", "--router", f"tcp/127.0.0.1:{free_port()}",
            "--run-dir", str(run_dir), "--no-progress", *[a for f in FAST for a in ("--set", f)]]
    sup = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           start_new_session=True)
    pids: dict[str, int] = {}
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:  # up and past pretraining: the learner has episodes to checkpoint
            if (run_dir / "cluster.json").exists() and (run_dir / "metrics.jsonl").exists() and \
                    '"kind": "train"' in (run_dir / "metrics.jsonl").read_text():
                pids = {k: v for k, v in json.loads((run_dir / "cluster.json").read_text())["pids"].items()}
                break
            assert sup.poll() is None, "lesc train ended early"
            time.sleep(0.5)
        assert pids, "the cluster never reached its train phase"
        starts = {k: _start_time(p) for k, p in pids.items()}  # a pid reused by a newer process is not the role
        os.kill(sup.pid, signal.SIGKILL)
        sup.wait(timeout=10)
        t0 = time.monotonic()
        with pytest.raises(RunDirInUse), run_dir_lock(run_dir):  # the roles hold the lock: no second trainer ...
            pass
        def running() -> dict[str, int]:
            return {k: p for k, p in pids.items() if alive(p) and _start_time(p) == starts[k]}

        while running():
            assert time.monotonic() - t0 < 60, running()
            time.sleep(0.2)
        while run_dir_busy(run_dir):  # a process whose main thread is a zombie may still be closing its files
            assert time.monotonic() - t0 < 60, "the lock outlived the roles"
            time.sleep(0.05)
        assert find_checkpoint(run_dir) is not None  # the learner's final checkpoint, written on the SIGTERM
        log = (run_dir / "logs" / "learner-0.log").read_text()
        assert "final checkpoint at" in log
    finally:
        for p in [sup.pid, *pids.values()]:
            if alive(p):
                os.kill(p, signal.SIGKILL)


def test_a_cluster_resume_with_nothing_to_resume_is_refused(tmp_path: Path) -> None:
    """issue 35: `lesc train --resume latest` on an empty run directory started a fresh cluster without a word
    (the serial runner refused); now both refuse, before any process starts."""
    run_dir = tmp_path / "empty"
    r = subprocess.run([sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0",
                        "--run-dir", str(run_dir), "--resume", "latest", "--no-progress"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120, env={**os.environ, "COLUMNS": "200"})
    assert r.returncode == 2 and "no checkpoint" in r.stdout, r.stdout + r.stderr
    assert not (run_dir / "cluster.json").exists()
