"""``lesc train --serial``: learner, planner, one actor and the evaluator in one process.

The roles are the same classes the distributed processes run, wired through the in-memory
transport and interleaved deterministically (one actor episode, then one learner pump), so
the same seed gives the same run.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from lesc_core.config import RunConfig
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.roles.planner import Planner
from lesc_core.wire.transport import InMemoryTransport
from services.run.checkpoints import (
    CheckpointSchedule,
    guard_fresh_start,
    load_checkpoint,
    resume_checkpoint,
    save_checkpoint,
)
from services.run.provenance import record_start
from services.run.runio import MetricsWriter, write_config


class Terminated(BaseException):
    """SIGTERM arrived: the run stops after a final checkpoint. A BaseException, like KeyboardInterrupt, so the
    ``except Exception`` guards that keep a bad message from stopping the learner, planner or actor cannot
    swallow it (a SIGTERM that landed inside a planner query was once lost that way)."""


class StopRequest:
    """The SIGTERM / Ctrl-C handler of a serial run.

    While ``defer`` is set (an actor episode and the learner pump after it, in the ``train`` phase) the first
    signal only sets ``requested``: the loop stops at the next episode boundary, where a checkpoint resumes the
    run exactly. Anywhere else (pre-training, the ``fit`` phase, an evaluation), and at a second signal, it
    raises :class:`Terminated` at once."""

    def __init__(self) -> None:
        self.requested = False
        self.defer = False

    def __call__(self, _signum: int, _frame: Any) -> None:
        if self.defer and not self.requested:
            self.requested = True
            return
        raise Terminated


class RunClock:
    """Wall-clock and CPU seconds (all of this process's threads) a run has spent since env step
    ``from_env_steps``, summed over its starts: the checkpoint keeps it (``state["run_clock"]``), so a resumed run
    goes on counting; a run resumed from a checkpoint without one counts from there."""

    def __init__(self, wall_s: float = 0.0, cpu_s: float = 0.0, from_env_steps: int = 0) -> None:
        self.wall_s, self.cpu_s, self.from_env_steps = float(wall_s), float(cpu_s), int(from_env_steps)
        self._t0, self._c0 = time.monotonic(), time.process_time()

    def now(self) -> dict[str, float | int]:
        return {"wall_s": self.wall_s + time.monotonic() - self._t0,
                "cpu_s": self.cpu_s + time.process_time() - self._c0, "clock_from_env_steps": self.from_env_steps}


class SerialRun:
    """The roles of a serial run, wired through one in-memory transport, and the steps of its run: resume, the
    train loop (one actor episode, then one learner pump; the evaluations at their milestones) and checkpoints.
    Built in a fixed order after seeding torch and NumPy, since the networks draw from their generators."""

    def __init__(self, cfg: RunConfig, run_dir: Path, console: Console, save_buffer: bool = False) -> None:
        self.cfg, self.run_dir, self.console, self.save_buffer = cfg, run_dir, console, save_buffer
        torch.set_num_threads(cfg.torch_threads)
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)
        self.metrics = MetricsWriter(run_dir / "metrics.jsonl")
        self.tx = InMemoryTransport()
        self.learner = Learner(cfg, self.tx, metrics=self.metrics, serial=True)
        self.planner = Planner(cfg, self.tx)
        self.planner.serve()
        self.actor = Actor(cfg, self.tx, "actor-0", 0)
        self.evaluator = Actor(cfg, self.tx, "evaluator-0", 99)
        self.next_eval = self.eval_after(self.learner.env_steps)
        self.last_eval = float("nan")
        self.t_start = time.monotonic()  # the train loop's start (``train`` sets it)
        self.clock = RunClock()

    def eval_after(self, env_steps: int) -> int:
        """The first evaluation milestone past ``env_steps`` (every ``eval.every`` steps)."""
        return (env_steps // self.cfg.eval.every + 1) * self.cfg.eval.every

    def resume(self, which: str, force: bool = False) -> None:
        """Restore the learner (and its buffer, if checkpointed) and, with :func:`_load_roles`, the actor's and
        planner's state and the next evaluation's step. After building the roles, whose networks draw from the
        torch RNG the learner's state restores."""
        learner = self.learner

        def note(m: str) -> None:
            self.console.print(f"[yellow]checkpoint:[/yellow] {m}")

        ckpt = resume_checkpoint(self.run_dir, which, self.cfg.model_dump(mode="json"), force, note=note)
        tensors, state = load_checkpoint(ckpt, verify=False)  # resume_checkpoint verified it
        buffer_file = ckpt / "buffer.npz"
        if buffer_file.exists():
            learner.replay.load_npz(str(buffer_file))
        learner.load_state_dict(tensors, state, with_buffer=buffer_file.exists())
        saved = state.get("run_clock")
        self.clock = (RunClock(saved["wall_s"], saved["cpu_s"], saved["clock_from_env_steps"]) if saved
                      else RunClock(from_env_steps=learner.env_steps))
        self.metrics({"event": "resume", "checkpoint": str(ckpt), "env_steps": learner.env_steps,
                      "updates": sum(learner.updates.values())})
        self.next_eval = _load_roles(tensors, state, learner, self.planner, self.actor,
                                     self.eval_after(learner.env_steps), note)

    def checkpoint(self) -> Path | None:
        """A checkpoint of every role (None, and an alarm, when a weight is not finite: the last good one stays)."""
        learner = self.learner
        if not learner.core.weights_finite():  # never checkpoint poisoned weights: the last good one stays
            self.metrics({"event": "alarm", "counter": "nonfinite_checkpoint", "env_steps": learner.env_steps,
                          "message": "non-finite weights; checkpoint skipped"})
            return None
        tensors, state = learner.state_dict()
        _save_roles(tensors, state, learner, self.planner, self.actor, self.next_eval)
        state["run_clock"] = self.clock.now()
        extra = {"buffer.npz": lambda p: learner.replay.save_npz(str(p))} if self.save_buffer else None
        return save_checkpoint(self.run_dir, tensors, state, extra=extra, config=self.cfg.model_dump(mode="json"))

    def evaluate(self) -> None:
        """The evaluation of a milestone (or of the budget): the freeze's validation episodes first while they
        could still freeze the run, then the reported ones, which decide nothing; then one learner pump."""
        learner, cfg = self.learner, self.cfg
        if learner.core.wants_validation:
            self.evaluator.evaluate(cfg.freeze.episodes, learner.env_steps, purpose="validation")
        result = self.evaluator.evaluate(cfg.eval.episodes, learner.env_steps)
        self.last_eval = result.success_rate
        self.metrics({"role": "runner", "env_steps": learner.env_steps, "updates": sum(learner.updates.values()),
                      **self.clock.now()})  # the time it took
        self.next_eval = self.eval_after(learner.env_steps)
        learner.pump()

    def train(self, stop: StopRequest, progress: bool, every_s: float) -> None:
        """Episodes and pumps until the budget, with the evaluations and a checkpoint every ``every_s`` seconds
        (never when negative; a write the disk refuses is reported and retried, :class:`CheckpointSchedule`, and
        training goes on). Raises :class:`Terminated` at an episode boundary once ``stop`` was requested."""
        learner = self.learner
        schedule = CheckpointSchedule(every_s) if every_s >= 0 else None
        self.t_start, steps_start = time.monotonic(), learner.env_steps
        bar = Progress(
            TextColumn("[bold]{task.fields[phase]}"), BarColumn(),
            TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
            TextColumn("{task.fields[sps]:.0f} steps/s · {task.fields[ups]:.0f} upd/s · eval {task.fields[eval]}"),
            TimeElapsedColumn(), console=self.console, disable=not progress, transient=False,
        )
        with bar:
            task = bar.add_task("train", total=self.cfg.max_env_steps, completed=learner.env_steps,
                                phase=learner.phase, sps=0.0, ups=0.0, eval="-")
            while not learner.done:
                stop.defer = learner.phase == "train"
                summary = self.actor.run_episode()
                learner.pump()
                stop.defer = False
                if stop.requested and not learner.done:  # at the budget, the final evaluation still runs
                    raise Terminated
                if summary is None and learner.phase == "fit":
                    continue
                if learner.env_steps >= self.next_eval or learner.done:
                    self.evaluate()
                if schedule is not None and schedule.due():
                    schedule.attempt(self.checkpoint, self.checkpoint_failed)
                dt = max(time.monotonic() - self.t_start, 1e-9)
                bar.update(task, completed=learner.env_steps, phase=learner.phase,
                           sps=(learner.env_steps - steps_start) / dt, ups=sum(learner.updates.values()) / dt,
                           eval="-" if np.isnan(self.last_eval) else f"{self.last_eval:.2f}")

    def checkpoint_failed(self, message: str) -> None:
        self.console.print(f"[red]{message}[/red]")
        self.metrics({"event": "alarm", "counter": "checkpoint_failed", "env_steps": self.learner.env_steps,
                      "message": message})

    def finish(self, handlers: dict[int, Any]) -> None:
        """The final checkpoint with SIGTERM and SIGINT ignored (a second signal must not cut it), then
        ``handlers`` (those from before the run) back in place and the roles closed."""
        for sig in handlers:
            signal.signal(sig, signal.SIG_IGN)
        self.checkpoint()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        self.metrics.close()
        self.actor.close()
        self.evaluator.close()


def run_serial(
    cfg: RunConfig,
    run_dir: Path,
    resume: str | None = None,
    save_buffer: bool = False,
    progress: bool = True,
    checkpoint_every_s: float | None = None,
    fresh: bool = False,
    force: bool = False,
) -> dict[str, Any]:
    """Train until ``cfg.max_env_steps``; returns the final counters.

    SIGTERM and Ctrl-C end the run with a final checkpoint (and ``interrupted: True``). Without
    ``resume``, a run directory that holds checkpoints is refused unless ``fresh``; a resume whose
    configuration differs from the checkpoint's is refused unless ``force``."""
    run_dir = Path(run_dir)
    console = Console(stderr=True)
    if not resume:
        guard_fresh_start(run_dir, fresh)
    write_config(run_dir, cfg)
    record_start(run_dir, cfg, resume)
    run = SerialRun(cfg, run_dir, console, save_buffer)
    if resume:
        run.resume(resume, force)
    run.learner.publish_status()
    every_s = cfg.system.checkpoint_every_s if checkpoint_every_s is None else checkpoint_every_s
    interrupted = False
    stop = StopRequest()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        run.train(stop, progress, every_s)
    except (Terminated, KeyboardInterrupt):
        interrupted = True
    finally:
        run.finish(previous)
    learner = run.learner
    return {"env_steps": learner.env_steps, "updates": dict(learner.updates), "phase": learner.phase,
            "eval_success_rate": run.last_eval, "wall_s": time.monotonic() - run.t_start, "interrupted": interrupted}


# --------------------------------------------------------------------------- exact resume
SERIAL_STATE = 1
"""Version of the ``serial`` entry a serial run adds to its checkpoints' state."""


def _save_roles(tensors: dict[str, torch.Tensor], state: dict[str, Any], learner: Learner, planner: Planner,
                actor: Actor, next_eval: int) -> None:
    """Add what the learner's own state lacks for an exact resume: the actor's random streams, the planner's
    networks, versions and random stream, the learner's publish cadence, and the next evaluation's step."""
    planner.refresh()  # take the bundle and pool episodes in flight, as its next query would
    planner_tensors, planner_state = planner.resume_state()
    tensors.update({f"serial_planner/{k}": torch.from_numpy(v) for k, v in planner_tensors.items()})
    state["serial"] = {"version": SERIAL_STATE, "actor": actor.rng_state(), "planner": planner_state,
                       "publish": learner.publish_state(), "next_eval": int(next_eval)}


def _load_roles(tensors: dict[str, torch.Tensor], state: dict[str, Any], learner: Learner, planner: Planner,
                actor: Actor, next_eval: int, note: Callable[[str], None]) -> int:
    """Restore :func:`_save_roles`' entries; returns the step of the next evaluation. A checkpoint without
    them (an older one, or a distributed learner's) resumes as before: the streams restart from the seed."""
    saved = state.get("serial")
    if not saved or saved.get("version") != SERIAL_STATE:
        note("no actor or planner state in this checkpoint: the resumed run will not repeat the uninterrupted one")
        return next_eval
    p = "serial_planner/"
    planner.load_resume_state({k[len(p):]: v.numpy() for k, v in tensors.items() if k.startswith(p)},
                              saved["planner"])
    actor.load_rng_state(saved["actor"])
    learner.load_publish_state(saved["publish"])
    return int(saved["next_eval"])
