"""Can the trained low level walk the route? An oracle high level, offline, from one checkpoint (issue 8).

π_h is replaced by a planner that knows the maze: at every high-level decision (every c steps) the subgoal
is φ at the point ``--lead`` metres further along the shortest route to the goal that keeps ``--clearance``
metres off the walls (``GeodesicField.ahead``), the goal itself once it is nearer than that. φ at a point is
the median φ of the buffer's stored states nearest it (the checkpoint's committed φ, as the replay holds it),
so the subgoal is one the low level has been trained toward; where the buffer has no state near the point,
that median is the nearest visited place's φ, and the oracle can lead no further than the agent has been.
The offset a = subgoal − φ(s_t) is clipped to π_h's ±``high.action_scale`` box, as π_h's own action would be.
Everything else is the run's evaluator: deterministic π_l, the evaluation start and seeds, stop at success.

If the oracle reaches the goal, the low level and φ can carry the task and the high level (π_h, or the
planner's choices) is what fails. If it stalls, compare where with ``frontier``: per kind of stored episode
(pretraining, training), the least distance to the goal along the maze any of its states reached. Stalling
at the training frontier means the low level cannot go where the agent has not been, so exploration is the
limit; stalling well short of it means the low level is.

    python lesc_lab/route_walk.py --checkpoint ~/lesc-runs/long/AntMaze-v0-lesc-s0/checkpoints/ckpt-001115000 \\
        --lead 1 2 3 --episodes 10 --out bench/results/probes/route_walk_AntMaze.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree

from lesc_core.agent.replay import KINDS, low_level_input
from lesc_core.envs import GeodesicField, geometry_of, make_env
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.wire.transport import InMemoryTransport
from services.run.restore import learner_from_checkpoint
from services.run.runio import home_relative


class PhiAtPoint:
    """φ at an xy point: the median φ of the ``k`` stored states nearest it (replay xy and φ, (N, 2) each)."""

    def __init__(self, xy: np.ndarray, phi: np.ndarray, k: int = 32) -> None:
        self.phi, self.k = phi, k
        self._tree = cKDTree(xy)

    def __call__(self, point: np.ndarray) -> np.ndarray:
        _, idx = self._tree.query(np.asarray(point, np.float64), k=self.k)
        return np.median(self.phi[idx], axis=0).astype(np.float32)


def walk(actor: Actor, field: GeodesicField, route: GeodesicField, phi_at: PhiAtPoint, goal_phi: np.ndarray,
         lead: float, episodes: int, seed: int, scale: float, stochastic: bool = False,
         start: tuple[float, float] | None = None) -> dict[str, Any]:
    """``episodes`` oracle-led evaluation episodes; success rate, steps, route progress (and the median step
    at which the episode came closest to the goal: early means it stalled), and segment reach. At each of the
    oracle's decisions π_h's own deterministic offset is computed too (not used): its mean cosine with the
    oracle's offset (1: π_h points along the route) and its mean norm.
    ``stochastic`` samples π_l as the training actors do instead of taking its mean; ``start`` (x, y) puts the
    robot there instead of the evaluation start (can it walk on from a place the route passes?)."""
    cfg = actor.cfg
    rng = np.random.default_rng(seed)
    env = make_env(cfg.env, terminate_on_success=True, **cfg.env_kwargs)
    rows = []
    for j in range(episodes):
        obs_d, info = env.reset(seed=seed + 100_000 + j, options=None if start is None else {"xy": start})
        obs = obs_d["observation"].astype(np.float32)
        xy = np.asarray(obs_d["achieved_goal"], np.float64)
        goal = np.asarray(obs_d["desired_goal"], np.float64)
        start_geo, best_geo, best_t = float(field(xy)), float(field(xy)), 0
        t, done, success = 0, False, False
        subgoal, clipped, offsets, seg_miss, seg_step = np.zeros(2, np.float32), 0, [], [], []
        agree, hi_norms = [], []  # π_h's own offset at the oracle's decisions: its cosine with the oracle's, its norm
        seg_xy = xy.copy()
        while not done:
            phi_s = actor.phi_of(obs)
            if t % actor.c == 0:
                if t:
                    seg_miss.append(float(np.linalg.norm(phi_s - subgoal)))
                    seg_step.append(float(np.linalg.norm(xy - seg_xy)))
                seg_xy = xy.copy()
                target = phi_at(route.ahead(xy, lead)) if route(xy) > lead else goal_phi
                a = target - phi_s
                a_clip = np.clip(a, -scale, scale)
                clipped += int(np.any(a_clip != a))
                offsets.append(float(np.linalg.norm(a_clip)))
                a_h = actor.hi_pi.act(np.concatenate([obs, goal]).astype(np.float32), True)
                hi_norms.append(float(np.linalg.norm(a_h)))
                agree.append(float(a_h @ a_clip / max(np.linalg.norm(a_h) * np.linalg.norm(a_clip), 1e-9)))
                subgoal = (phi_s + a_clip).astype(np.float32)
            x = low_level_input(obs, phi_s, subgoal, cfg.low.relative_goal, cfg.low.egocentric)
            action = actor.lo_pi.act(x, not stochastic, rng)
            obs_d, _r, term, trunc, info = env.step(action)
            obs = obs_d["observation"].astype(np.float32)
            xy = np.asarray(obs_d["achieved_goal"], np.float64)
            t += 1
            here = field(xy)
            if here < best_geo:
                best_geo, best_t = here, t
            success = success or bool(info["is_success"])
            done = term or trunc
        rows.append({"success": success, "steps": t, "route_m": start_geo, "progress_m": start_geo - best_geo,
                     "left_m": best_geo, "best_step": best_t, "final_dist_m": float(np.linalg.norm(xy - goal)),
                     "clipped": clipped / max(1, len(offsets)), "offset_mean": float(np.mean(offsets)),
                     "segment_miss_phi": float(np.mean(seg_miss)) if seg_miss else float("nan"),
                     "segment_step_m": float(np.mean(seg_step)) if seg_step else float("nan"),
                     "high_cos": float(np.mean(agree)), "high_offset": float(np.mean(hi_norms))})
    env.close()

    def mean(k: str) -> float:
        return float(np.mean([r[k] for r in rows]))

    return {"lead_m": lead, "stochastic": stochastic, "start": None if start is None else list(start),
            "episodes": episodes, "success_rate": mean("success"),
            "steps_mean": mean("steps"),
            "route_m": mean("route_m"), "progress_m": mean("progress_m"), "left_m": mean("left_m"),
            "best_step_median": float(np.median([r["best_step"] for r in rows])),
            "final_dist_m": mean("final_dist_m"), "clipped_share": mean("clipped"),
            "offset_phi_mean": mean("offset_mean"), "segment_miss_phi": mean("segment_miss_phi"),
            "segment_step_m": mean("segment_step_m"),
            "high_cos_with_oracle": mean("high_cos"), "high_offset_phi_mean": mean("high_offset")}


def finetune(learner: Learner, updates: int, relabel: float, seed: int = 0, pretrain_share: float = 0.0) -> None:
    """``updates`` more low-level SAC updates on the checkpoint's own buffer, no new data, with ``relabel``
    (``low.relabel``, R18) of each batch relabelled: would the same experience, used differently, let the low
    level walk further? Compare with ``relabel`` 0 at the same ``updates``. ``pretrain_share`` (R19) also
    draws that share from the pretraining episodes (``low.pretrain_share``)."""
    rng = np.random.default_rng(seed)
    cfg = learner.cfg
    for _ in range(updates):
        learner.core.low.update(learner.replay.sample_low(cfg.low.batch_size, rng, cfg.low.relative_goal, relabel,
                                                     cfg.task.c, pretrain_share, cfg.low.egocentric), stats=False)


class Oracle:
    """A checkpoint's actor (deterministic π_l and φ as its evaluator has them), the maze's route to the
    evaluation goal (``field`` to measure progress, ``route`` with ``clearance`` to lead) and φ at a point."""

    def __init__(self, ckpt: Path, clearance: float = 1.0, finetune_low: int = 0, relabel: float = 0.0,
                 seed: int = 0, pretrain_share: float = 0.0) -> None:
        tx = InMemoryTransport()
        self.cfg, self.learner, _state = learner_from_checkpoint(ckpt, with_buffer=True, tx=tx)
        finetune(self.learner, finetune_low, relabel, seed, pretrain_share)
        blob = self.learner.pack_bundle("actor")
        if blob is None:
            raise SystemExit(f"{ckpt}: no actor bundle (phase {self.learner.phase})")
        tx.publish("weights/actor", blob)
        self.actor = Actor(self.cfg, tx, "evaluator-0", 99)
        self.actor.refresh()
        replay = self.learner.replay
        slots = replay.all_slots()
        self.phi_at = PhiAtPoint(replay.xy[slots].reshape(-1, 2), replay.phi[slots].reshape(-1, 2))
        env = make_env(self.cfg.env)
        obs_d, _ = env.reset(seed=self.cfg.seed + 100_000)
        goal = np.asarray(obs_d["desired_goal"], np.float64)
        env.close()
        self.field = GeodesicField(geometry_of(self.cfg.env), goal)
        self.route = GeodesicField(geometry_of(self.cfg.env), goal, clearance=clearance)
        self.goal_phi = self.phi_at(goal)

    def frontier(self) -> dict[str, float]:
        """Per kind of stored episode, the least distance to the goal along the maze (m) of any of its states."""
        replay, out = self.learner.replay, {}
        stored = replay.all_slots()
        for kind in KINDS:
            slots = stored[replay.kind[stored] == KINDS.index(kind)]
            if slots.size:
                out[kind] = float(self.field.many(replay.xy[slots].reshape(-1, 2)).min())
        return out

    def walk(self, lead: float, episodes: int, scale: float | None = None, stochastic: bool = False,
             start: tuple[float, float] | None = None) -> dict[str, Any]:
        """:func:`walk` with this checkpoint; ``scale`` defaults to the run's ``high.action_scale``."""
        box = self.cfg.high.action_scale if scale is None else scale
        return walk(self.actor, self.field, self.route, self.phi_at, self.goal_phi, lead, episodes, self.cfg.seed,
                    box, stochastic, start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--lead", type=float, nargs="+", default=[1.0, 2.0, 3.0], help="metres ahead on the route")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--scale", type=float, default=None, help="offset box (default: the run's high.action_scale)")
    parser.add_argument("--clearance", type=float, default=1.0, help="the route keeps this far from walls (m)")
    parser.add_argument("--stochastic", action="store_true", help="also walk with π_l sampled, as in training")
    parser.add_argument("--start", type=float, nargs=2, action="append", default=None, metavar=("X", "Y"),
                        help="walk from here instead of the evaluation start (repeatable)")
    parser.add_argument("--finetune-low", type=int, default=0, metavar="N",
                        help="first run N more low-level updates on the checkpoint's buffer (no new data)")
    parser.add_argument("--relabel", type=float, default=0.0, help="low.relabel for those updates (R18)")
    parser.add_argument("--pretrain-share", type=float, default=0.0,
                        help="low.pretrain_share for those updates (R19): that share from the pretraining episodes")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()

    torch.set_num_threads(1)  # as the serial trainer's default; a probe beside running trainers
    oracle = Oracle(args.checkpoint, args.clearance, args.finetune_low, args.relabel,
                    pretrain_share=args.pretrain_share)
    cfg, learner = oracle.cfg, oracle.learner
    scale = cfg.high.action_scale if args.scale is None else args.scale
    print(f"{args.checkpoint}: {learner.env_steps} env steps, buffer {learner.replay.n_episodes} episodes, "
          f"box ±{scale}, c {cfg.task.c}")
    frontier = oracle.frontier()
    print(f"frontier (least distance to the goal along the maze reached, m): {json.dumps(frontier)}")
    results = []
    for start in [None] if args.start is None else [tuple(p) for p in args.start]:
        for stochastic in (False, True) if args.stochastic else (False,):
            for lead in args.lead:
                row = oracle.walk(lead, args.episodes, scale, stochastic, start)
                results.append(row)
                print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}))
    oracle.actor.close()
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({
            "command": home_relative(" ".join(["python", "lesc_lab/route_walk.py", *sys.argv[1:]])),
            "checkpoint": home_relative(args.checkpoint), "env_steps": learner.env_steps, "action_scale": scale,
            "c": cfg.task.c, "clearance_m": args.clearance, "frontier_left_m": frontier,
            "finetune_low": args.finetune_low, "relabel": args.relabel, "pretrain_share": args.pretrain_share,
            "results": results}, indent=1) + "\n")


if __name__ == "__main__":
    main()
