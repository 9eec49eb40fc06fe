"""TensorBoard event files beside ``metrics.jsonl`` (issue 11): every numeric field of every metrics record
becomes a scalar ``<role>/<field>`` at global step = the record's env steps.

Each process writes its own directory, ``<run>/tensorboard/<role>-<id>/``, so serial, distributed and
resumed runs all land under one ``tensorboard --logdir <run>`` (or ``--logdir runs/`` for many runs); a
resumed run appends a new event file to the same directory and its curves continue at the resumed env
steps. TensorBoard reads a directory's event files in name order, and a name starts with the second it was
created in, then host, pid and a per-process counter: a writer that would share its second with an event file
already there waits for the next second, so name order is creation order even when one process resumes twice
within a second (the counter's 9 sorts after its 10).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

SKIP = frozenset({"time", "env_steps", "id", "schema"})


class TensorBoardSink:
    """Scalars of metrics records → a ``SummaryWriter`` in ``log_dir``."""

    def __init__(self, log_dir: Path, flush_secs: int = 10) -> None:
        from torch.utils.tensorboard import SummaryWriter  # needs the tensorboard package

        _wait_for_a_new_second(Path(log_dir))
        self.writer = SummaryWriter(log_dir=str(log_dir), flush_secs=flush_secs)
        self.step = 0

    def __call__(self, rec: dict[str, Any]) -> None:
        if isinstance(rec.get("env_steps"), int | float):
            self.step = int(rec["env_steps"])
        role = str(rec.get("role", "learner"))
        wall = rec.get("time")
        for key, value in rec.items():
            if key in SKIP or isinstance(value, str) or not isinstance(value, int | float | bool):
                continue
            v = float(value)
            if math.isfinite(v):
                self.writer.add_scalar(f"{role}/{key}", v, global_step=self.step, walltime=wall)

    def close(self) -> None:
        self.writer.flush()
        self.writer.close()


def _wait_for_a_new_second(log_dir: Path) -> None:
    """Sleep (< 1 s) while an event file in ``log_dir`` carries the current second in its name."""
    seconds = set()
    for f in log_dir.glob("events.out.tfevents.*"):
        stamp = f.name.split(".")[3]
        if stamp.isdigit():
            seconds.add(int(stamp))
    now = time.time()
    if int(now) in seconds:  # a file from a later second (a clock set back) is not waited for
        time.sleep(math.floor(now) + 1.0 - now)
