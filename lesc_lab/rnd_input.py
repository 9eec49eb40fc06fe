"""Does RND novelty track where the agent has been? Which input makes it (revision R8, issue 8).

Offline, from one saved checkpoint with its buffer: for each candidate RND input, a fresh RND
(docs/algorithm.md §3.6: 128-128-128, Adam 1e-3, batch 128, MSE) is trained for ``--steps`` updates on states uniform
over the whole buffer, as the learner trains it; then, over the planner pool (the most recent
``plan.pool_episodes`` episodes):

- Spearman of the error e(s) and of the novelty N̄ (Eq. 6, the discounted mean of R1) with the state's xy
  distance from the episodes' start;
- e by distance band, relative to its pool mean;
- Spearman of e with the progress toward the goal *along the maze* (``GeodesicField``; the U's arms are
  apart there, not in the straight line) and, of e and N̄, with the visitation density (pool states in the
  state's ``DENSITY_CELL_M`` xy cell): novelty that tracks where the agent has been is high where the
  density is low, a negative correlation; e on the pool's frontier (its farthest 0.1 % along the maze)
  and by band of progress along it (``PROGRESS_BANDS_M``; below 0 is behind the start), relative to its
  pool mean;
- the outward step of a pure-novelty choice (α = 1): from ``--decisions`` random pool states, the candidate
  of Eq. 8 among 1000 pool draws within r_g of φ(s_t), its distance from the start minus the state's own
  (mean and standard error), its progress along the maze (``progress_step_m``), and how far from the start
  the chosen candidates lie.

Inputs: ``obs`` (the raw observation; docs/algorithm.md's default), ``obs_norm`` (Burda et al.'s per-dimension
standardisation, clipped to ±5, with the statistics of the buffer's first ``pretrain.episodes`` episodes, as
the learner fixes them), ``xy`` (the achieved goal) and ``phi`` (φ(s) from the checkpoint's cache).

    python lesc_lab/rnd_input.py --run-dir ~/lesc-runs/archive/AntMaze-v0-lesc-s0-rndobs \\
        --checkpoint ckpt-000350000 --out bench/results/probes/rnd_input_AntMaze.json
    python lesc_lab/rnd_input.py --run-dir RUN --checkpoint NAME --own --inputs   # only the run's own RND

``--own`` also scores the run's own RND, as the checkpoint holds it, with the same statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from scipy.stats import spearmanr

from lesc_core.agent.components import RNDLearner
from lesc_core.agent.replay import EpisodeReplay
from lesc_core.envs import GeodesicField, geometry_of
from lesc_core.planning.measures import discounted_novelty
from services.run.checkpoints import find_checkpoint
from services.run.provenance import machine_info
from services.run.restore import learner_from_checkpoint
from services.run.runio import home_relative, read_run_config

BANDS_M = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 100.0))
PROGRESS_BANDS_M = ((-100.0, 0.0), (0.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, 8.0), (8.0, 10.0), (10.0, 100.0))
"""Bands of progress toward the goal along the maze (m); below 0 is behind the start (the U's dead end)."""
DENSITY_CELL_M = 0.5
"""The visitation density of a state: the pool states in its DENSITY_CELL_M × DENSITY_CELL_M xy cell."""


def cell_density(xy: np.ndarray, cell: float = DENSITY_CELL_M) -> np.ndarray:
    """(N, 2) → (N,): how many of the points share each point's ``cell``-sized square."""
    _, inverse, counts = np.unique(np.floor(xy / cell).astype(np.int64), axis=0, return_inverse=True,
                                   return_counts=True)
    return counts[inverse.ravel()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--checkpoint", default="latest", help="latest, or a checkpoint name inside the run")
    ap.add_argument("--steps", type=int, default=20_000, help="RND updates per input")
    ap.add_argument("--decisions", type=int, default=400, help="simulated pure-novelty choices per input")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--own", action="store_true", help="also score the run's own RND as the checkpoint holds it")
    ap.add_argument("--inputs", nargs="*", default=None, help="fresh RNDs to train (default: all of them)")
    ap.add_argument("--out", type=Path, default=Path("bench/results/probes/rnd_input.json"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    console = Console()
    cfg = read_run_config(args.run_dir)
    which = args.checkpoint if args.checkpoint == "latest" else str(args.run_dir / "checkpoints" / args.checkpoint)
    ckpt = find_checkpoint(args.run_dir, which)
    with np.load(ckpt / "buffer.npz", allow_pickle=False) as f:
        cap, T, D, A, _ = (int(x) for x in f["meta"])
    rb = EpisodeReplay(cap, T, D, A)
    rb.load_npz(str(ckpt / "buffer.npz"))
    slots = rb.pool_slots(cfg.plan.pool_episodes)
    every = {k: getattr(rb, k)[rb.pool_slots(rb.n_episodes)].reshape(-1, w) for k, w in
             (("obs", D), ("xy", 2), ("phi", 2))}
    pool = {k: getattr(rb, k)[slots].reshape(-1, w) for k, w in (("obs", D), ("xy", 2), ("phi", 2))}
    start = rb.xy[slots, 0].mean(0)
    dist = np.linalg.norm(pool["xy"] - start, axis=1)
    train = rb.train_slots()
    field = GeodesicField(geometry_of(cfg.env), rb.goal[train[-1]] if train.size else rb.goal[slots[-1]])
    along = field(start) - field.many(pool["xy"])  # progress toward the goal along the maze (m)
    density = cell_density(pool["xy"])
    frontier = along >= np.quantile(along, 0.999)  # the pool's farthest 0.1 % along the maze
    pretrain = rb.pool_slots(rb.n_episodes)[: cfg.pretrain.episodes]
    inputs = {  # name → what the RND is fed; obs_norm adds its Standardize layer on top
        "obs": lambda b: b["obs"],
        "obs_norm": lambda b: b["obs"],
        "xy": lambda b: b["xy"],
        "phi": lambda b: b["phi"],  # an RND on φ(s), from the checkpoint's φ cache
    }
    if args.inputs is not None:
        unknown = set(args.inputs) - set(inputs)
        if unknown:
            raise SystemExit(f"--inputs takes {', '.join(inputs)}, not {', '.join(sorted(unknown))}")
        inputs = {k: v for k, v in inputs.items() if k in args.inputs}
    console.print(f"{ckpt}: {rb.n_episodes} episodes, pool {len(slots)} episodes, obs dim {D}, "
                  f"distance quantiles 50/90/99 % {np.quantile(dist, [0.5, 0.9, 0.99]).round(2).tolist()} m")
    rng = np.random.default_rng(args.seed)
    n_all = len(every["obs"])
    starts = rng.choice(len(dist), args.decisions, replace=False)
    draws = [rng.choice(len(dist), 1000, replace=False) for _ in starts]
    out: dict[str, object] = {}

    def score(e: np.ndarray, t0: float) -> dict[str, object]:
        """The statistics of one error field e (pool states,) and its pure-novelty choices."""
        nov = np.concatenate([discounted_novelty(row, cfg.task.c, cfg.gamma, normalized=True)
                              for row in e.reshape(len(slots), T + 1)])
        outward, chosen, gained = [], [], []
        for k, cand in zip(starts, draws, strict=True):
            d_phi = np.linalg.norm(pool["phi"][cand] - pool["phi"][k], axis=1)
            cand = cand[(d_phi > 0) & (d_phi < cfg.task.r_g)]
            if cand.size:
                j = cand[np.argmax(nov[cand])]
                outward.append(dist[j] - dist[k])
                chosen.append(dist[j])
                gained.append(along[j] - along[k])
        return {
            "spearman_error_distance": float(spearmanr(e, dist)[0]),
            "spearman_novelty_distance": float(spearmanr(nov, dist)[0]),
            "error_by_band_rel": {f"{lo:g}-{hi:g} m": float(e[(dist >= lo) & (dist < hi)].mean() / e.mean())
                                  for lo, hi in BANDS_M if ((dist >= lo) & (dist < hi)).any()},
            "spearman_error_progress": float(spearmanr(e, along)[0]),
            "spearman_error_density": float(spearmanr(e, density)[0]),
            "spearman_novelty_density": float(spearmanr(nov, density)[0]),
            "frontier_error_rel": float(e[frontier].mean() / e.mean()),
            "error_by_progress_rel": {f"{lo:g}-{hi:g} m": float(e[(along >= lo) & (along < hi)].mean() / e.mean())
                                      for lo, hi in PROGRESS_BANDS_M if ((along >= lo) & (along < hi)).any()},
            "progress_step_m": float(np.mean(gained)),
            "progress_step_se_m": float(np.std(gained) / np.sqrt(len(gained))),
            "outward_step_m": float(np.mean(outward)),
            "outward_step_se_m": float(np.std(outward) / np.sqrt(len(outward))),
            "chosen_distance_m": float(np.mean(chosen)),
            "pool_distance_m": float(dist.mean()),
            "decisions": len(outward),
            "seconds": round(time.time() - t0, 1),
        }

    if args.own:  # the run's own RND as the checkpoint holds it (its input is the run's rnd.input)
        t0 = time.time()
        _, learner, _ = learner_from_checkpoint(ckpt)
        name = f"own_{cfg.rnd.input}"
        rnd = learner.core.rnd
        out[name] = score(rnd.errors(rnd.features(pool["obs"], pool["xy"])).astype(np.float64), t0)
        console.print(f"[bold]{name}[/bold] {json.dumps(out[name])}")
    for name, fx in inputs.items():
        t0 = time.time()
        x_pool = fx(pool).astype(np.float32)
        rnd = RNDLearner(x_pool.shape[1], hidden=tuple(cfg.rnd.hidden), lr=cfg.rnd.lr, batch_size=cfg.rnd.batch_size,
                         seed=args.seed, input="obs_norm" if name == "obs_norm" else "obs")
        rnd.fit_input(rb.obs[pretrain].reshape(-1, D))  # obs_norm only: the pretraining episodes' statistics
        for _ in range(args.steps):
            i = rng.integers(0, n_all, cfg.rnd.batch_size)
            rnd.update(fx({k: v[i] for k, v in every.items()}).astype(np.float32))
        out[name] = score(rnd.errors(x_pool).astype(np.float64), t0)
        console.print(f"[bold]{name}[/bold] {json.dumps(out[name])}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    command = home_relative(" ".join(["python", "lesc_lab/rnd_input.py", *sys.argv[1:]]))
    args.out.write_text(json.dumps({"checkpoint": home_relative(ckpt), "env": cfg.env, "steps": args.steps,
                                    "seed": args.seed,
                                    "pool_episodes": int(len(slots)), "r_g": cfg.task.r_g,
                                    "command": command,
                                    "frontier_progress_m": float(np.quantile(along, 0.999)),
                                    "density_cell_m": DENSITY_CELL_M,
                                    "machine": machine_info(), "inputs": out}, indent=2))
    console.print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
