"""Evaluate a saved checkpoint as the run's evaluator does (algorithm.md §3.12), optionally with φ from another one.

    python lesc_lab/eval_checkpoint.py RUN/checkpoints/ckpt-000300000 [--episodes 50]
    python lesc_lab/eval_checkpoint.py RUN/checkpoints/ckpt-000300000 --phi-from RUN/checkpoints/ckpt-000282000
    python lesc_lab/eval_checkpoint.py RUN/checkpoints/ckpt-000300000 --swap-from RUN/checkpoints/ckpt-000282000 \
        --swap high

The second form keeps the checkpoint's π_h and π_l and swaps in the other checkpoint's committed φ: it
tells whether a drop at an evaluation that follows a φ commit comes from the commit (the policies were
trained on the previous φ) or from the policies themselves. The third swaps any of ``phi``, ``high`` (π_h)
and ``low`` (π_l): which level's change between two checkpoints moved the success rate. Same start, goals
and seeds as the run's evaluator (``evaluator-0``, deterministic π_h and π_l). Prints the success rate and,
with ``--out``, appends one JSON line per evaluation. ``--trace K`` also prints, for the first K episodes,
the xy at every high-level decision and the π_h action a_h taken there (where an evaluation goes, and
whether π_h sits at a corner of its box). ``--sample high`` (or ``low``, or both) draws that level's actions
from its policy, as training does, instead of taking the mean: whether a deterministic evaluation fails
where the sampled policy, which training measures, succeeds.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from services.run import restore
from services.run.checkpoints import load_checkpoint
from services.run.restore import PREFIX, learner_from_checkpoint  # noqa: F401 - the probes' entry point
from services.run.runio import home_relative

SWAP_PREFIXES = {"phi": PREFIX["phi_committed"], "high": PREFIX["high_actor"], "low": PREFIX["low_actor"]}
"""What each ``--swap`` part takes from the other checkpoint: the tensors the actor bundle packs."""
PHI_COMMITTED = SWAP_PREFIXES["phi"]


def evaluate_checkpoint(ckpt: Path, episodes: int, phi_from: Path | None = None,
                        trace: int = 0, swap: tuple[str, ...] = ("phi",),
                        sample: tuple[str, ...] = ()) -> dict[str, object]:
    """Success rate, mean steps and final distance of ``episodes`` evaluation episodes of ``ckpt``; with
    ``trace`` > 0 also ``decisions``: (episode, t, xy, a_h) of every high-level decision of the first
    ``trace`` episodes. ``phi_from`` names the checkpoint the ``swap`` parts (keys of
    :data:`SWAP_PREFIXES`) are taken from; ``sample`` the levels whose actions are sampled, not the mean."""
    unknown = set(swap) - set(SWAP_PREFIXES)
    if unknown:
        raise SystemExit(f"--swap takes {', '.join(SWAP_PREFIXES)}, not {', '.join(sorted(unknown))}")
    swapped: dict[str, torch.Tensor] = {}
    if phi_from is not None:
        other, other_state = load_checkpoint(phi_from)
        for part in swap:
            taken = {k: v for k, v in other.items() if k.startswith(SWAP_PREFIXES[part])}
            if not taken:
                raise SystemExit(f"{phi_from} holds no {part} tensors ({SWAP_PREFIXES[part]}*)")
            swapped.update(taken)
    cfg, learner, result, decisions = restore.evaluate_checkpoint(ckpt, episodes, trace, sample, swapped)
    return {
        "checkpoint": home_relative(ckpt), "phi_from": None if phi_from is None else home_relative(phi_from),
        "swapped": [] if phi_from is None else list(swap), "sampled": list(sample),
        "phi_version": other_state["versions"].get("phi") if phi_from is not None and "phi" in swap
        else learner.core.versions.get("phi"),
        "env_steps": learner.env_steps, "episodes": episodes, "success_rate": result.success_rate,
        "steps_mean": sum(result.steps) / len(result.steps),
        "final_dist_mean": sum(result.final_dist) / len(result.final_dist),
        "action_scale": cfg.high.action_scale, **({"decisions": decisions} if trace else {}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--phi-from", "--swap-from", dest="phi_from", type=Path, default=None,
                        help="take the --swap parts (default: the committed φ) from this checkpoint")
    parser.add_argument("--swap", default="phi", help="comma-separated parts to swap in: phi, high, low")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--out", type=Path, default=None, help="append the result as one JSON line")
    parser.add_argument("--trace", type=int, default=0, metavar="K", help="print the decisions of K episodes")
    parser.add_argument("--sample", default="", help="comma-separated levels (high, low) that sample their "
                        "actions as in training instead of taking the mean")
    args = parser.parse_args()
    swap = tuple(p.strip() for p in args.swap.split(",") if p.strip())
    sample = tuple(p.strip() for p in args.sample.split(",") if p.strip())
    row = evaluate_checkpoint(args.checkpoint, args.episodes, args.phi_from, args.trace, swap, sample)
    for j in range(args.trace):
        steps = [d for d in row.get("decisions", []) if d[0] == j]
        print(f"episode {j}: " + " ".join(f"t{t} ({x:.1f},{y:.1f}) a({a:.0f},{b:.0f})"
                                          for _, t, (x, y), (a, b) in steps))
    print(json.dumps({k: v for k, v in row.items() if k != "decisions"}))
    if args.out is not None:
        with args.out.open("a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
