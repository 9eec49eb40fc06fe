"""Trainer processes for a list of run entries: launch or resume each, keep ``jobs`` busy, stop them all.

``lesc_lab/campaign.py`` (the whole campaign, from ``lesc_lab/campaign.yaml``) and ``lesc_lab/learn.py`` (one setting's
presets × seeds) both run their entries through :func:`run_all`. An entry is a dict with ``dir`` (relative to
the root), ``env``, ``preset``, ``seed``, ``steps`` and optional ``args``, ``eval_episodes``, ``fork``,
``resume_force``, ``retired`` and ``parked``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console

from services.run.runio import read_metrics, run_dir_busy, run_dir_holder

ROOT = Path(__file__).resolve().parents[1]


def finished(run_dir: Path, steps: int) -> bool:
    """The run ended at a budget of at least ``steps``: a raised budget (the issue's "2M if not solved by 1M")
    makes a finished run unfinished again, and the next campaign resumes it from its last checkpoint."""
    m = run_dir / "metrics.jsonl"
    return m.exists() and done_at(read_metrics(m), steps)


def done_at(rows: list[dict[str, Any]], steps: int) -> bool:
    """A ``done`` event at ``steps`` env steps or later among a run's metrics ``rows``."""
    return any(r.get("event") == "done" and int(r.get("env_steps", 0)) >= steps for r in rows)


def launch(run_dir: Path, env: str, preset: str, seed: int, steps: int, extra: list[str],
           eval_episodes: int = 50, fork: Path | None = None, force: bool = False,
           nice: int = 0) -> subprocess.Popen[bytes]:
    """``lesc train --serial`` with the buffer in every checkpoint, resumed from ``latest`` if one exists.

    ``fork``: a checkpoint directory of another run. A run directory without checkpoints first gets a copy
    of it (so the run no longer depends on the source), then resumes from it: an A/B that branches two
    variants from one training state. ``force``: resume although the settings differ from the checkpoint's
    (an entry whose settings were changed on purpose, e.g. an option added before it could act). ``nice``: run
    the trainer at that lower priority (:func:`spawn`)."""
    if fork is not None and not any((run_dir / "checkpoints").glob("ckpt-*")):
        if not (fork / "state.json").is_file():
            raise FileNotFoundError(f"fork source {fork} is not a checkpoint directory")
        shutil.copytree(fork, run_dir / "checkpoints" / fork.name)
        (run_dir / "checkpoints" / "latest").write_text(fork.name)
    argv = [sys.executable, "-m", "services.cli", "train", "--serial", "--env", env, "--preset", preset,
            "--seed", str(seed), "--max-env-steps", str(steps), "--run-dir", str(run_dir), "--no-progress",
            "--save-buffer", "--eval-episodes", str(eval_episodes), *extra]
    if any((run_dir / "checkpoints").glob("ckpt-*")):  # find_checkpoint falls back past a damaged latest
        argv += ["--resume", "latest"]
        latest = run_dir / "checkpoints" / "latest"
        if force or (fork is not None and latest.is_file() and latest.read_text().strip() == fork.name):
            argv += ["--force"]  # the branch's own settings differ from its source's by design
    run_dir.mkdir(parents=True, exist_ok=True)
    return spawn(argv, run_dir.parent / f"{run_dir.name}.log", nice)


def spawn(argv: list[str], log_path: Path, nice: int = 0) -> subprocess.Popen[bytes]:
    """``argv`` in its own session (a Ctrl-C at the terminal reaches only the campaign, which stops each trainer
    once), its output appended to ``log_path``.

    ``nice`` > 0 lowers its priority, so that a low-priority entry leaves a core to the others or to interactive
    work. Two knobs, because with the kernel's ``sched_autogroup`` on (Debian's default) a nice value ranks a
    thread only within its session's group, and each trainer is a session of its own: every thread gets the nice
    value (``nice -n``, inherited by the threads torch starts) and the trainer's group gets it too
    (``/proc/PID/autogroup``, where the kernel has one)."""
    if nice < 0:
        raise ValueError(f"nice={nice}: only lower priorities (>= 0) are taken")
    prefix = ["nice", "-n", str(nice)] if nice else []
    with Path(log_path).open("ab") as log:
        proc = subprocess.Popen([*prefix, *argv], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    if nice:
        with contextlib.suppress(OSError):  # no autogroup in this kernel, or the trainer is already gone
            Path(f"/proc/{proc.pid}/autogroup").write_text(str(min(nice, 19)))
    return proc


def progress_of(run_dir: Path, budget: int) -> tuple[int, str]:
    """(env steps reached, state) of one run directory; "finished" only at a budget of at least ``budget``."""
    m = run_dir / "metrics.jsonl"
    if not m.exists():
        return 0, "not started"
    rows = read_metrics(m)
    steps = max((int(r.get("env_steps", 0)) for r in rows), default=0)
    return steps, "finished" if done_at(rows, budget) else "unfinished"


def recent_rate(rows: list[dict[str, Any]], window_s: float = 1800.0) -> float | None:
    """Env steps per second over the last ``window_s`` seconds of wall time that the run logged (None with fewer
    than two timed lines in that window, or none at all)."""
    timed = [(float(r["time"]), int(r["env_steps"])) for r in rows if "time" in r and "env_steps" in r]
    if not timed:
        return None
    t_end = timed[-1][0]
    window = [(t, s) for t, s in timed if t >= t_end - window_s]
    if len(window) < 2 or window[-1][0] <= window[0][0]:
        return None
    return (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])


def pending(plan: list[dict[str, Any]], root: Path, named: Sequence[str] = ()) -> list[dict[str, Any]]:
    """The entries a run would start or resume, in plan order: not retired, not parked unless ``named`` holds
    their exact ``dir``, not finished at their budget."""
    return [r for r in plan if not r.get("retired") and (not r.get("parked") or r["dir"] in named)
            and not finished(root / r["dir"], int(r["steps"]))]


STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class _StopFlag:
    """The campaign's SIGTERM / SIGINT handler: it only notes the signal (raising inside ``launch`` could leave
    a trainer started but untracked); the loop stops its trainers at its next poll."""

    def __init__(self) -> None:
        self.signal: str | None = None

    def __call__(self, signum: int, _frame: object) -> None:
        self.signal = signal.Signals(signum).name


class Adopted:
    """A trainer this campaign did not start (one left running by an earlier campaign) that holds an entry's run
    directory: it fills a slot until it releases the directory, and a stop signals it like the campaign's own."""

    def __init__(self, run_dir: Path, pid: int | None) -> None:
        self.run_dir, self.pid, self.returncode = run_dir, pid, None

    def poll(self) -> int | None:
        if self.returncode is None and not run_dir_busy(self.run_dir):
            self.returncode = 0  # its exit status is its own parent's to read
        return self.returncode

    def _send(self, sig: signal.Signals) -> None:
        if self.pid is not None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # it exited meanwhile
                pass

    def terminate(self) -> None:
        self._send(signal.SIGTERM)

    def kill(self) -> None:
        self._send(signal.SIGKILL)

    def wait(self, timeout: float | None = None) -> int:
        deadline = time.monotonic() + (timeout if timeout is not None else float("inf"))
        while self.poll() is None:
            if time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f"pid {self.pid}", timeout or 0.0)
            time.sleep(0.2)
        return 0


def run_all(plan: list[dict[str, Any]], root: Path, jobs: int, console: Console, named: Sequence[str] = (),
            reload: Callable[[], list[dict[str, Any]]] | None = None, stop_timeout_s: float = 900.0,
            poll_s: float = 5.0, default_nice: int = 0) -> None:
    """Keep ``jobs`` trainers busy on the pending entries, in plan order, until none is left.

    ``reload`` (the plan file read again) is consulted whenever a slot is free, so entries added, parked or
    retired while the campaign runs take effect without a restart; a plan that fails to load is reported and
    the last good one kept. An entry runs at most once per campaign (a trainer that exits early is not
    restarted in a loop). A run directory that a trainer already holds (one left by an earlier campaign) is
    :class:`Adopted`: it fills a slot until it is released. SIGTERM or SIGINT stops the campaign as one command:
    each running trainer gets SIGTERM, writes its checkpoint with the buffer and is waited for
    (``stop_timeout_s`` each). An entry's ``nice`` (else ``default_nice``) sets its trainer's priority
    (:func:`spawn`)."""
    started: set[str] = set()
    queue = pending(plan, root, named)
    running: list[tuple[subprocess.Popen[bytes] | Adopted, dict[str, Any]]] = []
    stop = _StopFlag()
    old = {sig: signal.signal(sig, stop) for sig in STOP_SIGNALS}
    try:
        while stop.signal is None:
            if reload is not None and len(running) < jobs:
                try:
                    plan = reload()
                except (SystemExit, OSError) as exc:  # reload reports a bad plan as SystemExit
                    console.print(f"the plan did not load again, keeping the last one: {exc}")
                queue = [r for r in pending(plan, root, named) if r["dir"] not in started]
            while queue and len(running) < jobs and stop.signal is None:
                r = queue.pop(0)
                rd = root / r["dir"]
                started.add(r["dir"])
                if run_dir_busy(rd):  # left running by an earlier campaign: it keeps its slot, we wait for it
                    running.append((Adopted(rd, run_dir_holder(rd)), r))
                    console.print(f"wait for {r['dir']}: a trainer already holds it (pid {running[-1][0].pid})")
                    continue
                console.print(f"start {r['dir']} ({progress_of(rd, int(r['steps']))[0]:,} of {r['steps']:,} "
                              "steps so far)")
                proc = launch(rd, r["env"], r["preset"], int(r["seed"]), int(r["steps"]), list(r.get("args", [])),
                              int(r.get("eval_episodes", 50)), root / r["fork"] if r.get("fork") else None,
                              force=bool(r.get("resume_force")), nice=int(r.get("nice", default_nice)))
                running.append((proc, r))
            if not running:  # nothing left to start either
                break
            time.sleep(poll_s)
            for proc, r in list(running):
                if proc.poll() is not None:
                    reached = progress_of(root / r["dir"], int(r["steps"]))[0]
                    console.print(f"{r['dir']} exited {proc.returncode} at {reached:,} steps")
                    running.remove((proc, r))
        if stop.signal is not None:
            console.print(f"{stop.signal}: stopping {len(running)} trainer(s); each writes a checkpoint with its "
                          "buffer")
            for proc, _r in running:
                proc.terminate()
            for proc, r in running:
                try:
                    proc.wait(stop_timeout_s)
                except subprocess.TimeoutExpired:
                    console.print(f"{r['dir']} did not stop in {stop_timeout_s:.0f} s; killed (it resumes from its "
                                  "last checkpoint)")
                    proc.kill()
                    proc.wait()
                console.print(f"{r['dir']} stopped ({proc.returncode}) at "
                              f"{progress_of(root / r['dir'], int(r['steps']))[0]:,} steps")
            raise SystemExit(0)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


