"""Learning benchmark: eval success vs env steps for presets × seeds (docs/algorithm.md §6, issue 3).

Runs ``lesc train --serial`` for each (preset, seed) as a subprocess (``--jobs`` at a time),
resuming unfinished runs from their latest checkpoint (``lesc_lab.runner.run_all``, which the campaign uses too:
SIGTERM or Ctrl-C stop every trainer with a checkpoint), then writes the curves (PNG + CSV) and a
summary JSON with the final success, the first step reaching ``--target``, learner updates/s and
env steps/s of every run.

    python lesc_lab/learn.py --env lesc/PointMaze-v0 --presets lesc --seeds 0 --max-env-steps 300000
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from lesc_lab.runner import run_all
from services.analysis.diagnostics import plot_training_diagnostics, summarize_diagnostics
from services.analysis.plots import plot_curves
from services.run.provenance import machine_info
from services.run.runio import read_metrics

ROOT = Path(__file__).resolve().parents[1]


def run_dir_for(root: Path, env: str, preset: str, seed: int) -> Path:
    return root / f"{env.split('/')[-1]}-{preset}-s{seed}"


def summarise(run_dir: Path, target: float) -> dict[str, object]:
    rows = read_metrics(run_dir / "metrics.jsonl")
    evals = [(r["env_steps"], r["eval_success_rate"]) for r in rows if "eval_success_rate" in r]
    learner = [r for r in rows if r.get("role") == "learner" and "updates" in r]
    t0, t1 = rows[0]["time"], rows[-1]["time"]
    ups = (learner[-1]["updates"] - learner[0]["updates"]) / max(learner[-1]["time"] - learner[0]["time"], 1e-9) \
        if len(learner) > 1 else float("nan")
    reach = next((s for s, v in evals if v >= target), None)
    alphas = [r["alpha"] for r in rows if "alpha" in r]
    reach_frac = [r["landmark_reachable"] for r in rows if "landmark_reachable" in r]
    return {
        # the time of the first metrics line: a resumed run keeps it, a run started again from zero does not
        "run": run_dir.name, "started": t0, "final_success": evals[-1][1] if evals else None,
        "best_success": max((v for _, v in evals), default=None), f"first_step_at_{target}": reach,
        "env_steps": rows[-1].get("env_steps"), "wall_s": t1 - t0,
        "env_steps_per_s": rows[-1].get("env_steps", 0) / max(t1 - t0, 1e-9), "learner_updates_per_s": ups,
        "alpha_mean": float(np.mean(alphas)) if alphas else None,
        "path_found_fraction": float(np.mean(reach_frac)) if reach_frac else None,
        "evals": [[int(st), float(v)] for st, v in evals],
        # issue 8's Point rule: no evaluation below 0.5 once a seed first reaches the target
        f"min_after_first_{target}": None if reach is None else min(v for st, v in evals if st >= reach),
        "freeze_at": next((int(r["env_steps"]) for r in rows if r.get("event") == "freeze"), None),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="lesc/PointMaze-v0")
    ap.add_argument("--presets", nargs="+", default=["lesc"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--max-env-steps", type=int, default=300_000)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--run-root", type=Path, default=ROOT / "runs" / "bench")
    ap.add_argument("--name", default=None, help="results/<name>.{csv,png,json}")
    ap.add_argument("--target", type=float, default=0.8)
    ap.add_argument("--eval-episodes", type=int, default=50,
                    help="episodes per evaluation (R6: 50 for reported curves, 10 for quick looks)")
    ap.add_argument("--report-only", action="store_true", help="Only collect existing runs.")
    ap.add_argument("extra", nargs="*", help="Extra `lesc train` args after --, e.g. -- --set eval.every=10000")
    args = ap.parse_args()
    todo = [(p, s, run_dir_for(args.run_root, args.env, p, s)) for p in args.presets for s in args.seeds]
    console = Console()
    if not args.report_only:  # resumes, skips finished runs; SIGTERM / Ctrl-C stop every trainer with a checkpoint
        run_all([{"dir": str(rd.relative_to(args.run_root)), "env": args.env, "preset": p, "seed": s,
                  "steps": args.max_env_steps, "args": list(args.extra), "eval_episodes": args.eval_episodes}
                 for p, s, rd in todo], args.run_root, args.jobs, console)
    name = args.name or f"learn_{args.env.split('/')[-1]}"
    out = ROOT / "bench" / "results" / "learning"
    out.mkdir(parents=True, exist_ok=True)
    dirs = [rd for _, _, rd in todo if (rd / "metrics.jsonl").exists()]
    plot_curves(dirs, out / f"{name}.png", out / f"{name}.csv")
    plot_training_diagnostics(dirs, out / f"{name}_diag.png")
    summary = [summarise(rd, args.target) for rd in dirs]
    diagnostics = {rd.name: summarize_diagnostics(rd) for rd in dirs}
    table = Table(title=f"{args.env} learning (eval: deterministic, stop at success)")
    for col in summary[0]:
        table.add_column(col)
    for row in summary:
        table.add_row(*[f"{v:.3g}" if isinstance(v, float) else str(v) for v in row.values()])
    console.print(table)
    (out / f"{name}.json").write_text(json.dumps({
        "env": args.env, "presets": args.presets, "seeds": args.seeds, "max_env_steps": args.max_env_steps,
        "machine": machine_info(), "extra_args": args.extra,
        "phi_commits": {rd.name: [r["env_steps"] for r in read_metrics(rd / "metrics.jsonl")
                                  if r.get("event") == "phi_commit"] for rd in dirs},
        "runs": summary, "diagnostics": diagnostics}, indent=2))
    console.print(f"wrote {out / name}.{{png,csv,json}} and {name}_diag.png")


if __name__ == "__main__":
    main()
