"""TensorBoard event files beside ``metrics.jsonl`` (issue 11): every numeric field of every metrics record
becomes a scalar ``<role>/<field>`` at global step = the record's env steps.

Each process writes its own directory, ``<run>/tensorboard/<role>-<id>/``, so serial, distributed and
resumed runs all land under one ``tensorboard --logdir <run>`` (or ``--logdir runs/`` for many runs); a
resumed run appends a new event file to the same directory and its curves continue at the resumed env
steps.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

SKIP = frozenset({"time", "env_steps", "id", "schema"})


class TensorBoardSink:
    """Scalars of metrics records → a ``SummaryWriter`` in ``log_dir``."""

    def __init__(self, log_dir: Path, flush_secs: int = 10) -> None:
        from torch.utils.tensorboard import SummaryWriter  # needs the tensorboard package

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
