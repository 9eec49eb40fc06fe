"""How φ's scale compares with the maze's: φ-units per metre over k steps, and φ's spread (issues 8, 11).

    .venv/bin/python lesc_lab/phi_scale.py --run-dir ~/lesc-runs/long/PointMaze-v0-lesc-s0 [--checkpoint ckpt-000300000]

Reads the committed φ and the replay buffer of one checkpoint (saved with ``--save-buffer``), draws
``--pairs`` (s_t, s_{t+k}) from stored episodes and prints the median ‖Δφ‖, the median ‖Δxy‖ and the median
ratio (pairs that moved ≥ 5 cm), for k = 1, c/4 and c; then the standard deviation of φ and of xy per
dimension over every 50th stored state. δ, τ, r_g and the ±box of the run are φ-units, so this says what
they mean in metres. Writes bench/results/probes/phi_scale_<env>.json.

``--cells`` also fits φ ≈ J·xy + b by least squares over all stored states and then per free maze cell
(cells holding ≥ 500 states): R² of each fit, and per cell J's singular values and its rotation (the polar
factor's angle, degrees). If the rotation hardly changes between cells, the offset g − φ(s) names the same xy
direction everywhere, which is what a low level on relative goals without its position (R21) needs.
``--fold`` asks whether φ keeps the maze's order (the probe behind R30): the maze's distance to the goal along the
corridors (``GeodesicField``, to the centre of the goal cell) against φ's distance to φ̄_g, the mean φ of the
stored states within 1 m of the goal. It prints their Spearman correlation, the median along-maze distance to
the goal of the 50 states φ puts nearest φ̄_g (goal states left out: a few metres if φ keeps the order, a
whole arm of the maze if it folds that arm onto the goal's), and the fraction of random state pairs closer
than δ in φ that lie more than two cells apart along the maze. The planner's V(s, φ(g)), the prospect (Eq. 4)
and π_h's subgoals all read φ, so a fold sends them to the wrong arm.
``--out`` writes the JSON elsewhere.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file

from lesc_core.config import RunConfig
from lesc_core.envs import geometry_of
from services.run.restore import phi_from_checkpoint
from services.run.runio import find_checkpoint, home_relative, load_config_file

ROOT = Path(__file__).resolve().parents[1]


def _fit(xy: np.ndarray, phi: np.ndarray) -> dict[str, object]:
    """Least squares φ ≈ J·xy + b over (N, 2) points: J (2, 2), R², singular values, rotation (degrees)."""
    a = np.c_[xy, np.ones(len(xy))]
    coef, *_ = np.linalg.lstsq(a, phi, rcond=None)
    resid = phi - a @ coef
    r2 = 1.0 - float((resid ** 2).sum() / ((phi - phi.mean(0)) ** 2).sum())
    jac = coef[:2].T
    u, sv, vt = np.linalg.svd(jac)
    rot = u @ vt
    return {"n": int(len(xy)), "r2": r2, "jacobian": jac.round(3).tolist(), "singular_values": sv.round(3).tolist(),
            "rotation_deg": float(np.degrees(np.arctan2(rot[1, 0], rot[0, 0]))), "det": float(np.linalg.det(jac))}


def linear_fits(xy: np.ndarray, phi: np.ndarray, env: str, min_states: int = 500) -> dict[str, object]:
    """:func:`_fit` over all states and per free cell of ``env``'s maze with ≥ ``min_states`` states (printed)."""
    geom = geometry_of(env)
    out: dict[str, object] = {"all": _fit(xy, phi)}
    print(f"all states: R² {out['all']['r2']:.3f}")  # type: ignore[index]
    rows, cols = geom.cells_of(xy)
    for i, j in geom.free_cells():
        cx, cy = geom.cell_center(i, j)
        inside = (rows == i) & (cols == j)
        if inside.sum() < min_states:
            continue
        row = _fit(xy[inside], phi[inside])
        out[f"cell ({cx:g}, {cy:g})"] = row
        print(f"cell ({cx:5.1f}, {cy:5.1f}): n {row['n']:6d}, R² {row['r2']:.3f}, singular values "
              f"{row['singular_values']}, rotation {row['rotation_deg']:6.1f}°")
    return out


def stored_states(obs: np.ndarray, xy: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """About ``n`` evenly strided (obs (n, D), xy (n, 2)) of a buffer's (slots, T + 1, ·) arrays."""
    stride = max(1, obs.shape[0] * obs.shape[1] // n)
    return obs.reshape(-1, obs.shape[-1])[::stride], xy.reshape(-1, 2)[::stride]


def fold_measures(xy: np.ndarray, phi: np.ndarray, env: str, delta: float, goal: np.ndarray | None = None,
                  pairs: int = 20000, seed: int = 0) -> dict[str, float]:
    """Does φ keep the maze's order? (N, 2) stored xy and their (N, 2) φ; ``goal`` (2,) defaults to the centre
    of the maze's goal cell. See ``--fold``."""
    from scipy.stats import spearmanr

    from lesc_core.envs.maze import GeodesicField

    geom = geometry_of(env)
    goal = np.asarray(geom.goal_xy if goal is None else goal, np.float64)
    along = GeodesicField(geom, goal).many(xy)
    at_goal = np.linalg.norm(xy - goal, axis=1) <= 1.0
    if not at_goal.any():
        raise ValueError("no stored state lies within 1 m of the goal: φ̄_g is undefined")
    d_goal = np.linalg.norm(phi - phi[at_goal].mean(0), axis=1)
    rest = np.flatnonzero(~at_goal)
    nearest = rest[np.argsort(d_goal[rest])[:50]]
    rng = np.random.default_rng(seed)
    i, j = rng.integers(0, len(xy), (2, pairs))
    close = np.linalg.norm(phi[i] - phi[j], axis=1) < delta
    apart = np.abs(along[i] - along[j]) > 2 * geom.cell_size
    return {"states": int(len(xy)), "goal_states": int(at_goal.sum()),
            "spearman_phi_to_goal_vs_along": float(spearmanr(d_goal, along).statistic),
            "median_along_m_of_50_phi_nearest_goal": float(np.median(along[nearest])),
            "close_pairs": int(close.sum()),
            "close_pairs_two_cells_apart": float(apart[close].mean()) if close.any() else float("nan")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--checkpoint", default=None, help="a ckpt-* name (default: the newest valid one)")
    ap.add_argument("--pairs", type=int, default=4000)
    ap.add_argument("--cells", action="store_true", help="also fit φ against xy, globally and per maze cell")
    ap.add_argument("--fold", action="store_true", help="also measure whether φ keeps the maze's order")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    ckpt = args.run_dir / "checkpoints" / args.checkpoint if args.checkpoint else find_checkpoint(args.run_dir)
    cfg = RunConfig.model_validate(load_config_file(ckpt / "config.json"))
    tensors = load_file(str(ckpt / "model.safetensors"))
    buf = np.load(ckpt / "buffer.npz")
    obs, xy = buf["obs"], buf["xy"]  # (slots, T + 1, D), (slots, T + 1, 2)
    net = phi_from_checkpoint(tensors, obs.shape[-1], cfg)
    rng = np.random.default_rng(0)
    c = cfg.task.c
    out: dict[str, object] = {"run_dir": home_relative(args.run_dir), "checkpoint": ckpt.name, "env": cfg.env,
                              "delta": cfg.value.delta, "tau": cfg.plan.tau, "r_g": cfg.task.r_g,
                              "box": cfg.high.action_scale, "c": c, "per_k": {}}
    with torch.no_grad():
        for k in sorted({1, max(1, c // 4), c}):
            s = rng.integers(0, obs.shape[0], args.pairs)
            t = rng.integers(0, obs.shape[1] - k, args.pairs)
            phi_0, phi_k = (net(torch.as_tensor(obs[s, t + j])).numpy() for j in (0, k))
            d_phi = np.linalg.norm(phi_k - phi_0, axis=1)
            d_xy = np.linalg.norm(xy[s, t + k] - xy[s, t], axis=1)
            moved = d_xy >= 0.05
            row = {"median_dphi": float(np.median(d_phi)), "median_dxy_m": float(np.median(d_xy)),
                   "median_units_per_m": float(np.median(d_phi[moved] / d_xy[moved]))}
            out["per_k"][str(k)] = row  # type: ignore[index]
            print(f"k = {k:3d}: median ‖Δφ‖ {row['median_dphi']:.3f}, median ‖Δxy‖ {row['median_dxy_m']:.3f} m, "
                  f"median {row['median_units_per_m']:.2f} φ-units per metre")
        states = obs.reshape(-1, obs.shape[-1])[::50]
        out["phi_std"] = net(torch.as_tensor(states)).numpy().std(0).tolist()
        out["xy_std_m"] = xy.reshape(-1, 2)[::50].std(0).tolist()
        if args.cells:
            states, where = stored_states(obs, xy, 200_000)
            out["cells"] = linear_fits(where, net(torch.as_tensor(states)).numpy(), cfg.env)
        if args.fold:
            states, where = stored_states(obs, xy, 100_000)
            out["fold"] = fold_measures(where, net(torch.as_tensor(states)).numpy(), cfg.env, cfg.value.delta)
            print("fold: " + ", ".join(f"{k} {v:.3g}" for k, v in out["fold"].items()))  # type: ignore[union-attr]
    print(f"φ std per dimension {np.round(out['phi_std'], 2)}, xy std {np.round(out['xy_std_m'], 2)} m; "
          f"δ {cfg.value.delta}, τ {cfg.plan.tau}, r_g {cfg.task.r_g}, box ±{cfg.high.action_scale} (φ-units)")
    dest = args.out or ROOT / "bench" / "results" / "probes" / f"phi_scale_{cfg.env.split('/')[-1]}.json"
    dest.write_text(json.dumps(out, indent=2))
    print(f"wrote {dest}")


if __name__ == "__main__":
    main()
