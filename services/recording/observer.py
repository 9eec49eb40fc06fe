"""An actor's or evaluator's MCAP recording (algorithm.md §5.12): :class:`McapObserver`, the observer the actor
process hands its :class:`~lesc_core.roles.actor.Actor`."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from lesc_core.config import RunConfig
from lesc_core.wire import messages as wire
from services.recording.foxglove_scene import MAZE_TOPIC, SceneBuilder, topic_schemas
from services.recording.recorder import McapRecorder

__all__ = ["FINAL_STATE_SCHEMA", "McapObserver"]

FINAL_STATE_SCHEMA = {
    "title": "FinalState", "type": "object", "required": ["run", "actor", "episode", "t", "obs", "xy"],
    "properties": {"run": {"type": "string"}, "actor": {"type": "string"}, "episode": {"type": "string"},
                   "t": {"type": "integer"}, "obs": {"type": "array", "items": {"type": "number"}},
                   "xy": {"type": "array", "items": {"type": "number"}}},
}
"""``/lesc/final``: the state s_T after an episode's last step (step messages hold s_0 … s_{T-1})."""


class McapObserver:
    """Records an actor's steps, planner decisions and episodes to MCAP (algorithm.md §5.12), and for actors the
    Foxglove scene channels (``services/recording/foxglove_scene.py``). ``candidates`` (default: the environment
    variable ``LESC_RECORD_CANDIDATES=1``) makes the actor ask the planner for its scored candidate set at
    exploratory decisions, recorded on ``/lesc/planner`` and drawn on ``/foxglove/planner`` (larger replies)."""

    def __init__(self, run_dir: Path, cfg: RunConfig, role: str, ident: str, boot: str,
                 candidates: bool | None = None) -> None:
        meta = {"run": cfg.run, "role": role, "id": ident, "boot": boot, "env_id": cfg.env, "preset": cfg.preset,
                "config_hash": cfg.config_hash(), "seed": str(cfg.seed)}
        self.rec = McapRecorder(run_dir / "recordings" / f"{role}-{ident}", cfg.run, role, ident, boot, meta)
        self.rec.register("/lesc/step", wire.StepRecord)
        self.rec.register("/lesc/episode", wire.EpisodeSummary)
        self.rec.register("/lesc/planner", wire.PlannerDecision)
        self.rec.register("/lesc/eval", wire.EvalResult)
        self.rec.register("/lesc/final", FINAL_STATE_SCHEMA)
        self.run, self.actor = cfg.run, f"{role}-{ident}"
        self.want_candidates = (os.environ.get("LESC_RECORD_CANDIDATES", "") == "1") if candidates is None \
            else bool(candidates)
        self.scene: SceneBuilder | None = SceneBuilder.for_config(cfg) if role == "actor" else None
        if self.scene is not None:
            for topic, schema in topic_schemas().items():
                self.rec.register(topic, schema)
            scene = self.scene
            if scene.maze is not None:
                self.rec.add_preamble(MAZE_TOPIC, lambda ns: scene.static(ns)[0][1])

    def _write_scene(self, messages: list[tuple[str, dict[str, Any]]], ns: int, t: int) -> None:
        for topic, msg in messages:
            self.rec.write(topic, msg, log_time_ns=ns, sequence=t)

    def on_step(self, record: dict[str, Any]) -> None:
        ns = time.time_ns()
        self.rec.write("/lesc/step", record, log_time_ns=ns, sequence=record["t"])
        if self.scene is not None:
            self._write_scene(self.scene.on_step(record, ns), ns, record["t"])

    def on_decision(self, request: dict[str, Any], reply: dict[str, Any] | None) -> None:
        self.rec.write("/lesc/planner", {"request": request, "reply": reply}, sequence=request["t"])
        if self.scene is not None:
            self.scene.on_decision(request, reply)

    def on_final_state(self, episode: str, t: int, obs: np.ndarray, xy: np.ndarray) -> None:
        """s_T of an episode (``/lesc/final``), so ``lesc replay --publish`` can rebuild its final batch."""
        ns = time.time_ns()
        self.rec.write("/lesc/final", {"run": self.run, "actor": self.actor, "episode": episode, "t": int(t),
                                       "obs": np.asarray(obs).tolist(), "xy": np.asarray(xy).tolist()},
                       log_time_ns=ns, sequence=int(t))
        if self.scene is not None:
            self._write_scene(self.scene.on_final(np.asarray(xy).tolist(), np.asarray(obs).tolist(), ns), ns, int(t))

    def on_episode(self, summary: wire.EpisodeSummary) -> None:
        self.rec.write("/lesc/episode", summary.model_dump(by_alias=True))
        self.rec.end_episode()

    def close(self) -> None:
        self.rec.close()
