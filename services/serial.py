"""``lesc train --serial``: learner, planner, one actor and the evaluator in one process.

The roles are the same classes the distributed processes run, wired through the in-memory
transport and interleaved deterministically (one actor episode, then one learner pump), so
the same seed gives the same run.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from lesc_core.actor import Actor
from lesc_core.config import RunConfig
from lesc_core.learner import Learner
from lesc_core.planner import Planner
from lesc_core.transport import InMemoryTransport
from services.runio import MetricsWriter, find_checkpoint, load_checkpoint, save_checkpoint, write_config


def run_serial(
    cfg: RunConfig,
    run_dir: Path,
    resume: str | None = None,
    save_buffer: bool = False,
    progress: bool = True,
    checkpoint_every_s: float | None = None,
) -> dict[str, Any]:
    """Train until ``cfg.max_env_steps``; returns the final counters."""
    run_dir = Path(run_dir)
    write_config(run_dir, cfg)
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    metrics = MetricsWriter(run_dir / "metrics.jsonl")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, metrics=metrics, serial=True)
    if resume:
        ckpt = find_checkpoint(run_dir, resume)
        tensors, state = load_checkpoint(ckpt)
        buffer_file = ckpt / "buffer.npz"
        if buffer_file.exists():
            learner.replay.load_npz(str(buffer_file))
        learner.load_state_dict(tensors, state, with_buffer=buffer_file.exists())
        metrics({"event": "resume", "checkpoint": str(ckpt), "env_steps": learner.env_steps,
                 "updates": sum(learner.updates.values())})
    planner = Planner(cfg, tx)
    planner.serve()
    actor = Actor(cfg, tx, "actor-0", 0)
    evaluator = Actor(cfg, tx, "evaluator-0", 99)
    learner.publish_status()
    next_eval = (learner.env_steps // cfg.eval.every + 1) * cfg.eval.every
    every_s = cfg.system.checkpoint_every_s if checkpoint_every_s is None else checkpoint_every_s
    last_ckpt = time.monotonic()
    t_start, steps_start = time.monotonic(), learner.env_steps
    last_eval = float("nan")

    def checkpoint() -> Path:
        tensors, state = learner.state_dict()
        path = save_checkpoint(run_dir, tensors, state)
        if save_buffer:
            learner.replay.save_npz(str(path / "buffer.npz"))
        return path

    console = Console(stderr=True)
    bar = Progress(
        TextColumn("[bold]{task.fields[phase]}"), BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
        TextColumn("{task.fields[sps]:.0f} steps/s · {task.fields[ups]:.0f} upd/s · eval {task.fields[eval]}"),
        TimeElapsedColumn(), console=console, disable=not progress, transient=False,
    )
    try:
        with bar:
            task = bar.add_task("train", total=cfg.max_env_steps, completed=learner.env_steps, phase=learner.phase,
                                sps=0.0, ups=0.0, eval="-")
            while not learner.done:
                summary = actor.run_episode()
                learner.pump()
                if summary is None and learner.phase == "fit":
                    continue
                if learner.env_steps >= next_eval or learner.done:
                    result = evaluator.evaluate(cfg.eval.episodes, learner.env_steps)
                    last_eval = result.success_rate
                    next_eval = (learner.env_steps // cfg.eval.every + 1) * cfg.eval.every
                    learner.pump()
                if every_s >= 0 and time.monotonic() - last_ckpt >= every_s:
                    checkpoint()
                    last_ckpt = time.monotonic()
                dt = max(time.monotonic() - t_start, 1e-9)
                bar.update(task, completed=learner.env_steps, phase=learner.phase,
                           sps=(learner.env_steps - steps_start) / dt, ups=sum(learner.updates.values()) / dt,
                           eval="-" if np.isnan(last_eval) else f"{last_eval:.2f}")
    finally:
        checkpoint()
        metrics.close()
        actor.close()
        evaluator.close()
    return {"env_steps": learner.env_steps, "updates": dict(learner.updates), "phase": learner.phase,
            "eval_success_rate": last_eval, "wall_s": time.monotonic() - t_start}
