"""Serial Ant Maze env steps/s of this tree against another checkout, alternated in one run (issue 9).

    git worktree add /tmp/lesc-old 24cbe14            # the tree before the issue 9 work
    .venv/bin/python bench/serial_speed.py --old /tmp/lesc-old --rounds 2 --steps 12000

Each round runs ``lesc train --serial`` once from each tree (old first, then new; the next round swaps
the order), same env, seed, budget and the short schedule of ``bench/system.py``, at the paper's update
ratios. The algorithm settings that changed since the old tree (R1, R2, R3, R8, R9) are set back to the old
values in the new tree, so both run the same computation and only the code differs. The figure is the
train-phase env steps/s (``fit_done`` to the last record); the ratio is new over old per round.
Writes bench/results/speed/serial_speed.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench.system import SCHEDULE, train_rates
from services.run.provenance import machine_info

ROOT = Path(__file__).resolve().parents[1]

COMMON = [*SCHEDULE, "utd.profile=paper"]
# The new tree's defaults that cost differently, set back to what the old tree computes.
AS_BEFORE = ["novelty.form=sum", "phi.align_on_commit=false", "phi.lam_early=0.001", "plan.pool_episodes=400",
             "plan.tau=38", "rnd.input=obs", "task.n_cov=20", "value.delta=1.0"]


def run_once(tree: Path, sets: list[str], steps: int, run_dir: Path, env: str) -> dict[str, float]:
    argv = [sys.executable, "-m", "services.cli", "train", "--serial", "--env", env, "--preset", "lesc",
            "--max-env-steps", str(steps), "--seed", "0", "--run-dir", str(run_dir), "--no-progress",
            *[a for s in sets for a in ("--set", s)]]
    subprocess.run(argv, cwd=tree, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, timeout=3600)
    return train_rates(run_dir)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", type=Path, required=True, help="the other checkout (its own code, this venv)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=12_000)
    ap.add_argument("--env", default="lesc/AntMaze-v0")
    ap.add_argument("--out", default="serial_speed.json", help="bench/results/speed/<name>")
    args = ap.parse_args()
    trees = {"old": (args.old.resolve(), COMMON), "new": (ROOT, COMMON + AS_BEFORE)}
    rows: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory() as td:
        for r in range(args.rounds):
            for name in (("old", "new") if r % 2 == 0 else ("new", "old")):
                tree, sets = trees[name]
                rates = run_once(tree, sets, args.steps, Path(td) / f"{name}-{r}", args.env)
                rows.append({"round": r, "tree": name, **rates})
                print(f"round {r} {name}: {rates['env_steps_per_s']:.1f} env steps/s, "
                      f"{rates['updates_per_s']:.0f} updates/s over {rates['train_s']:.0f} s")
    rate = {(row["round"], row["tree"]): float(row["env_steps_per_s"]) for row in rows}  # type: ignore[arg-type]
    ratios = [rate[(r, "new")] / rate[(r, "old")] for r in range(args.rounds)]
    old_head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=args.old, capture_output=True,
                              text=True).stdout.strip()
    out = {"machine": machine_info(), "env": args.env, "steps": args.steps, "old_commit": old_head,
           "settings": COMMON, "new_tree_as_before": AS_BEFORE, "runs": rows,
           "speedup_median": statistics.median(ratios), "speedups": ratios}
    print(f"serial {args.env}: new / old env steps/s ×{out['speedup_median']:.2f} (rounds {ratios})")
    dest = ROOT / "bench" / "results" / "speed" / args.out
    dest.write_text(json.dumps(out, indent=2))
    print(f"wrote {dest}")


if __name__ == "__main__":
    main()
