"""Issue 8's learning targets, checked in one command from the committed campaign reports.

    python lesc_lab/targets.py                          # reads bench/results/<group>.json, writes targets.json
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
  runs have, once each ablation has reached its budget.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from lesc_lab.campaign import ARCHIVE, load_plan

ROOT = Path(__file__).resolve().parents[1]

Evals = list[tuple[int, float]]

TARGETS: dict[str, dict[str, Any]] = {
    "point": {"group": "learn_PointMaze_R32", "success": 0.9, "first": 0.8, "floor": 0.5},
    "ant_u": {"group": "learn_AntMaze_R31", "success": 0.8},
    "ablations": {"group": "learn_AntMaze_R31_ablations"},
}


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


def check(plan: list[dict[str, Any]], results: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, spec in TARGETS.items():
        # a retired entry still counts: retired means "never started again", its results stay in the report
        entries = [r for r in plan if r["group"] == spec["group"] and not r.get("parked")]
        evals = report_evals(results, spec["group"])
        if name == "point":
            res = point_target(entries, evals, spec["success"], spec["first"], spec["floor"])
        elif name == "ant_u":
            res = mean_curve_target(entries, evals, spec["success"])
        else:
            res = ablation_target(entries, evals, report_earlier(results, spec["group"]))
        out[name] = {"group": spec["group"], **res}
    return out


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def table(found: dict[str, Any]) -> Table:
    t = Table(title="issue 8 targets (50-episode evaluations, from bench/results/<group>.json)")
    for col in ("target", "state", "figures"):
        t.add_column(col)
    p = found["point"]
    t.add_row("point: each seed ≥ 0.9 at 300k, none < 0.5 after its first 0.8", p["state"], "\n".join(
        f"s{s['seed']}: {_fmt(s['at_budget'])} at budget, lowest {_fmt(s['lowest_after_first'])} after its first "
        f"0.8 ({s['first_at']})" for s in p["seeds"]))
    a = found["ant_u"]
    t.add_row("ant_u: mean of 3 seeds ≥ 0.8 by 1M", a["state"],
              f"seeds {a['seeds']}: mean first ≥ 0.8 at {a['mean_first_at']}; at budget "
              f"{', '.join(_fmt(v) for v in a['at_budget'])}")
    b = found["ablations"]
    t.add_row("ablations: lesc above novelty-only and no-explore", b["state"], "\n".join(
        f"{r['preset']}: lesc {_fmt(r['lesc_mean'])} vs {_fmt(r['ablation_mean'])} over {r['common_evals']} evals "
        f"to {r['up_to']}{'' if r['finished'] else ' (running)'}" + "".join(
            f"\n  earlier run: lesc {_fmt(x['lesc_mean'])} vs {_fmt(x['ablation_mean'])} over {x['common_evals']} "
            f"evals to {x['up_to']}" for x in r["earlier_runs"]) for r in b["ablations"]) or "-")
    return t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plan", type=Path, default=ARCHIVE)
    ap.add_argument("--results", type=Path, default=ROOT / "bench" / "results")
    ap.add_argument("--out", type=Path, default=None, help="default: <results>/targets.json")
    args = ap.parse_args()
    found = check(load_plan(args.plan), args.results)
    Console(width=160).print(table(found))
    (args.out or args.results / "targets.json").write_text(json.dumps(found, indent=2) + "\n")


if __name__ == "__main__":
    main()
