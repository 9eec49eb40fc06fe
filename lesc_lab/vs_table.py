"""lesc against Stable-Baselines3 SAC+HER on gymnasium-robotics' mazes (issue 34), from the committed reports.

Reads ``bench/results/learning/vs_sac_her_<env>.json`` (written by ``bench/vs_sac_her.py report``; the system
``lesc`` is lesc with the settings file, as the README says to run it, ``sac-her`` is SB3's SAC+HER on the fixed
task; other systems are shown, never judged). Evaluations are put on one grid, the nearest multiple of the
evaluation interval (lesc evaluates at the end of the episode that crosses it, e.g. 140,400 → 140k).

Per system: each seed's first step at ≥ 0.8, their median (a seed that never reached it counts as later than
any step), the mean curve over the seeds that reached each step, its first step at ≥ 0.8 and the lowest mean
after it, and wall-clock and CPU seconds per env step. The targets, each ``met`` / ``not met`` only once both
systems have all their seeds at the budget, ``open`` before:

- ``within_2x_and_stays``: lesc's median first step ≤ 2 × SAC+HER's, and every lesc seed stays ≥ 0.8 after its
  first 0.8;
- ``no_later``: lesc reaches 0.8 (median first step), no later than SAC+HER's median first step;
- ``above_from_midpoint``: lesc's mean ≥ SAC+HER's at every evaluation both have from half the budget on, and
  lesc's mean reaches 0.8.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from typing import Any

VS_TARGETS: dict[str, dict[str, Any]] = {
    "PointMaze_UMaze-v3": {"budget": 200_000, "seeds": 3, "every": 10_000, "rule": "within_2x_and_stays"},
    "PointMaze_Medium-v3": {"budget": 500_000, "seeds": 3, "every": 10_000, "rule": "no_later"},
    "PointMaze_Large-v3": {"budget": 1_000_000, "seeds": 2, "every": 10_000, "rule": "above_from_midpoint"},
    "AntMaze_UMaze-v5": {"budget": 1_000_000, "seeds": 2, "every": 25_000, "rule": "above_from_midpoint"},
}
"""Issue 34's table: budget, seeds per system, evaluation interval and the target's rule, per env."""

RULE_TEXT = {
    "within_2x_and_stays": "lesc ≥ 0.8 within 2× SAC+HER's steps and stays",
    "no_later": "lesc ≥ 0.8 no later than SAC+HER",
    "above_from_midpoint": "lesc's mean ≥ SAC+HER's from the midpoint on, lesc ≥ 0.8",
}
LESC, SAC_HER = "lesc", "sac-her"
Curve = dict[int, float]


def seed_curves(system: dict[str, Any], every: int) -> list[Curve]:
    """Each run's evaluations on the grid of ``every`` env steps."""
    return [{int(round(s / every)) * every: float(v) for s, v in run["evals"]} for run in system["runs"]]


def first_at(curve: Curve, level: float = 0.8) -> int | None:
    return next((s for s in sorted(curve) if curve[s] >= level), None)


def mean_curve(curves: list[Curve]) -> Curve:
    """The mean over the curves that have each step."""
    steps = sorted(set().union(*curves)) if curves else []
    return {s: statistics.fmean(c[s] for c in curves if s in c) for s in steps}


def median_first(firsts: list[int | None]) -> float | None:
    """The median of the seeds' first steps, a seed that never got there counting as infinitely late (None when
    that is where the median falls, or without seeds)."""
    if not firsts:
        return None
    med = statistics.median(math.inf if f is None else float(f) for f in firsts)
    return None if math.isinf(med) else med


def _per_step(runs: list[dict[str, Any]], key: str) -> float | None:
    values = [float(r[key]) for r in runs if r.get(key) is not None]
    return statistics.fmean(values) if values else None


def system_figures(system: dict[str, Any], spec: dict[str, Any]) -> dict[str, Any]:
    curves = seed_curves(system, spec["every"])
    firsts = [first_at(c) for c in curves]
    mean = mean_curve(curves)
    mean_first = first_at(mean)
    return {
        "seeds": [r.get("seed") for r in system["runs"]],
        "last_steps": [max(c) if c else 0 for c in curves],
        "complete": len(curves) >= spec["seeds"] and all(c and max(c) >= spec["budget"] for c in curves),
        "firsts": firsts, "median_first": median_first(firsts),
        "stays": all(min(v for s, v in c.items() if s >= f) >= 0.8 for c, f in zip(curves, firsts, strict=True)
                     if f is not None),
        "mean_first": mean_first,
        "mean_lowest_after_first": min(v for s, v in mean.items() if s >= mean_first) if mean_first else None,
        "mean_curve": mean,
        "wall_s_per_step": _per_step(system["runs"], "wall_s_per_step"),
        "cpu_s_per_step": _per_step(system["runs"], "cpu_s_per_step"),
    }


def judge(rule: str, lesc: dict[str, Any], sac: dict[str, Any], budget: int) -> bool:
    """Whether lesc passes ``rule`` against SAC+HER on these figures."""
    lf, sf = lesc["median_first"], sac["median_first"]
    if rule == "within_2x_and_stays":
        return lf is not None and (sf is None or lf <= 2 * sf) and lesc["stays"]
    if rule == "no_later":
        return lf is not None and (sf is None or lf <= sf)
    common = [s for s in lesc["mean_curve"] if s in sac["mean_curve"] and s >= budget // 2]
    return (lesc["mean_first"] is not None and bool(common)
            and all(lesc["mean_curve"][s] >= sac["mean_curve"][s] for s in common))


def env_result(env: str, report: dict[str, Any]) -> dict[str, Any]:
    spec = VS_TARGETS[env]
    systems = {name: system_figures(s, spec) for name, s in report["systems"].items()}
    lesc, sac = systems.get(LESC), systems.get(SAC_HER)
    if lesc is None or sac is None:
        state = "open"
    else:
        passed = judge(spec["rule"], lesc, sac, spec["budget"])
        state = ("met" if passed else "not met") if lesc["complete"] and sac["complete"] else "open"
    return {"env": env, **spec, "state": state, "systems": systems}


def vs_results(results: Path) -> list[dict[str, Any]]:
    """One result per env of :data:`VS_TARGETS` with a committed report."""
    out = []
    for env in VS_TARGETS:
        path = results / f"vs_sac_her_{env}.json"
        if path.exists():
            out.append(env_result(env, json.loads(path.read_text())))
    return out


def _k(step: float | None) -> str:
    if step is None:
        return "never"
    step = int(step)
    return f"{step // 10**6}M" if step % 10**6 == 0 else f"{step / 1000:g}k"


def _firsts(s: dict[str, Any], budget: int) -> str:
    """Each seed's first step at ≥ 0.8: "never" once it has run to the budget without one, "not by <step>" before."""
    return ", ".join(_k(f) if f is not None or last >= budget else f"not by {_k(last)}"
                     for f, last in zip(s["firsts"], s["last_steps"], strict=True))


def target_row(r: dict[str, Any]) -> tuple[str, str, str]:
    """(target, state, figures) for the README's results table."""
    figs = "; ".join(
        f"{name}: median first ≥ 0.8 {_k(s['median_first']) if s['complete'] or s['median_first'] else 'not yet'} "
        f"(seeds {_firsts(s, r['budget'])})" for name, s in r["systems"].items() if name in (LESC, SAC_HER))
    return f"{r['env']} vs SB3 SAC+HER: {RULE_TEXT[r['rule']]}", r["state"], figs or "not started"


def _sec(v: float | None) -> str:
    return "-" if v is None else f"{v:.4f}"


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| env | system | seeds, evaluated to | each seed's first ≥ 0.8 | mean first ≥ 0.8 (lowest after) "
             "| wall / CPU s per env step |", "|---|---|---|---|---|---|"]
    for r in rows:
        for name, s in r["systems"].items():
            reached = ", ".join(f"s{seed} {_k(last)}" for seed, last in zip(s["seeds"], s["last_steps"], strict=True))
            low = "" if s["mean_lowest_after_first"] is None else f" ({s['mean_lowest_after_first']:.2f})"
            lines.append(f"| {r['env']} | {name} | {reached} of {_k(r['budget'])} | "
                         f"{_firsts(s, r['budget'])} | {_k(s['mean_first']) if s['mean_first'] else '-'}{low} | "
                         f"{_sec(s['wall_s_per_step'])} / {_sec(s['cpu_s_per_step'])} |")
    return "\n".join(lines)


BEGIN, END = "<!-- vs:begin (lesc_lab/targets.py --readme) -->", "<!-- vs:end -->"
