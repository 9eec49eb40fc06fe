"""Compare runs that branch from one checkpoint over a common env-step window (issue 8, R8 / R9).

    python lesc_lab/branch_ab.py --root ~/lesc-runs --window 400000 450000 \\
        --runs ab/r8-obs/AntMaze-v0-lesc-s0 ab/r8-xy/AntMaze-v0-lesc-s0 ... --out bench/results/learning/branch_ab.json

For each run, over the training episodes that end inside the window: the mean of every diagnostics field
(:data:`services.analysis.diagnostics.FIELDS`), the 90th percentile and maximum of ``max_travel`` and of
``maze_progress`` (its maximum is the window's frontier along the maze), and the
evaluations inside the window. Prints a markdown table and writes the JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from services.analysis.diagnostics import FIELDS
from services.run.provenance import machine_info
from services.run.runio import home_relative, read_metrics


def summarise_window(run_dir: Path, lo: int, hi: int) -> dict[str, object]:
    rows = read_metrics(run_dir / "metrics.jsonl")
    train = [r for r in rows if r.get("role") == "actor" and r.get("kind") == "train" and lo < r["env_steps"] <= hi]
    out: dict[str, object] = {"episodes": len(train),
                              "env_steps_reached": max((int(r.get("env_steps", 0)) for r in rows), default=0)}
    for f in FIELDS:
        vals = [float(r[f]) for r in train if r.get(f) is not None]
        out[f] = float(np.mean(vals)) if vals else None
    for f in ("max_travel", "maze_progress"):  # the spread, and the frontier (the best episode)
        vals = np.array([float(r[f]) for r in train if r.get(f) is not None])
        if vals.size:
            out[f"{f}_p90"] = float(np.quantile(vals, 0.9))
            out[f"{f}_max"] = float(vals.max())
    out["evals"] = [[int(r["env_steps"]), float(r["eval_success_rate"])] for r in rows
                    if "eval_success_rate" in r and lo < r["env_steps"] <= hi]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=Path.home() / "lesc-runs")
    ap.add_argument("--runs", nargs="+", required=True, help="run directories relative to --root")
    ap.add_argument("--window", nargs=2, type=int, required=True, metavar=("FROM", "TO"))
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    lo, hi = args.window
    res = {r: summarise_window(args.root / r, lo, hi) for r in args.runs}
    cols = ("episodes", "maze_progress", "maze_progress_max", "max_travel", "max_travel_max", "outward_step",
            "subgoal_reached", "path_found", "alpha", "success")
    lines = ["| run | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for r, s in res.items():
        cells = [f"{s[c]:.2f}" if isinstance(s.get(c), float) else str(s.get(c)) for c in cols]
        lines.append(f"| {r} | " + " | ".join(cells) + " |")
    print("\n".join(lines))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    command = home_relative(" ".join(["python", "lesc_lab/branch_ab.py", *sys.argv[1:]]))
    args.out.write_text(json.dumps({"command": command,
                                    "window": [lo, hi], "runs": res, "machine": machine_info()}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
