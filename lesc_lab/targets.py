"""Issue 8's learning targets, checked in one command from the committed campaign reports.

    python lesc_lab/targets.py                          # reads bench/results/learning/<group>.json, writes targets.json
    python lesc_lab/campaign.py --root ~/lesc-runs --report-only --only ab/r31/ ab/r32/ && python lesc_lab/targets.py

Each target names the ``lesc_lab/campaign.yaml`` group whose entries answer it and reads the evaluation lists that
``lesc_lab/campaign.py`` wrote into that group's report (``runs[i].evals``, 50-episode evaluations). A target is
``met`` only when every entry it needs has reached its budget and passes; otherwise it is ``open`` (runs missing
or unfinished) or ``not met`` (finished and failing), with the figures either way:

- **point**: on each seed, eval success ≥ 0.9 at the budget, and no evaluation below 0.5 once the seed has
  first reached 0.8;
- **ant_u**: the mean over the seeds reaches 0.8 at some evaluation step by the budget (1M), each seed run to
  that budget;
- **ablations**: `lesc` above each ablation, comparing mean eval success over the evaluation steps that both
  runs have, once each ablation has reached its budget;
- **vs SAC+HER** (issue 34): lesc against SB3 SAC+HER on gymnasium-robotics' mazes, by the rules of
  :mod:`lesc_lab.vs_table`, from ``vs_sac_her_<env>.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from lesc_lab import maze_table, vs_table
from lesc_lab.campaign import ARCHIVE, DEFAULT_PLAN, load_plan
from lesc_lab.maze_table import maze_rows
from lesc_lab.readme import replace_block
from lesc_lab.vs_table import target_row as vs_target_row
from lesc_lab.vs_table import vs_results

ROOT = Path(__file__).resolve().parents[1]

Evals = list[tuple[int, float]]

TARGETS: dict[str, dict[str, Any]] = {
    "point": {"group": "learn_PointMaze_R32", "success": 0.9, "first": 0.8, "floor": 0.5},
    "ant_u": {"group": "learn_AntMaze_R31", "success": 0.8},
    "ablations": {"group": "learn_AntMaze_R31_ablations"},
    # the settings files (R33: the freeze on validation episodes) on seeds they were not chosen on (issue 33)
    "heldout_ant": {"group": "heldout_AntMaze", "success": 0.8, "heldout": (3, 4)},
    "heldout_point": {"group": "heldout_PointMaze", "success": 0.9, "first": 0.9, "floor": 0.0},
    "mazes": {"groups": {"heldout_AntPush": 0.5, "heldout_AntMazeW": 0.5, "heldout_AntFourRooms": 0.0,
                         "heldout_AntMazeImages": 0.0}},
    "heldout_ablations": {"group": "heldout_AntMaze_ablations"},
}
"""Each target: the plan group(s) whose committed reports answer it, and its thresholds."""


def report_evals(results: Path, group: str) -> dict[str, Evals]:
    """``{entry dir: [(env_steps, success), …]}`` from the group's committed report (empty if none)."""
    path = results / f"{group}.json"
    if not path.exists():
        return {}
    runs = json.loads(path.read_text()).get("runs", [])
    return {r["dir"]: [(int(s), float(v)) for s, v in r.get("evals", [])] for r in runs if "dir" in r}


def report_earlier(results: Path, group: str) -> dict[str, list[Evals]]:
    """``{entry dir: [evals of each earlier run]}``: the runs of an entry that a run started again from zero
    replaced (``earlier_runs`` of the report; other samples of the same entry, shown, never counted)."""
    path = results / f"{group}.json"
    if not path.exists():
        return {}
    kept = json.loads(path.read_text()).get("earlier_runs", {})
    return {d: [[(int(s), float(v)) for s, v in r["evals"]] for r in runs] for d, runs in kept.items()}


def _means_over_common(control: dict[int, float], ablation: dict[int, float]) -> tuple[list[int], float | None,
                                                                                      float | None]:
    common = sorted(set(control) & set(ablation))
    if not common:
        return common, None, None
    return common, sum(control[s] for s in common) / len(common), sum(ablation[s] for s in common) / len(common)


def at_budget(evals: Evals, budget: int) -> float | None:
    """The evaluation at the budget, or None while the run has not reached it."""
    return next((v for s, v in reversed(evals) if s >= budget), None)


def point_target(entries: list[dict[str, Any]], evals: dict[str, Evals], success: float, first: float,
                 floor: float) -> dict[str, Any]:
    seeds, state = [], "met" if entries else "open"
    for e in sorted(entries, key=lambda r: r["seed"]):
        ev = evals.get(e["dir"], [])
        final = at_budget(ev, int(e["steps"]))
        reached = next((s for s, v in ev if v >= first), None)
        low = None if reached is None else min(v for s, v in ev if s >= reached)
        passed = final is not None and final >= success and low is not None and low >= floor
        seeds.append({"seed": e["seed"], "dir": e["dir"], "at_budget": final, "first_at": reached,
                      "lowest_after_first": low, "passes": passed})
        if final is None:
            state = "open" if state == "met" else state
        elif not passed:
            state = "not met"
    return {"state": state, "seeds": seeds}


def mean_curve_target(entries: list[dict[str, Any]], evals: dict[str, Evals], success: float) -> dict[str, Any]:
    if not entries:
        return {"state": "open", "seeds": [], "mean_first_at": None, "mean_at_last_common": None, "at_budget": []}
    budget = max(int(e["steps"]) for e in entries)
    curves = [dict(evals.get(e["dir"], [])) for e in entries]
    common = sorted(set.intersection(*(set(c) for c in curves))) if curves else []
    mean = [(s, sum(c[s] for c in curves) / len(curves)) for s in common if s <= budget]
    reached = next((s for s, v in mean if v >= success), None)
    finals = [at_budget(sorted(c.items()), int(e["steps"])) for c, e in zip(curves, entries, strict=True)]
    finished = all(f is not None for f in finals)  # like every target: met only once each seed has its budget
    state = "open" if not finished else "met" if reached is not None else "not met"
    return {"state": state, "seeds": [e["seed"] for e in entries], "mean_first_at": reached,
            "mean_at_last_common": mean[-1] if mean else None, "at_budget": finals}


def ablation_target(entries: list[dict[str, Any]], evals: dict[str, Evals],
                    earlier: dict[str, list[Evals]] | None = None) -> dict[str, Any]:
    """Each ablation against its control (``compare``) over the evaluation steps both have. The earlier runs of
    an ablation (the same entry run before from zero) are compared the same way and listed, not counted."""
    rows, state = [], "met" if entries else "open"
    for e in entries:
        control = dict(evals.get(e["compare"][0], [])) if e.get("compare") else {}
        ablation = dict(evals.get(e["dir"], []))
        common, ctl, abl = _means_over_common(control, ablation)
        done = at_budget(sorted(ablation.items()), int(e["steps"])) is not None
        above = ctl is not None and abl is not None and ctl > abl
        before = []
        for ev in (earlier or {}).get(e["dir"], []):
            c, lm, am = _means_over_common(control, dict(ev))
            before.append({"common_evals": len(c), "up_to": c[-1] if c else None, "lesc_mean": lm,
                           "ablation_mean": am})
        rows.append({"preset": e["preset"], "dir": e["dir"], "common_evals": len(common),
                     "up_to": common[-1] if common else None, "lesc_mean": ctl, "ablation_mean": abl,
                     "finished": done, "lesc_above": above, "earlier_runs": before})
        if not done:
            state = "open" if state == "met" else state
        elif not above:
            state = "not met"
    return {"state": state, "ablations": rows}


def heldout_target(entries: list[dict[str, Any]], evals: dict[str, Evals], success: float,
                   heldout: tuple[int, ...]) -> dict[str, Any]:
    """Each held-out seed reaches ``success`` at some evaluation by its budget, and so does the mean over every
    seed of the setting (:func:`mean_curve_target`); open until every seed has its budget."""
    mean = mean_curve_target(entries, evals, success)
    rows = []
    for e in sorted((e for e in entries if e["seed"] in heldout), key=lambda r: r["seed"]):
        ev = [(s, v) for s, v in evals.get(e["dir"], []) if s <= int(e["steps"])]
        rows.append({"seed": e["seed"], "dir": e["dir"], "first_at": next((s for s, v in ev if v >= success), None),
                     "last": ev[-1] if ev else None, "at_budget": at_budget(ev, int(e["steps"]))})
    done = len(rows) == len(heldout) and all(r["at_budget"] is not None for r in rows) and mean["state"] != "open"
    met = done and mean["state"] == "met" and all(r["first_at"] is not None for r in rows)
    return {**mean, "state": "open" if not done else "met" if met else "not met", "heldout": rows}


def mazes_target(plan: list[dict[str, Any]], results: Path, groups: dict[str, float]) -> dict[str, Any]:
    """Seed 0 on each maze: success > 0 at some evaluation by its budget, and at least the group's floor."""
    rows, state = [], "met"
    for group, floor in groups.items():
        entry = next((r for r in plan if r["group"] == group), None)
        ev = [] if entry is None else [(s, v) for s, v in report_evals(results, group).get(entry["dir"], [])
                                       if s <= int(entry["steps"])]
        best = max((v for _, v in ev), default=None)
        final = None if entry is None else at_budget(ev, int(entry["steps"]))
        passes = best is not None and best > 0 and best >= floor
        rows.append({"group": group, "dir": entry["dir"] if entry else None, "best": best, "floor": floor,
                     "last": ev[-1] if ev else None, "at_budget": final, "passes": passes})
        if final is None and not passes:
            state = "open" if state == "met" else state
        elif final is not None and not passes:
            state = "not met"
    return {"state": state, "mazes": rows}


def check(plan: list[dict[str, Any]], results: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, spec in TARGETS.items():
        if name == "mazes":
            out[name] = {"groups": list(spec["groups"]), **mazes_target(plan, results, spec["groups"])}
            continue
        # a retired entry still counts: retired means "never started again", its results stay in the report
        entries = [r for r in plan if r["group"] == spec["group"] and not r.get("parked")]
        evals = report_evals(results, spec["group"])
        if name in ("point", "heldout_point"):
            res = point_target(entries, evals, spec["success"], spec["first"], spec["floor"])
        elif name == "ant_u":
            res = mean_curve_target(entries, evals, spec["success"])
        elif name == "heldout_ant":
            res = heldout_target(entries, evals, spec["success"], spec["heldout"])
        else:
            res = ablation_target(entries, evals, report_earlier(results, spec["group"]))
        out[name] = {"group": spec["group"], **res}
    out["maze_table"] = maze_rows(plan, results)  # one row per maze and setting (the README's second table)
    out["vs_sac_her"] = vs_results(results)  # gymnasium-robotics' mazes against SB3 SAC+HER (the third)
    return out


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _k(step: int | None) -> str:
    return "-" if step is None else f"{step // 1000}k" if step % 1000 == 0 else f"{step:,}"


def _last(x: list[Any] | None) -> str:
    return "-" if not x else f"{_fmt(x[1])} at {_k(x[0])}"


def target_rows(found: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(target, state, figures) for each target: the one source of the terminal table and the README's."""
    rows = []
    p = found["point"]
    rows.append(("Point Maze (R32): each seed ≥ 0.9 at 300k, none < 0.5 after its first 0.8", p["state"], "; ".join(
        f"s{s['seed']} {_fmt(s['at_budget'])} (lowest after first 0.8: {_fmt(s['lowest_after_first'])})"
        for s in p["seeds"])))
    a = found["ant_u"]
    rows.append(("Ant Maze U (R31): mean of 3 seeds ≥ 0.8 by 1M", a["state"],
                 f"mean first ≥ 0.8 at {_k(a['mean_first_at'])}; at 1M " + " / ".join(
                     f"s{s} {_fmt(v)}" for s, v in zip(a["seeds"], a["at_budget"], strict=True))))
    for key, title in (("ablations", "Ant Maze U: lesc above novelty-only and no-explore (seed 0)"),
                       ("heldout_ablations", "Ant Maze U (R33): lesc above fixed-alpha-0.5 and prospect-only")):
        b = found[key]
        rows.append((title, b["state"], "; ".join(
            f"{r['preset']}: not started" if r["ablation_mean"] is None else
            f"{r['preset']}: lesc {_fmt(r['lesc_mean'])} vs {_fmt(r['ablation_mean'])} over {r['common_evals']} "
            f"evaluations{'' if r['finished'] else ' (running)'}" for r in b["ablations"]) or "not started"))
    h = found["heldout_ant"]
    rows.append(("Ant Maze U (R33), held-out seeds 3, 4: each ≥ 0.8 by 1M; mean of 5 seeds ≥ 0.8 by 1M", h["state"],
                 "; ".join(f"s{r['seed']} first ≥ 0.8 at {_k(r['first_at'])}, last {_last(r['last'])}"
                           for r in h["heldout"]) or "not started"))
    q = found["heldout_point"]
    rows.append(("Point Maze (R33), held-out seeds 3, 4: ≥ 0.9 at 300k", q["state"], "; ".join(
        f"s{s['seed']} {_fmt(s['at_budget'])} at 300k" for s in q["seeds"]) or "not started"))
    m = found["mazes"]
    rows.append(("Push, W, FourRooms, Images (R33, seed 0): > 0 by the budget; ≥ 0.5 on Push and W", m["state"],
                 "; ".join(f"{r['group'].removeprefix('heldout_')}: best {_fmt(r['best'])}, last {_last(r['last'])}"
                           for r in m["mazes"])))
    rows += [vs_target_row(r) for r in found.get("vs_sac_her", [])]
    return rows


def table(found: dict[str, Any]) -> Table:
    t = Table(title="learning targets (50-episode reported evaluations, from bench/results/learning/<group>.json)")
    t.add_column("target", overflow="fold")
    t.add_column("state", no_wrap=True)
    t.add_column("figures", overflow="fold")
    for row in target_rows(found):
        t.add_row(*row)
    return t


BEGIN, END = "<!-- results:begin (lesc_lab/targets.py --readme) -->", "<!-- results:end -->"


def markdown(found: dict[str, Any]) -> str:
    """The README's results table."""
    lines = ["| target | state | figures |", "|---|---|---|"]
    lines += [f"| {t} | **{s}** | {f} |" for t, s, f in target_rows(found)]
    return "\n".join(lines)


def update_readme(readme: Path, found: dict[str, Any]) -> bool:
    """Replace the table between the README's markers; True if it changed."""
    return replace_block(readme, BEGIN, END, markdown(found))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plan", type=Path, nargs="+", default=[ARCHIVE, DEFAULT_PLAN])
    ap.add_argument("--results", type=Path, default=ROOT / "bench" / "results" / "learning")
    ap.add_argument("--out", type=Path, default=None, help="default: <results>/targets.json")
    ap.add_argument("--readme", action="store_true", help="also rewrite the results table of README.md")
    args = ap.parse_args()
    found = check([r for p in args.plan for r in load_plan(p)], args.results)
    Console(width=160).print(table(found))
    (args.out or args.results / "targets.json").write_text(json.dumps(found, indent=2) + "\n")
    if args.readme:
        readme = ROOT / "README.md"
        update_readme(readme, found)
        replace_block(readme, maze_table.BEGIN, maze_table.END, maze_table.markdown(found["maze_table"]))
        replace_block(readme, vs_table.BEGIN, vs_table.END, vs_table.markdown(found["vs_sac_her"]))


if __name__ == "__main__":
    main()
