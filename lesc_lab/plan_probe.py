"""Where does the landmark planner send the agent? Offline, from one checkpoint with its buffer (issue 8).

The checkpoint's learner re-offers its pool to a :class:`~lesc_core.roles.planner.Planner` with the checkpoint's
planner bundle (φ, V, RND), exactly as a resumed run does; then, from ``--decisions`` states (the starts of
high-level segments of the pool's most recent training episodes), one active choice each (algorithm.md §3.7–3.9).
Each decision is made under every ``--variant`` (planner settings as ``--set`` items; by default both l_sel
rules, ``plan.l_sel``: Algorithm 1's node nearest s_t, and the last path node within τ) on the same draws.
Per decision: whether a path was found, its nodes, whether l_sel is the goal itself, V(s_t, g), α, and the
progress toward the goal *along the maze* (the geodesic distance of :class:`Geodesic`, metres) of l_sel and
of the chosen candidate: does prospect pull the agent along the route to the goal, and how far.
``segments_by_source`` adds the progress the agent actually made over each c-step segment of the newest
training episodes, by who chose its subgoal, and ``reach_by_source`` how close in φ each segment came to its
subgoal (the low level's share of the work), and ``progress_by_band`` where along the maze the episodes spend
their segments and how far each one gets there.

    python lesc_lab/plan_probe.py --run-dir ~/lesc-runs/long/AntMaze-v0-lesc-s0 \\
        --out bench/results/probes/plan_probe_AntMaze.json --png bench/results/probes/plan_probe_AntMaze.png
    python lesc_lab/plan_probe.py --run-dir RUN --variant paper:task.n_cov=100 --variant ncov40:task.n_cov=40 \\
        --variant alpha0:explore.alpha_mode=fixed,explore.fixed_alpha=0
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lesc_core.config import ConfigError, RunConfig, resolve_config
from lesc_core.envs import GeodesicField, MazeGeometry, geometry_of
from lesc_core.planning.landmarks import LSelRule
from lesc_core.roles.learner import Learner
from lesc_core.roles.planner import Planner
from services.run.checkpoints import find_checkpoint
from services.run.restore import load_planner
from services.run.runio import home_relative


class Geodesic(GeodesicField):
    """:class:`~lesc_core.envs.GeodesicField` of a registered maze id: the shortest free-space distance to the
    goal in metres, the progress measure for a U-shaped maze, where the straight-line distance misleads."""

    def __init__(self, env_id: str, goal: np.ndarray, res: float | None = None) -> None:
        self.geometry = geometry_of(env_id)
        super().__init__(self.geometry, goal, res)


def inside_walls_m(geometry: MazeGeometry, points: np.ndarray, step: float = 0.05) -> np.ndarray:
    """Per straight segment of the polyline ``points`` (K, 2): how many metres of it lie inside walls, sampled
    every ``step`` m, shape (K − 1,). A graph edge whose segment runs metres through a wall is one that V
    scores as short although the maze makes it long (a wormhole); near a corner a few centimetres are normal."""
    out = np.zeros(max(len(points) - 1, 0))
    for k in range(len(out)):
        a, b = points[k], points[k + 1]
        length = float(np.linalg.norm(b - a))
        n = max(int(np.ceil(length / step)), 1)
        t = (np.arange(n) + 0.5) / n
        out[k] = geometry.walls(a + t[:, None] * (b - a)).mean() * length
    return out


WORMHOLE_M = 1.0
"""An edge of the planned path counts as through a wall when more than this many metres of it lie inside one."""

RULES: tuple[LSelRule, ...] = ("nearest", "farthest_reachable")
DEFAULT_VARIANTS: tuple[str, ...] = tuple(f"{rule}:plan.l_sel={rule}" for rule in RULES)
"""``--variant`` when none is given: the two l_sel rules under the checkpoint's own settings."""


def parse_variant(spec: str, cfg: RunConfig) -> tuple[str, RunConfig]:
    """``"name:key=value,key=value"`` → (name, the checkpoint's config with those ``--set`` overrides), e.g.
    ``"ncov40:task.n_cov=40"`` or ``"alpha0:explore.alpha_mode=fixed,explore.fixed_alpha=0"``."""
    name, _, sets = spec.partition(":")
    if not name or not all(ch.isalnum() or ch in "_-" for ch in name):
        raise SystemExit(f"--variant {spec!r}: expected NAME:key=value[,key=value] with NAME in [A-Za-z0-9_-]")
    try:
        return name, resolve_config(cfg.model_dump(mode="json"), [i for i in sets.split(",") if i])
    except ConfigError as exc:
        raise SystemExit(f"--variant {spec!r}: {exc}") from None


def decide_under(planner: Planner, vcfg: RunConfig, rng_state: dict[str, Any], obs: np.ndarray, goal: np.ndarray,
                 **kw: Any) -> Any:
    """One :meth:`Planner.decide` under the settings ``vcfg`` from the generator state ``rng_state`` (so that
    variants compare on the same draws); the planner's own settings are restored afterwards."""
    own = planner.cfg
    planner.rng.bit_generator.state, planner.cfg = rng_state, vcfg  # decide() reads its settings from here
    try:
        return planner.decide(obs, goal, **kw)
    finally:
        planner.cfg = own


def probe(cfg: RunConfig, learner: Learner, planner: Planner, decisions: int,
          variants: tuple[str, ...] = DEFAULT_VARIANTS) -> list[dict[str, Any]]:
    """From each segment start of the newest training episodes (newest first), one active choice per
    variant (:func:`parse_variant`; by default the two l_sel rules), every variant on the same draws of the
    planner's generator. A row's ``rule`` is its variant's name."""
    replay, c = learner.replay, cfg.task.c
    chosen = [parse_variant(v, cfg) for v in variants]
    slots = [int(s) for s in replay.pool_slots(cfg.plan.pool_episodes)][::-1]
    geo: Geodesic | None = None
    rows: list[dict[str, Any]] = []
    for slot in slots:
        ep = replay.episode(slot)
        if ep.kind != "train":
            continue
        goal = ep.goal.astype(np.float32)
        geo = geo or Geodesic(cfg.env, goal)
        for t in range(0, replay.T, c):
            obs, xy = ep.obs[t], ep.xy[t]
            rng_state = planner.rng.bit_generator.state
            for name, vcfg in chosen:
                d = decide_under(planner, vcfg, rng_state, obs, goal, count_reach_cut=True)
                if d.status != "ok" or d.chosen is None:
                    rows.append({"rule": name, "status": d.status})
                    continue
                sel_is_goal = not d.path_found or _sel_node(d).kind == "goal"
                sel_xy = goal if sel_is_goal else planner.pool_xy[_sel_node(d).index]
                cand_xy = planner.pool_xy[d.chosen.index]
                route = np.array([xy, *(goal if n.kind == "goal" else planner.pool_xy[n.index] for n in d.path)])
                walled = inside_walls_m(geo.geometry, route) if d.path_found else np.zeros(0)
                worst = int(np.argmax(walled)) if walled.size else -1  # edge worst → worst + 1 of the route
                wall_v = float("nan")
                if worst >= 0 and walled[worst] > WORMHOLE_M:
                    src = obs if worst == 0 else planner.pool_obs[d.path[worst - 1].index]
                    wall_v = float(planner.value_fn(src[None], d.path[worst].phi[None])[0])
                rows.append({
                    "rule": name, "status": "ok", "t": t, "xy": xy.tolist(), "path_found": bool(d.path_found),
                    "path_nodes": len(d.path), "l_sel_is_goal": sel_is_goal,
                    "v_goal": float(planner.value_fn(obs[None], planner.goal_phi(obs, goal)[None])[0]),
                    "v_sel": d.v_sel, "alpha": d.alpha,
                    "state_geo_m": geo(xy), "sel_geo_m": geo(sel_xy), "cand_geo_m": geo(cand_xy),
                    "cand_step_m": float(np.linalg.norm(cand_xy - xy)),
                    "path_wall_m": float(walled.max(initial=0.0)), "wall_edge_v": wall_v,
                    "cand_wall_m": float(inside_walls_m(geo.geometry, np.array([xy, cand_xy]))[0]),
                    "reach_cut": d.reach_cut, "decide_ms": d.timings_ms.get("total", float("nan")),
                })
            if len(rows) >= decisions * len(chosen):
                return rows
    return rows


def _sel_node(d: Any) -> Any:
    """The path node l_sel is (its φ equals l_sel)."""
    return next(n for n in d.path if np.allclose(n.phi, d.l_sel))


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per rule: path found, l_sel = g, V(s_t, g), α, and the geodesic progress (metres toward the goal
    along the maze) of l_sel and of the chosen candidate, with the share of choices that gain ground; the
    share of found paths with an edge through a wall, and of candidates straight through one from s_t
    (more than :data:`WORMHOLE_M` inside), and the median V the planner gave the most walled edge of those
    paths (−V is the step count V believes; the cut keeps edges with −V ≤ τ); under R22 the mean number of edges
    within τ its reach check cut (``plan.edges=experienced``), and the median time of one decision (R22's cut
    counted, so V is evaluated on every pair: ``bench/plan_speed.py`` times decisions as a run makes them)."""
    out: dict[str, Any] = {}
    for rule in dict.fromkeys(r["rule"] for r in rows):
        ok = [r for r in rows if r["rule"] == rule and r["status"] == "ok"]

        def mean(vals: list[float]) -> float:
            return float(np.mean(vals)) if vals else float("nan")

        def median(vals: list[float]) -> float:
            finite = [v for v in vals if np.isfinite(v)]
            return float(np.median(finite)) if finite else float("nan")

        out[rule] = {
            "decisions": sum(r["rule"] == rule for r in rows), "ok": len(ok),
            "path_found": mean([r["path_found"] for r in ok]), "l_sel_is_goal": mean([r["l_sel_is_goal"] for r in ok]),
            "path_nodes_mean": mean([r["path_nodes"] for r in ok]), "v_goal_mean": mean([r["v_goal"] for r in ok]),
            "alpha_mean": mean([r["alpha"] for r in ok]), "state_geo_m": mean([r["state_geo_m"] for r in ok]),
            "sel_progress_m": mean([r["state_geo_m"] - r["sel_geo_m"] for r in ok]),
            "cand_progress_m": mean([r["state_geo_m"] - r["cand_geo_m"] for r in ok]),
            "cand_gains_ground": mean([r["cand_geo_m"] < r["state_geo_m"] for r in ok]),
            "cand_step_m": mean([r["cand_step_m"] for r in ok]),
            "path_through_wall": mean([r.get("path_wall_m", 0.0) > WORMHOLE_M for r in ok if r["path_found"]]),
            "cand_through_wall": mean([r.get("cand_wall_m", 0.0) > WORMHOLE_M for r in ok]),
            "wall_edge_v_median": median([r.get("wall_edge_v", np.nan) for r in ok]),
            "reach_cut_mean": mean([r.get("reach_cut", 0) for r in ok]),
            "decide_ms_median": median([r.get("decide_ms", np.nan) for r in ok]),
        }
    return out


def paired_by_alpha(rows: list[dict[str, Any]], edges: tuple[float, ...] = (0.0, 0.2, 0.4, 1.0001)
                    ) -> dict[str, dict[str, Any]]:
    """The decisions binned by the *first* variant's α, and every variant's mean candidate progress (metres
    along the maze) on the same decisions: where the paper's state-specific α is high, what does each
    setting do with that state. Only decisions every variant answered are used."""
    names = list(dict.fromkeys(r["rule"] for r in rows))
    per = len(names)
    if not per:
        return {}
    groups = [rows[i:i + per] for i in range(0, len(rows) - per + 1, per)]
    groups = [g for g in groups if [r["rule"] for r in g] == names and all(r["status"] == "ok" for r in g)]
    out: dict[str, dict[str, Any]] = {}
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = [g for g in groups if lo <= g[0]["alpha"] < hi]
        out[f"{names[0]}_alpha_{lo:g}-{min(hi, 1.0):g}"] = {"decisions": len(sel), **{
            n: float(np.mean([g[k]["state_geo_m"] - g[k]["cand_geo_m"] for g in sel])) if sel else float("nan")
            for k, n in enumerate(names)}}
    return out


def _segments(learner: Learner, geo: Geodesic, episodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every c-step segment of the newest ``episodes`` training episodes: the distance left to the goal along
    the maze at its start (m), its progress (start minus end, to min(t + c, T)), and its ``hl_source`` code."""
    replay, c = learner.replay, learner.cfg.task.c
    starts = np.arange(0, replay.T, c)
    ends = np.minimum(starts + c, replay.T)
    slots = replay.train_slots()[-episodes:]
    if not slots.size:
        return np.zeros(0), np.zeros(0), np.zeros(0, np.uint8)
    xy = replay.xy[slots]
    d0 = geo.many(xy[:, starts].reshape(-1, 2))
    d1 = geo.many(xy[:, ends].reshape(-1, 2))
    return d0, d0 - d1, replay.hl_source[slots][:, starts].reshape(-1)


def segment_progress(learner: Learner, geo: Geodesic, episodes: int = 200) -> dict[str, dict[str, float]]:
    """Geodesic progress over each c-step segment of the newest ``episodes`` training episodes, by who chose
    the segment's subgoal (π_h, the planner, random): which decisions move the agent along the maze."""
    from lesc_core.wire.messages import SOURCE_CODES

    _, gain, source = _segments(learner, geo, episodes)
    out = {}
    for name, code in sorted(SOURCE_CODES.items()):
        g = gain[source == code]
        if g.size:
            out[name] = {"segments": int(g.size), "progress_m": float(g.mean()), "gains_ground": float(np.mean(g > 0))}
    return out


LEFT_BANDS_M = ((14.0, 100.0), (12.0, 14.0), (10.0, 12.0), (8.0, 10.0), (0.0, 8.0))
"""Bands of the distance left to the goal along the maze (m) for :func:`progress_by_band`; in the U the start
is 17.8 m away, the bottom arm's far end about 10 m."""


def progress_by_band(learner: Learner, geo: Geodesic, episodes: int = 200,
                     bands: tuple[tuple[float, float], ...] = LEFT_BANDS_M) -> dict[str, dict[str, float]]:
    """Where along the maze the newest ``episodes`` training episodes spend their time and how fast they go
    there: the c-step segments binned by the distance left to the goal at the segment's start (m), with each
    band's share of all segments and its mean progress per segment (m)."""
    start, step, _ = _segments(learner, geo, episodes)
    if not start.size:
        return {}
    out = {}
    for lo, hi in bands:
        m = (start >= lo) & (start < hi)
        out[f"{lo:g}-{hi:g}"] = {"segments": int(m.sum()), "share": float(m.mean()),
                                 "progress_m": float(step[m].mean()) if m.any() else float("nan")}
    return out


def episode_progress(learner: Learner, geo: Geodesic, episodes: int = 200) -> dict[str, Any]:
    """How far along the maze each of the newest ``episodes`` training episodes got: its start's geodesic
    distance to the goal minus the least one it reached (metres; mean, p90, max), the share that got
    within 8 m of the goal along the maze (in the U: past the right arm's middle), and where and when the
    closest approaches were (mean xy, max y, median step). Euclidean ``max_travel`` cannot tell the arms
    apart: the goal itself is 8 m from the start."""
    replay = learner.replay
    gain, left, where, when = [], [], [], []
    for slot in replay.train_slots()[-episodes:]:
        ep = replay.episode(int(slot))
        d = geo.many(ep.xy)
        k = int(np.argmin(d))
        gain.append(float(d[0] - d[k]))
        left.append(float(d[k]))
        where.append(ep.xy[k])
        when.append(k)
    if not gain:
        return {"episodes": 0}
    g, xy = np.array(gain), np.array(where)
    return {"episodes": len(gain), "progress_mean_m": float(g.mean()), "progress_p90_m": float(np.percentile(g, 90)),
            "progress_max_m": float(g.max()), "within_8m_of_goal": float(np.mean(np.array(left) < 8.0)),
            "closest_m": float(min(left)), "closest_xy_mean": xy.mean(0).tolist(),
            "closest_y_max": float(xy[:, 1].max()), "closest_t_median": float(np.median(when))}


def subgoal_reach(learner: Learner, episodes: int = 200) -> dict[str, dict[str, float]]:
    """Per subgoal source over the newest ``episodes`` training episodes: the subgoal's distance ‖a‖, how far
    φ moved in the segment (median, p90), the distance left at its end (median) and the share of segments
    ending within δ and 2δ of the subgoal, all in the checkpoint's committed φ (its units); the share of
    subgoals set within δ of φ(s_t) (``a_within_delta``: "reached" without moving) and the robot's median xy
    move over the segment (metres)."""
    from lesc_core.wire.messages import SOURCE_CODES

    replay, c, delta = learner.replay, learner.cfg.task.c, learner.cfg.value.delta
    names = {v: k for k, v in SOURCE_CODES.items()}
    cols: dict[str, list[tuple[float, float, float, float]]] = {}
    for slot in replay.train_slots()[-episodes:]:
        ep, phi = replay.episode(int(slot)), replay.phi[int(slot)]  # the cache of the committed φ
        for t in range(0, replay.T, c):
            end = min(t + c, replay.T)
            moved, a = phi[end] - phi[t], ep.hl_action[t]
            cols.setdefault(names[int(ep.hl_source[t])], []).append(
                (float(np.linalg.norm(a)), float(np.linalg.norm(moved)), float(np.linalg.norm(moved - a)),
                 float(np.linalg.norm(ep.xy[end] - ep.xy[t]))))
    out = {}
    for src, rows in sorted(cols.items()):
        a, moved, left, xy_moved = np.array(rows).T
        out[src] = {
            "segments": len(rows), "a_norm_median": float(np.median(a)), "moved_median": float(np.median(moved)),
            "moved_p90": float(np.percentile(moved, 90)), "left_median": float(np.median(left)),
            "within_delta": float(np.mean(left < delta)), "within_2delta": float(np.mean(left < 2 * delta)),
            "a_within_delta": float(np.mean(a < delta)), "xy_moved_median_m": float(np.median(xy_moved)),
        }
    return out


def plot(planner: Planner, learner: Learner, cfg: RunConfig, png: Path,
         variants: tuple[str, ...] = ("own:",)) -> None:
    """The pool in xy, and one decision from the start of the newest training episode: one panel per variant
    (:func:`parse_variant`), all on the same draws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    slot = next(int(s) for s in learner.replay.pool_slots(cfg.plan.pool_episodes)[::-1]
                if learner.replay.episode(int(s)).kind == "train")
    ep = learner.replay.episode(slot)
    chosen = [parse_variant(v, cfg) for v in variants]
    fig, axes = plt.subplots(1, len(chosen), figsize=(6 * len(chosen), 6), squeeze=False)
    rng_state = planner.rng.bit_generator.state
    for ax, (name, vcfg) in zip(axes[0], chosen, strict=True):
        d = decide_under(planner, vcfg, rng_state, ep.obs[0], ep.goal.astype(np.float32))
        xy = planner.pool_xy
        ax.scatter(xy[:, 0], xy[:, 1], s=1, c="0.8", label="pool")
        lm = planner.pool_xy[d.landmark_index]
        ax.scatter(lm[:, 0], lm[:, 1], s=12, c="tab:blue", label=f"{len(lm)} landmarks (FPS in φ)")
        path_xy = [ep.goal if n.kind == "goal" else planner.pool_xy[n.index] for n in d.path]
        if path_xy:
            pts = np.array([ep.xy[0], *path_xy])
            ax.plot(pts[:, 0], pts[:, 1], "-o", c="tab:orange", ms=4, label="shortest path")
        ax.scatter(*ep.goal, marker="*", s=200, c="tab:red", label="goal")
        ax.scatter(*ep.xy[0], marker="s", s=60, c="k", label="s_t (start)")
        if d.chosen is not None:
            ax.scatter(*planner.pool_xy[d.chosen.index], marker="x", s=80, c="tab:green", label="chosen candidate")
        label = "" if name == "own" else f"{name}: "
        ax.set_title(f"{label}{cfg.env} at {learner.env_steps:,} steps: α = {d.alpha:.2f}, path {d.path_found}",
                     fontsize=9)
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="best")
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--checkpoint", default="latest", help="latest, or a checkpoint name inside the run")
    ap.add_argument("--decisions", type=int, default=500, help="0: only the segment and episode summaries")
    ap.add_argument("--episodes", type=int, default=200, help="newest training episodes the summaries read")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--png", type=Path, default=None)
    ap.add_argument("--no-rows", action="store_true", help="--out keeps only the summary, not every decision's row")
    ap.add_argument("--variant", action="append", default=None, metavar="NAME:KEY=VALUE[,KEY=VALUE]",
                    help="planner settings to compare on the same draws (repeatable; default: both l_sel rules), "
                         "e.g. ncov40:task.n_cov=40 or alpha0:explore.alpha_mode=fixed,explore.fixed_alpha=0")
    args = ap.parse_args()
    torch.set_num_threads(1)
    which = args.checkpoint if args.checkpoint == "latest" else str(args.run_dir / "checkpoints" / args.checkpoint)
    ckpt = find_checkpoint(args.run_dir, which)
    cfg, learner, planner = load_planner(ckpt)
    rows = probe(cfg, learner, planner, args.decisions, tuple(args.variant or DEFAULT_VARIANTS)) \
        if args.decisions > 0 else []
    goal = learner.replay.episode(int(learner.replay.all_slots()[-1])).goal
    geo = Geodesic(cfg.env, goal)
    segments = segment_progress(learner, geo, args.episodes)
    summary = {"command": home_relative("python lesc_lab/plan_probe.py " + " ".join(sys.argv[1:])),
               "checkpoint": home_relative(ckpt), "env": cfg.env, "env_steps": learner.env_steps,
               "tau": cfg.plan.tau, "n_cov": cfg.task.n_cov, "delta": cfg.value.delta, **summarise(rows),
               "paired_by_alpha": paired_by_alpha(rows),
               "segments_by_source": segments, "reach_by_source": subgoal_reach(learner, args.episodes),
               "progress_by_band": progress_by_band(learner, geo, args.episodes),
               "episode_progress": episode_progress(learner, geo, args.episodes)}
    print(json.dumps(summary, indent=1))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({**summary, **({} if args.no_rows else {"rows": rows})}, indent=1) + "\n")
    if args.png is not None:
        plot(planner, learner, cfg, args.png, tuple(args.variant or ("own:",)))


if __name__ == "__main__":
    main()
