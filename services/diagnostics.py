"""Training diagnostics from ``metrics.jsonl``: is the low level reaching its subgoals, and is the agent
getting anywhere? Complements the eval curve when success is still 0.

Four panels against env steps, one line per run, each a rolling mean over ``window`` training episodes:

1. training-episode success (the f behind p, SPEC §3.10),
2. ``max_travel``: how far (m) an episode gets from its start,
3. ``subgoal_dist_start`` (dashed) and ``subgoal_dist_end`` (solid): ‖g − φ(s)‖ at a decision and when its
   segment ends; the gap is what the low level achieves,
4. ``subgoal_reached``: the fraction of segments that end within δ of the subgoal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from services.runio import read_metrics  # noqa: E402

__all__ = ["training_diagnostics", "plot_training_diagnostics"]

FIELDS = ("success", "max_travel", "subgoal_dist_start", "subgoal_dist_end", "subgoal_reached")


def _rolling(x: np.ndarray, window: int) -> np.ndarray:
    if len(x) == 0:
        return x
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0))
    n = np.minimum(np.arange(1, len(x) + 1), window)
    return (c[1:] - c[np.arange(1, len(x) + 1) - n]) / n


def training_diagnostics(run_dir: Path, window: int = 50) -> dict[str, np.ndarray]:
    """Rolling means of :data:`FIELDS` over a run's ``kind=train`` episode lines, keyed by field, plus
    ``env_steps``. Fields a run never logged come back as NaN arrays."""
    rows = [r for r in read_metrics(Path(run_dir) / "metrics.jsonl")
            if r.get("role") == "actor" and r.get("kind") == "train"]
    out: dict[str, np.ndarray] = {"env_steps": np.array([r["env_steps"] for r in rows], float)}
    for f in FIELDS:
        x = np.array([float(r.get(f, np.nan)) for r in rows], float)
        out[f] = _rolling(x, window) if not np.isnan(x).any() else x
    return out


def summarize_diagnostics(run_dir: Path, last: int = 100) -> dict[str, Any]:
    """Means of :data:`FIELDS` over the last ``last`` training episodes (None where not logged)."""
    rows = [r for r in read_metrics(Path(run_dir) / "metrics.jsonl")
            if r.get("role") == "actor" and r.get("kind") == "train"][-last:]
    res: dict[str, Any] = {"episodes_in_window": len(rows)}
    for f in FIELDS:
        vals = [float(r[f]) for r in rows if r.get(f) is not None]
        res[f"last{last}_{f}"] = float(np.mean(vals)) if vals else None
    return res


def plot_training_diagnostics(run_dirs: list[Path], output: Path, labels: list[str] | None = None,
                              window: int = 50) -> None:
    """Write the four-panel diagnostics figure (see the module docstring) for ``run_dirs``."""
    labels = labels or [Path(d).parent.name + "/" + Path(d).name for d in run_dirs]
    fig, axes = plt.subplots(1, 4, figsize=(20, 4))
    for d, label in zip(run_dirs, labels, strict=True):
        diag = training_diagnostics(Path(d), window)
        x = diag["env_steps"]
        (line,) = axes[0].plot(x, diag["success"], label=label)
        color = line.get_color()
        axes[1].plot(x, diag["max_travel"], color=color)
        axes[2].plot(x, diag["subgoal_dist_start"], color=color, linestyle="--", linewidth=0.8)
        axes[2].plot(x, diag["subgoal_dist_end"], color=color)
        axes[3].plot(x, diag["subgoal_reached"], color=color)
    titles = ("training-episode success", "max ‖xy_t − xy_0‖ per episode (m)",
              "‖g − φ(s)‖ at decision (--) and at segment end (—)", "segments ending within δ of g")
    for ax, title in zip(axes, titles, strict=True):
        ax.set_title(f"{title}\n(rolling mean over {window} training episodes)", fontsize=9)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x / 1e3:.0f}k"))
        ax.grid(True, linewidth=0.3, alpha=0.5)
    axes[0].legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=100)
    plt.close(fig)
