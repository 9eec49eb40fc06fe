"""How long one planner decision takes, Algorithm 1's edges (``plan.edges=value``) against R22's
(``plan.edges=experienced``, V only on the pairs the pool has travelled), on one checkpoint with its buffer.

Both settings decide from the same segment starts of the newest training episodes, interleaved, in one
process, so the ratio holds even on a busy machine; the absolute times do not.

    python bench/plan_speed.py --run-dir ~/lesc-runs/ab/r21-lesc-egocentric/AntMaze-v0-s0 \\
        --out bench/results/speed/plan_speed_AntMaze.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from lesc_lab.plan_probe import decide_under, parse_variant
from services.run.checkpoints import find_checkpoint
from services.run.provenance import machine_info
from services.run.restore import load_planner
from services.run.runio import home_relative

SETTINGS = ("value:plan.edges=value", "experienced:plan.edges=experienced")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--checkpoint", default="latest", help="latest, a checkpoint name inside the run, or a path")
    ap.add_argument("--decisions", type=int, default=50)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    which = args.checkpoint if args.checkpoint == "latest" or Path(args.checkpoint).is_dir() \
        else str(args.run_dir / "checkpoints" / args.checkpoint)
    ckpt = find_checkpoint(args.run_dir, which)
    cfg, learner, planner = load_planner(ckpt)
    settings = [parse_variant(s, cfg) for s in SETTINGS]
    T, c = cfg.horizon(), cfg.task.c
    starts = [(ep.obs[t], ep.goal.astype(np.float32))
              for slot in learner.replay.train_slots()[::-1][: args.decisions]
              for ep in [learner.replay.episode(int(slot))] for t in range(0, T, c)][: args.decisions]
    times: dict[str, list[dict[str, float]]] = {name: [] for name, _ in settings}
    for _name, vcfg in settings:  # warm-up: builds the reach index once
        decide_under(planner, vcfg, planner.rng.bit_generator.state, *starts[0])
    for obs, goal in starts:
        rng_state = planner.rng.bit_generator.state  # both settings on the same draws
        for name, vcfg in settings:
            times[name].append(decide_under(planner, vcfg, rng_state, obs, goal).timings_ms)
    out = {"command": home_relative("python bench/plan_speed.py " + " ".join(sys.argv[1:])),
           "checkpoint": home_relative(ckpt),
           "env_steps": learner.env_steps, "decisions": len(starts), "n_cov": cfg.task.n_cov,
           "median_ms": {name: {k: float(np.median([t[k] for t in ts])) for k in ts[0]} for name, ts in times.items()},
           "machine": machine_info()}
    out["total_ratio"] = out["median_ms"]["value"]["total"] / out["median_ms"]["experienced"]["total"]
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=1))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
