"""Training diagnostics from ``metrics.jsonl``: does each mechanism of LESC work? Complements the eval
curve when success is still 0 (issues 3 and 8).

Nine panels against env steps, one line per run; episode fields are rolling means over ``window``
training episodes that logged them:

1. training-episode success (the f behind p, docs/algorithm.md §3.10),
2. ``max_travel`` (solid): how far (m) an episode gets from its start, and ``maze_progress`` (dashed): how far
   it gets toward the goal *along the maze* (the start's geodesic distance minus the least one reached),
3. ``subgoal_dist_start`` (dashed) and ``subgoal_dist_end`` (solid): ‖g − φ(s)‖ at a decision and when its
   segment ends; the gap is what the low level achieves,
4. ``subgoal_reached``: the fraction of segments that end within δ of the subgoal,
5. ``path_found``: the fraction of exploratory decisions whose landmark graph had a path (R2),
6. ``alpha``: mean α of the exploratory decisions (Eq. 7; 1 while no landmark is reachable),
7. ``outward_step``: chosen candidate's distance from the start minus the agent's, per decision (R1),
8. ``hl_action_norm``: ‖a‖ of π_h's own subgoals against the box (R4),
9. per φ commit (markers): RMS move relative to φ's spread, and the spread's scale ratio (R3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from services.run.runio import read_metrics

__all__ = ["FIELDS", "RunDiagnostics", "commit_diagnostics", "plot_training_diagnostics", "summarize_diagnostics",
           "training_diagnostics"]

FIELDS = ("success", "max_travel", "maze_progress", "subgoal_dist_start", "subgoal_dist_end", "subgoal_reached",
          "path_found", "alpha", "outward_step", "hl_action_norm")
COMMIT_FIELDS = ("phi_rms_move", "phi_rms_move_rel", "phi_scale_ratio")


def _rolling(x: np.ndarray, window: int) -> np.ndarray:
    if len(x) == 0:
        return x
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0))
    n = np.minimum(np.arange(1, len(x) + 1), window)
    return (c[1:] - c[np.arange(1, len(x) + 1) - n]) / n


def _train_rows(run_dir: Path) -> list[dict[str, Any]]:
    return [r for r in read_metrics(Path(run_dir) / "metrics.jsonl")
            if r.get("role") == "actor" and r.get("kind") == "train"]


def training_diagnostics(run_dir: Path, window: int = 50) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """For each of :data:`FIELDS`: (env steps, rolling mean) over the run's ``kind=train`` episode lines
    that logged the field (exploration fields exist only on episodes with exploratory decisions)."""
    rows = _train_rows(run_dir)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for f in FIELDS:
        have = [r for r in rows if r.get(f) is not None]
        x = np.array([r["env_steps"] for r in have], float)
        out[f] = (x, _rolling(np.array([float(r[f]) for r in have], float), window))
    return out


def commit_diagnostics(run_dir: Path) -> dict[str, np.ndarray]:
    """``env_steps`` and :data:`COMMIT_FIELDS` of every ``phi_commit`` event that logged them."""
    rows = [r for r in read_metrics(Path(run_dir) / "metrics.jsonl")
            if r.get("event") == "phi_commit" and "phi_rms_move" in r]
    return {k: np.array([float(r[k]) for r in rows], float) for k in ("env_steps", *COMMIT_FIELDS)}


def summarize_diagnostics(run_dir: Path, last: int = 100) -> dict[str, Any]:
    """Means of :data:`FIELDS` over the last ``last`` training episodes (None where not logged), and the
    φ commits' largest relative move and scale change."""
    rows = _train_rows(run_dir)[-last:]
    res: dict[str, Any] = {"episodes_in_window": len(rows)}
    for f in FIELDS:
        vals = [float(r[f]) for r in rows if r.get(f) is not None]
        res[f"last{last}_{f}"] = float(np.mean(vals)) if vals else None
    commits = commit_diagnostics(run_dir)
    if commits["env_steps"].size:
        res["phi_commits"] = int(commits["env_steps"].size)
        res["phi_rms_move_rel_max"] = float(commits["phi_rms_move_rel"].max())
        res["phi_scale_ratio_range"] = [float(commits["phi_scale_ratio"].min()),
                                        float(commits["phi_scale_ratio"].max())]
    return res


def value_at(run_dir: Path, field: str, env_steps: int, window: int = 50) -> float | None:
    """The rolling mean of ``field`` at the last episode logged at or before ``env_steps``."""
    x, y = training_diagnostics(run_dir, window)[field]
    k = int(np.searchsorted(x, env_steps, side="right")) - 1
    return float(y[k]) if k >= 0 else None


PANELS = (
    ("success", "training-episode success"),
    ("max_travel", "max ‖xy_t − xy_0‖ (—) and progress along the maze (--) per episode (m)"),
    ("subgoal_dist", "‖g − φ(s)‖ at decision (--) and at segment end (—)"),
    ("subgoal_reached", "segments ending within δ of g"),
    ("path_found", "exploratory decisions with a landmark path"),
    ("alpha", "mean α of exploratory decisions"),
    ("outward_step", "outward step per exploratory decision (m)"),
    ("hl_action_norm", "‖a‖ of π_h's subgoals"),
    ("commits", "φ commits: RMS move / spread (o), scale ratio (x)"),
)


@dataclass(frozen=True)
class RunDiagnostics:
    """What the diagnostics figure draws of one run: per field of :data:`FIELDS` (env steps (n,), rolling mean
    (n,)), and the φ commits (``env_steps`` and :data:`COMMIT_FIELDS`, (m,) each). Built from a run directory or
    from the thinned series a report keeps (:meth:`to_json` / :meth:`from_json`), so a figure can be drawn again
    once the run directory is gone."""

    label: str
    train: dict[str, tuple[np.ndarray, np.ndarray]]
    commits: dict[str, np.ndarray]

    @classmethod
    def from_run(cls, run_dir: Path, label: str | None = None, window: int = 50) -> RunDiagnostics:
        d = Path(run_dir)
        return cls(label or f"{d.parent.name}/{d.name}", training_diagnostics(d, window), commit_diagnostics(d))

    def to_json(self, points: int = 250) -> dict[str, Any]:
        """The series thinned to at most ``points`` per field (every k-th of the rolling mean, and the last),
        rounded to 4 significant digits: a few kB per run."""
        def thin(x: np.ndarray, y: np.ndarray) -> list[list[float]]:
            keep = np.unique(np.r_[np.arange(0, len(x), max(1, -(-len(x) // points))), len(x) - 1]) if len(x) else []
            return [[int(x[i]), float(f"{y[i]:.4g}")] for i in keep]
        return {"label": self.label, "train": {f: thin(*xy) for f, xy in self.train.items()},
                "commits": {k: [int(v) if k == "env_steps" else float(f"{v:.6g}") for v in a]
                            for k, a in self.commits.items()}}

    @classmethod
    def from_json(cls, rec: dict[str, Any]) -> RunDiagnostics:
        def series(pairs: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
            a = np.array(pairs, float).reshape(-1, 2)
            return a[:, 0], a[:, 1]
        return cls(rec["label"], {f: series(rec["train"].get(f, [])) for f in FIELDS},
                   {k: np.array(rec["commits"].get(k, []), float) for k in ("env_steps", *COMMIT_FIELDS)})


def plot_training_diagnostics(run_dirs: Sequence[Path | RunDiagnostics], output: Path,
                              labels: list[str] | None = None, window: int = 50, note: str | None = None) -> None:
    """Write the nine-panel diagnostics figure (see the module docstring): one line per run directory or
    :class:`RunDiagnostics`; ``note`` is printed under the figure (e.g. runs it cannot draw)."""
    if labels is not None and len(labels) != len(run_dirs):
        raise ValueError(f"{len(labels)} labels for {len(run_dirs)} runs")
    runs = [r if isinstance(r, RunDiagnostics) else RunDiagnostics.from_run(Path(r), None, window) for r in run_dirs]
    fig = Figure(figsize=(18, 12))
    grid = fig.subplots(3, 3)
    axes = dict(zip([key for key, _ in PANELS], grid.ravel(), strict=True))
    for k, run in enumerate(runs):
        diag, commits, label = run.train, run.commits, labels[k] if labels else run.label
        (line,) = axes["success"].plot(*diag["success"], label=label)
        color = line.get_color()
        for key in ("max_travel", "subgoal_reached", "path_found", "alpha", "outward_step", "hl_action_norm"):
            axes[key].plot(*diag[key], color=color)
        axes["max_travel"].plot(*diag["maze_progress"], color=color, linestyle="--", linewidth=0.8)
        axes["subgoal_dist"].plot(*diag["subgoal_dist_start"], color=color, linestyle="--", linewidth=0.8)
        axes["subgoal_dist"].plot(*diag["subgoal_dist_end"], color=color)
        axes["commits"].plot(commits["env_steps"], commits["phi_rms_move_rel"], "o", color=color)
        axes["commits"].plot(commits["env_steps"], commits["phi_scale_ratio"], "x", color=color)
    for ax in axes.values():  # e.g. ‖a‖ of π_h when the planner makes every decision (explore.p_fixed = 1)
        if not any(len(line.get_xdata()) for line in ax.get_lines()):
            ax.text(0.5, 0.5, "no data in these runs", transform=ax.transAxes, ha="center", va="center")
            ax.set_xlim(axes["success"].get_xlim())
    axes["outward_step"].axhline(0.0, color="k", linewidth=0.5)
    axes["commits"].axhline(1.0, color="k", linewidth=0.5)
    for key, title in PANELS:
        ax = axes[key]
        rolled = "" if key == "commits" else f"\n(rolling mean over {window} training episodes)"
        ax.set_title(title + rolled, fontsize=9)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x / 1e3:.0f}k"))
        ax.grid(True, linewidth=0.3, alpha=0.5)
    axes["success"].legend(fontsize=8, loc="upper left")
    fig.tight_layout(rect=(0, 0.03, 1, 1) if note else None)
    if note:
        fig.text(0.01, 0.01, note, fontsize=9)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=90)
