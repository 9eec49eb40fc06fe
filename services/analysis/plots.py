"""Figures from run directories: learning curves and the paper's measure figure (Figure 3).

* :func:`plot_curves` — evaluation success rate vs env steps, mean and 95 % t-interval over the runs
  of each (env, preset) group, one subplot per env, optionally the numbers as CSV.
* :func:`plot_measures` — prospect, novelty and the Eq. 8 score of one planner decision from a saved
  checkpoint, drawn over the maze with landmarks, the planned path and the chosen subgoal.
"""

from __future__ import annotations

import csv as csv_mod
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from lesc_core.config import RunConfig
from lesc_core.envs import env_spec, make_env
from lesc_core.planning.decision import SubgoalDecision
from lesc_core.roles.planner import Planner
from services.envtools import draw_maze
from services.run.restore import planner_from_run
from services.run.runio import read_metrics, read_run_config

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "CurveRow", "EvalCurve", "curve_rows", "load_eval_curve", "plot_curves", "plot_measures",
]

CurveRow = dict[str, Any]
"""One CSV row: env, preset, env_steps, mean, ci_low, ci_high, n_runs."""
CSV_COLUMNS = ("env", "preset", "env_steps", "mean", "ci_low", "ci_high", "n_runs")


# ---------------------------------------------------------------------------------------- curves
@dataclass(frozen=True)
class EvalCurve:
    """One run's evaluation curve and the facts a figure's title needs.

    ``steps`` (n,) int64 sorted, one entry per evaluated step; ``success`` (n,) float64 in [0, 1]. Built from a run
    directory (:meth:`from_run`) or from the record a committed report keeps of a run whose directory is gone."""

    env: str
    preset: str
    T: int
    episodes: int
    steps: np.ndarray
    success: np.ndarray
    val_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """The validation evaluations the freeze reads (R33), when the run had them: steps and success."""
    val_success: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float64))

    @classmethod
    def from_run(cls, run_dir: Path) -> EvalCurve:
        cfg, steps, sr = load_eval_curve(run_dir)
        v_steps, v_sr = load_eval_curve(run_dir, "validation")[1:] if _has_validation(run_dir) else (
            np.zeros(0, np.int64), np.zeros(0, np.float64))
        return cls(env=cfg.env, preset=cfg.preset, T=int(cfg.env_kwargs.get("max_episode_steps", env_spec(cfg.env).T)),
                   episodes=cfg.eval.episodes, steps=steps, success=sr, val_steps=v_steps, val_success=v_sr)

    @classmethod
    def from_evals(cls, env: str, preset: str, episodes: int, evals: list[tuple[int, float]],
                   T: int | None = None) -> EvalCurve:
        """From ``[(env_steps, success), …]``; a step listed twice keeps its last value, as in a run directory."""
        if not evals:
            raise ValueError(f"{env} {preset}: no evaluations")
        by_step = {int(s): float(v) for s, v in evals}
        steps = np.array(sorted(by_step), dtype=np.int64)
        return cls(env=env, preset=preset, T=env_spec(env).T if T is None else int(T), episodes=int(episodes),
                   steps=steps, success=np.array([by_step[int(s)] for s in steps], dtype=np.float64))


def _has_validation(run_dir: Path) -> bool:
    path = Path(run_dir) / "metrics.jsonl"
    return path.exists() and '"validation_success_rate"' in path.read_text()


def load_eval_curve(run_dir: Path, kind: str = "report") -> tuple[RunConfig, np.ndarray, np.ndarray]:
    """(config, env_steps, success_rate) of one run's evaluator lines, sorted by steps: the reported evaluation
    (``kind="report"``) or the validation one the freeze reads (``"validation"``).

    A step evaluated twice (e.g. after a resume) keeps its last value. Raises ``FileNotFoundError``
    without ``config.yaml``/``metrics.jsonl`` and ``ValueError`` when there is no eval line.
    """
    key = "eval_success_rate" if kind == "report" else "validation_success_rate"
    run_dir = Path(run_dir)
    for name in ("config.yaml", "metrics.jsonl"):
        if not (run_dir / name).exists():
            raise FileNotFoundError(f"{run_dir}: no {name} — is this a lesc run directory?")
    cfg = read_run_config(run_dir)
    by_step: dict[int, float] = {}
    for rec in read_metrics(run_dir / "metrics.jsonl"):
        if rec.get("role") == "evaluator" and rec.get(key) is not None and "env_steps" in rec:
            by_step[int(rec["env_steps"])] = float(rec[key])
    if not by_step:
        raise ValueError(f"{run_dir}: metrics.jsonl has no evaluator lines (role == 'evaluator' with "
                         f"eval_success_rate); the run never reached an evaluation (eval.every = {cfg.eval.every})")
    steps = np.array(sorted(by_step), dtype=np.int64)
    return cfg, steps, np.array([by_step[int(s)] for s in steps], dtype=np.float64)


def _group_stats(curves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    """Grid, mean, ci_low, ci_high, n over runs. Identical milestones are used as they are; otherwise
    every run is linearly interpolated onto the union grid within its own evaluated range only."""
    if all(np.array_equal(curves[0][0], s) for s, _ in curves):
        grid = curves[0][0]
        ys = np.stack([y for _, y in curves])
    else:
        grid = np.unique(np.concatenate([s for s, _ in curves]))
        ys = np.full((len(curves), grid.size), np.nan)
        for k, (s, y) in enumerate(curves):
            inside = (grid >= s[0]) & (grid <= s[-1])
            ys[k, inside] = np.interp(grid[inside], s, y)
    n = np.sum(~np.isnan(ys), axis=0)
    mean = np.nanmean(ys, axis=0)
    lo, hi = mean.copy(), mean.copy()
    multi = n >= 2
    if multi.any():
        sd = np.nanstd(ys[:, multi], axis=0, ddof=1)
        half = stats.t.ppf(0.975, n[multi] - 1) * sd / np.sqrt(n[multi])
        lo[multi], hi[multi] = mean[multi] - half, mean[multi] + half
    return grid, mean, lo, hi, n


def curve_rows(run_dirs: Sequence[Path | EvalCurve], labels: list[str] | None = None
               ) -> tuple[list[CurveRow], dict[str, dict[str, Any]]]:
    """CSV rows for every (env, preset) group, and per env the title facts (r_succ, T, eval episodes).
    Each run is a run directory or an :class:`EvalCurve`. ``labels`` (one per run) groups by label instead of
    preset: the arms of an A/B that share a preset; the rows' ``preset`` field then holds the label."""
    if labels is not None and len(labels) != len(run_dirs):
        raise ValueError(f"{len(labels)} labels for {len(run_dirs)} runs")
    if not run_dirs:
        raise ValueError("plot_curves needs at least one run directory")
    groups: OrderedDict[tuple[str, str], list[tuple[np.ndarray, np.ndarray]]] = OrderedDict()
    env_info: dict[str, dict[str, Any]] = {}
    for i, run in enumerate(run_dirs):
        c = run if isinstance(run, EvalCurve) else EvalCurve.from_run(Path(run))
        groups.setdefault((c.env, labels[i] if labels else c.preset), []).append((c.steps, c.success))
        info = env_info.setdefault(c.env, {"r_succ": env_spec(c.env).success_radius, "T": set(), "episodes": set()})
        info["T"].add(c.T)
        info["episodes"].add(c.episodes)
    rows: list[CurveRow] = []
    for (env, preset), curves in groups.items():
        grid, mean, lo, hi, n = _group_stats(curves)
        rows += [{"env": env, "preset": preset, "env_steps": int(g), "mean": float(m), "ci_low": float(a),
                  "ci_high": float(b), "n_runs": int(k)} for g, m, a, b, k in zip(grid, mean, lo, hi, n, strict=True)]
    return rows, env_info


def plot_curves(run_dirs: Sequence[Path | EvalCurve], output: Path, csv: Path | None = None,
                labels: list[str] | None = None, earlier: Sequence[tuple[str, EvalCurve]] = ()) -> None:
    """Eval success rate vs env steps: one subplot per env, one line per preset (mean over seeds)
    with a shaded 95 % t-interval (n ≥ 2; drawn clipped to [0, 1], written unclipped to ``csv``).

    Args:
        run_dirs: run directories or :class:`EvalCurve` s (any mix of envs, presets and seeds).
        output: the PNG to write.
        csv: optional CSV with columns env, preset, env_steps, mean, ci_low, ci_high, n_runs.
        labels: optional, one per run: one line per label instead of per preset (see :func:`curve_rows`).
        earlier: ``(label, curve)`` of earlier runs of the same entries (a run started again after its directory
            was lost is another sample): each drawn as a thin dotted line of its own, in no mean and not in ``csv``.
    Raises:
        ValueError: a run without evaluator lines (naming the run), or no runs.
        FileNotFoundError: a directory that is not a run directory.
    """
    loaded = [run if isinstance(run, EvalCurve) else EvalCurve.from_run(Path(run)) for run in run_dirs]
    rows, env_info = curve_rows(loaded, labels)
    curves_of: dict[tuple[str, str], list[EvalCurve]] = {}
    for i, c in enumerate(loaded):
        curves_of.setdefault((c.env, labels[i] if labels else c.preset), []).append(c)
    envs = list(env_info)
    fig = Figure(figsize=(5.5 * len(envs), 4))
    axes = fig.subplots(1, len(envs), squeeze=False)
    for ax, env in zip(axes[0], envs, strict=True):
        env_rows = [r for r in rows if r["env"] == env]
        for preset in dict.fromkeys(r["preset"] for r in env_rows):
            pr = [r for r in env_rows if r["preset"] == preset]
            x = np.array([r["env_steps"] for r in pr])
            m = np.array([r["mean"] for r in pr])
            n_min, n_max = min(r["n_runs"] for r in pr), max(r["n_runs"] for r in pr)
            n_label = str(n_max) if n_min == n_max else f"{n_min}–{n_max}"  # runs of unequal length: n per step
            (line,) = ax.plot(x, m, marker="o", markersize=3, label=f"{preset} (n={n_label})")
            if n_max >= 2:
                lo = np.clip([r["ci_low"] for r in pr], 0.0, 1.0)
                hi = np.clip([r["ci_high"] for r in pr], 0.0, 1.0)
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
            val = [(c.val_steps, c.val_success) for c in curves_of[(env, preset)] if c.val_steps.size]
            if val:  # the freeze's own episodes, apart from the reported curve
                grid, vmean, *_ = _group_stats(val)
                ax.plot(grid, vmean, linestyle="--", linewidth=1.0, color=line.get_color(),
                        label=f"{preset}: validation (the freeze reads it)")
        for k, (label, c) in enumerate(e for e in earlier if e[1].env == env):
            ax.plot(c.steps, c.success, linestyle=":", linewidth=1.0, color="0.4", marker="x+1234"[k % 6],
                    markersize=4, label=label)
        info = env_info[env]
        t_str = "/".join(str(t) for t in sorted(info["T"]))
        n_str = "/".join(str(e) for e in sorted(info["episodes"]))
        ax.set_title(f"{env}  (r_succ={info['r_succ']:g}, T={t_str})\neval: {n_str} episodes, deterministic, "
                     "stop at success", fontsize=9)
        ax.set_xlabel("env steps")
        ax.set_ylabel("reported eval success rate")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.legend(fontsize=8, loc="best", title=f"{'run' if labels else 'preset'} (mean, 95% CI)",
                  title_fontsize=7)
    fig.tight_layout()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    if csv is not None:
        csv = Path(csv)
        csv.parent.mkdir(parents=True, exist_ok=True)
        with csv.open("w", newline="") as f:
            w = csv_mod.DictWriter(f, fieldnames=CSV_COLUMNS)
            w.writeheader()
            w.writerows(rows)


# -------------------------------------------------------------------------------------- measures
def _overlay(ax: Axes, planner: Planner, d: SubgoalDecision, s_xy: np.ndarray, goal: np.ndarray) -> None:
    """Landmarks, planned path, s_t, goal, l_sel (nearest pool state in φ) and the chosen subgoal."""
    pxy = planner.pool_xy
    if d.landmark_index.size:
        lm = pxy[d.landmark_index]
        ax.scatter(lm[:, 0], lm[:, 1], marker="s", s=28, facecolor="none", edgecolor="k", linewidth=1.0,
                   zorder=5, label="landmarks")
    if d.path:
        chain = np.array([s_xy] + [pxy[n.index] if n.index >= 0 else goal for n in d.path])
        ax.plot(chain[:, 0], chain[:, 1], "-", color="tab:orange", linewidth=1.6, zorder=6, label="planned path")
    l_idx = int(np.argmin(np.linalg.norm(planner.pool_phi - d.l_sel, axis=1)))
    ax.plot(*pxy[l_idx], marker="X", color="magenta", markeredgecolor="k", markersize=11, zorder=8, label="l_sel")
    ax.plot(*s_xy, marker="o", color="tab:blue", markeredgecolor="k", markersize=9, zorder=8, label="s_t")
    if d.chosen is not None:
        ax.plot(*pxy[d.chosen.index], marker="P", color="yellow", markeredgecolor="k", markersize=12, zorder=9,
                label="chosen subgoal")


def plot_measures(
    run_dir: Path, output: Path, checkpoint: str = "latest", seed: int = 0,
    state_xy: tuple[float, float] | None = None, random_episodes: int = 20,
) -> None:
    """Figure 3 of the paper for a saved checkpoint: the candidate set of one decision at s_t, at the
    candidates' true xy, coloured by prospect P (Eq. 4), novelty N (Eq. 6) and the score
    (1−α)P̃+αÑ (Eq. 8), with landmarks, the planned path, s_t, goal, l_sel and the chosen subgoal.

    Args:
        run_dir: run directory with a checkpoint (``buffer.npz`` in it is used as the pool if present).
        output: the PNG to write.
        checkpoint: ``"latest"`` or a checkpoint directory.
        seed: seed of the env reset giving s_t, of the random pool, and of the planner's draws.
        state_xy: put s_t at this xy instead of the env's fixed start.
        random_episodes: pool size (episodes) when the checkpoint has no ``buffer.npz``.
    """
    run_dir = Path(run_dir)
    planner, state, source = planner_from_run(run_dir, checkpoint, seed, random_episodes)
    cfg = planner.cfg
    env = make_env(cfg.env, **cfg.env_kwargs)
    o, _ = env.reset(seed=seed, options=None if state_xy is None else {"xy": state_xy})
    env.close()
    obs = o["observation"].astype(np.float32)
    s_xy, goal = o["achieved_goal"].astype(np.float32), o["desired_goal"].astype(np.float32)
    d = planner.decide(obs, goal, want_candidates=True)
    cs = d.candidates
    fig = Figure(figsize=(16, 5.6))
    axes = fig.subplots(1, 3)
    panels = (("prospect P (Eq. 4)", "viridis", None if cs is None else cs.P),
              ("novelty N (Eq. 6)", "magma", None if cs is None else cs.N),
              (f"score (1−α)P̃+αÑ, α={d.alpha:.2f} (Eq. 8)", "coolwarm", None if cs is None else cs.score))
    for ax, (name, cmap, values) in zip(axes, panels, strict=True):
        draw_maze(ax, cfg.env, goal=tuple(goal), show_start=False, title=name)
        if cs is not None and cs.index.size:
            cxy = planner.pool_xy[cs.index]
            sc = ax.scatter(cxy[:, 0], cxy[:, 1], c=values, cmap=cmap, s=10, alpha=0.85, zorder=4,
                            edgecolors="none")
            fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.03)
        else:
            ax.text(0.5, 0.02, "no candidates within r_g", transform=ax.transAxes, ha="center", color="red")
        _overlay(ax, planner, d, s_xy, goal)
        ax.title.set_fontsize(10)
    axes[0].legend(loc="upper right", fontsize=7, framealpha=0.85)
    fig.suptitle(f"{cfg.env} [{cfg.preset}] · checkpoint at {int(state['env_steps']):,} env steps · "
                 f"α = {d.alpha:.3f} · V(s_t, l_sel) = {d.v_sel:.2f} · path_found = {d.path_found} · "
                 f"|C| = {d.n_candidates}, |L| = {d.n_landmarks} · pool: {source}", fontsize=10)
    fig.tight_layout()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=100)
