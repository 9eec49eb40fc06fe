"""One results row per maze and setting (issue 33), from the committed campaign reports.

For each group of ``lesc`` runs: the seeds (held-out ones marked), the first evaluation step at which the mean
over the seeds that have reached it is ≥ 0.8, and the mean success with its 95 % t-interval at 500k, at 1M and at
the group's budget (over the seeds that have reached that step; ``n`` says how many). Written by
``python -m lesc_lab.targets --readme`` into the README between its ``mazes`` markers, and into ``targets.json``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from scipy import stats

Evals = list[tuple[int, float]]

HELDOUT_SEEDS = (3, 4)
"""Seeds no setting was chosen on (issue 33)."""

MAZE_GROUPS: tuple[tuple[str, str, str], ...] = (
    ("Point Maze", "learn_PointMaze_R32", "R32"),
    ("Point Maze", "heldout_PointMaze", "configs/point-maze.yaml (R33)"),
    ("Ant Maze U", "learn_AntMaze_R31", "R31"),
    ("Ant Maze U", "heldout_AntMaze", "configs/ant-maze.yaml (R33)"),
    ("Ant Push", "heldout_AntPush", "configs/ant-maze.yaml (R33)"),
    ("Ant Maze W", "heldout_AntMazeW", "configs/ant-maze.yaml (R33)"),
    ("Ant FourRooms", "heldout_AntFourRooms", "configs/ant-maze.yaml (R33)"),
    ("Ant Maze Images", "heldout_AntMazeImages", "configs/ant-maze.yaml (R33)"),
)
"""(maze, plan group, setting): the rows, in order."""


def mean_interval(values: list[float]) -> tuple[float, float | None]:
    """Mean and the 95 % t-interval's half-width (None for one value)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, None
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    return mean, float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n))


def at_step(curves: list[dict[int, float]], step: int) -> dict[str, Any] | None:
    """Mean, half-width and n over the curves that have an evaluation at ``step``; None if none has."""
    values = [c[step] for c in curves if step in c]
    if not values:
        return None
    mean, half = mean_interval(values)
    return {"mean": mean, "half_width": half, "n": len(values)}


def group_row(maze: str, group: str, setting: str, entries: list[dict[str, Any]],
              evals: dict[str, Evals]) -> dict[str, Any]:
    """One row: ``entries`` are the group's ``lesc`` plan entries, ``evals`` its report's curves by entry dir."""
    entries = sorted(entries, key=lambda e: e["seed"])
    curves = [dict((s, v) for s, v in evals.get(e["dir"], []) if s <= int(e["steps"])) for e in entries]
    budget = max((int(e["steps"]) for e in entries), default=0)
    steps = sorted(set().union(*curves)) if curves else []
    first = next((s for s in steps if (m := at_step(curves, s)) is not None and m["mean"] >= 0.8), None)
    return {"maze": maze, "group": group, "setting": setting, "budget": budget,
            "seeds": [e["seed"] for e in entries],
            "heldout": [e["seed"] for e in entries if e["seed"] in HELDOUT_SEEDS],
            "started": sum(bool(c) for c in curves), "last_step": steps[-1] if steps else None,
            "first_mean_at_0.8": first, "at_500k": at_step(curves, 500_000), "at_1M": at_step(curves, 1_000_000),
            "at_budget": at_step(curves, budget) if budget else None}


def maze_rows(plan: list[dict[str, Any]], results: Path) -> list[dict[str, Any]]:
    from lesc_lab.targets import report_evals

    rows = []
    for maze, group, setting in MAZE_GROUPS:
        entries = [e for e in plan if e["group"] == group and e.get("preset", "lesc") == "lesc"
                   and not e.get("parked")]
        if entries:
            rows.append(group_row(maze, group, setting, entries, report_evals(results, group)))
    return rows


def _cell(m: dict[str, Any] | None) -> str:
    if m is None:
        return "-"
    half = "" if m["half_width"] is None else f" ± {m['half_width']:.2f}"
    return f"{m['mean']:.2f}{half} (n {m['n']})"


def _k(step: int | None) -> str:
    if step is None:
        return "-"
    return f"{step // 10**6}M" if step % 10**6 == 0 else f"{step // 1000}k" if step % 1000 == 0 else f"{step:,}"


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| maze | setting | seeds (**held out**) | evaluated to | first mean ≥ 0.8 | at 500k | at 1M "
             "| at budget |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        seeds = ", ".join(f"**{s}**" if s in r["heldout"] else str(s) for s in r["seeds"])
        lines.append(f"| {r['maze']} | {r['setting']} | {seeds} | {_k(r['last_step'])} of {_k(r['budget'])} "
                     f"({r['started']} of {len(r['seeds'])} started) | {_k(r['first_mean_at_0.8'])} | "
                     f"{_cell(r['at_500k'])} | {_cell(r['at_1M'])} | {_cell(r['at_budget'])} |")
    return "\n".join(lines)


BEGIN, END = "<!-- mazes:begin (lesc_lab/targets.py --readme) -->", "<!-- mazes:end -->"
