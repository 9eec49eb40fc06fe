"""Does a run started again from zero repeat the committed record of the same entry, step for step?

    python lesc_lab/repeat_check.py --root ~/lesc-runs --group learn_AntMaze_R31 --rev 7da0194
    python lesc_lab/repeat_check.py --root ~/lesc-runs --group learn_AntMaze_R31_ablations --rev 7da0194

A seeded serial run is deterministic on one machine (the Point runs of R32 repeat R29 evaluation for evaluation
across stops and resumes), so a run whose directory was lost and which is started again with the same entry should
draw the same curve. For every run of the group that is under ``--root`` and in the committed report (``--rev``: the
report as of that git revision, by default the file in the work tree), this compares the evaluations and the φ
commits (``phi_rms_move``, ``phi_scale_ratio``: floats that any difference in the updates moves) at the steps both
have, and names the first step where they differ. Prints a table and writes
``bench/results/learning/repeat_<group>.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from services.run.runio import read_metrics

ROOT = Path(__file__).resolve().parents[1]
LEARNING = ROOT / "bench" / "results" / "learning"  # the campaign's group reports

PHI_FIELDS = ("phi_rms_move", "phi_scale_ratio")


def committed_report(group: str, rev: str | None, results: Path = LEARNING) -> dict[str, Any]:
    path = results / f"{group}.json"
    if rev is None:
        return json.loads(path.read_text())
    rel = path.resolve().relative_to(ROOT)
    shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{rel.as_posix()}"], capture_output=True, text=True)
    if shown.returncode != 0:
        raise SystemExit(f"git show {rev}:{rel}: {shown.stderr.strip()}")
    return json.loads(shown.stdout)


def _same(a: float | None, b: float | None, rel: float) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=rel, abs_tol=0.0)


def compare_records(live_evals: list[list[float]], live_phi: list[dict[str, Any]] | None,
                    evals: list[list[float]], phi_commits: list[dict[str, Any]] | None,
                    rel: float = 1e-9) -> dict[str, Any]:
    """Two records of one entry (``evals`` as ``[[step, success], …]``, φ commits as the reports keep them): counts
    compared and equal, and the first step where an evaluation or a φ commit differs (None while they agree)."""
    live_ev = {int(s): float(v) for s, v in live_evals}
    old_ev = {int(s): float(v) for s, v in evals}
    common = sorted(set(live_ev) & set(old_ev))
    eval_diff = next((s for s in common if live_ev[s] != old_ev[s]), None)
    live_ph = {int(r["env_steps"]): r for r in (live_phi or [])}
    old_ph = {int(r["env_steps"]): r for r in (phi_commits or [])}
    phi_common = sorted(set(live_ph) & set(old_ph))
    phi_diff = next((s for s in phi_common if not all(_same(live_ph[s].get(f), old_ph[s].get(f), rel)
                                                      for f in PHI_FIELDS)), None)
    return {"evals_compared": len(common), "evals_up_to": common[-1] if common else None,
            "first_eval_difference": eval_diff,
            "evals_equal": sum(live_ev[s] == old_ev[s] for s in common),
            "phi_commits_compared": len(phi_common), "first_phi_difference": phi_diff,
            "repeats": eval_diff is None and phi_diff is None and bool(common)}


def compare_run(run_dir: Path, evals: list[list[float]], phi_commits: list[dict[str, Any]] | None,
                rel: float = 1e-9) -> dict[str, Any]:
    """The run under ``run_dir`` against one committed record (see :func:`compare_records`)."""
    rows = read_metrics(run_dir / "metrics.jsonl")
    live_evals = [[r["env_steps"], r["eval_success_rate"]] for r in rows if "eval_success_rate" in r]
    return compare_records(live_evals, [r for r in rows if r.get("event") == "phi_commit"], evals, phi_commits, rel)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, required=True)
    ap.add_argument("--group", required=True)
    ap.add_argument("--rev", default=None, help="read the report as of this git revision")
    ap.add_argument("--out", type=Path, default=None, help="default: bench/results/learning/repeat_<group>.json")
    args = ap.parse_args()
    rep = committed_report(args.group, args.rev)
    phi = rep.get("phi_commits", {})
    found = {r["dir"]: compare_run(args.root / r["dir"], r["evals"], phi.get(r["dir"]))
             for r in rep.get("runs", []) if r.get("evals") and (args.root / r["dir"] / "metrics.jsonl").exists()}
    if not found:
        raise SystemExit(f"no run of {args.group}'s report is under {args.root}")
    at = f" at {args.rev}" if args.rev else ""
    table = Table(title=f"{args.group}: runs under {args.root} against the report{at}")
    for col in ("run", "evals equal", "up to", "first eval diff", "φ commits", "first φ diff", "repeats"):
        table.add_column(col)
    for d, f in found.items():
        table.add_row(d, f"{f['evals_equal']}/{f['evals_compared']}", str(f["evals_up_to"]),
                      str(f["first_eval_difference"]), str(f["phi_commits_compared"]), str(f["first_phi_difference"]),
                      "yes" if f["repeats"] else "no")
    Console(width=150).print(table)
    out = args.out or LEARNING / f"repeat_{args.group}.json"
    out.write_text(json.dumps({"group": args.group, "rev": args.rev, "runs": found}, indent=2) + "\n")


if __name__ == "__main__":
    main()
