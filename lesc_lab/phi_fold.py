"""Does φ's first round fold the maze? Retrain round 0 on one checkpoint's pretraining episodes (the probe behind R30).

    .venv/bin/python lesc_lab/phi_fold.py --run-dir ~/lesc-runs/ab/r29/PointMaze-v0-s0 --seeds 0 1 2 3

Before R30, the runs which never learn keep a φ that folds one arm of the U onto another: the
stored states φ puts nearest the goal lie a whole arm away along the corridors (``lesc_lab/phi_scale.py --fold``).
This script asks where that comes from. It takes the ``kind=pretrain`` episodes of a checkpoint's buffer (the
200 random-start episodes round 0 trains on), runs round 0 (``PhiLearner``, the run's settings, no
regulariser; ``--spread`` sets ``phi.spread``) once per ``--seeds`` entry, and prints
``lesc_lab.phi_scale.fold_measures`` of each result and of the checkpoint's own φ. Writes
``bench/results/probes/phi_fold_<env>.json`` (``--out`` elsewhere).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file

from lesc_core.agent.factory import phi_learner
from lesc_core.agent.replay import KINDS, Episode, EpisodeReplay
from lesc_core.config import RunConfig
from lesc_lab.phi_scale import fold_measures, stored_states
from services.run.restore import phi_from_checkpoint
from services.run.runio import find_checkpoint, home_relative, load_config_file

ROOT = Path(__file__).resolve().parents[1]


def pretrain_replay(buf: dict[str, np.ndarray], seed: int) -> EpisodeReplay:
    """An ``EpisodeReplay`` holding only the buffer's ``kind=pretrain`` episodes, in their insert order."""
    slots = [int(i) for i in np.argsort(buf["insert_seq"]) if buf["kind"][i] == KINDS.index("pretrain")
             and buf["insert_seq"][i] >= 0]
    if not slots:
        raise SystemExit("the checkpoint's buffer holds no pretraining episodes")
    T = buf["action"].shape[1]
    replay = EpisodeReplay(len(slots) * T, T, buf["obs"].shape[-1], buf["action"].shape[-1], seed=seed)
    for i in slots:
        replay.add(Episode(obs=buf["obs"][i], xy=buf["xy"][i], action=buf["action"][i], reward=buf["reward"][i],
                           success=buf["success"][i], hl_action=buf["hl_action"][i], hl_t0=buf["hl_t0"][i],
                           hl_source=buf["hl_source"][i], kind="pretrain", goal=buf["goal"][i]))
    return replay


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run-dir", type=Path, required=True)
    ap.add_argument("--checkpoint", default=None, help="a ckpt-* name (default: the newest valid one)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=None, help="round-0 steps (default: the run's phi.round0_steps)")
    ap.add_argument("--spread", type=float, default=None,
                    help="phi.spread of the retrained rounds (default: the run's)")
    ap.add_argument("--xy-floor", type=float, default=None,
                    help="phi.xy_floor of the retrained rounds (default: the run's)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    ckpt = args.run_dir / "checkpoints" / args.checkpoint if args.checkpoint else find_checkpoint(args.run_dir)
    cfg = RunConfig.model_validate(load_config_file(ckpt / "config.json"))
    with np.load(ckpt / "buffer.npz", allow_pickle=False) as f:
        buf = {k: f[k] for k in f.files}
    states, where = stored_states(buf["obs"], buf["xy"], 100_000)
    steps = args.steps or cfg.phi.round0_steps

    def measure(phi: torch.nn.Module) -> dict[str, float]:
        with torch.no_grad():
            return fold_measures(where, phi(torch.as_tensor(states)).numpy(), cfg.env, cfg.value.delta)

    spread = cfg.phi.spread if args.spread is None else args.spread
    xy_floor = cfg.phi.xy_floor if args.xy_floor is None else args.xy_floor

    own = phi_from_checkpoint(load_file(str(ckpt / "model.safetensors")), buf["obs"].shape[-1], cfg)
    out: dict[str, object] = {"run_dir": home_relative(args.run_dir), "checkpoint": ckpt.name, "env": cfg.env,
                              "round0_steps": steps, "spread": spread, "xy_floor": xy_floor,
                              "checkpoint_phi": measure(own), "round0": {}}
    print(f"{ckpt.name} φ: {out['checkpoint_phi']}")
    for seed in args.seeds:
        t0 = time.perf_counter()
        replay = pretrain_replay(buf, seed)
        probe_cfg = cfg.model_copy(update={"seed": seed, "device": "cpu", "phi": cfg.phi.model_copy(
            update={"spread": spread, "xy_floor": xy_floor})})
        phi = phi_learner(probe_cfg, buf["obs"].shape[-1])
        phi.begin_round(replay, lam=0.0)
        rng = np.random.default_rng(seed + 1)
        for _ in range(0, steps, 1000):
            loss = phi.train_steps(min(1000, steps - phi.round_steps), replay, rng)["phi_triplet"]
        phi.end_round()
        row = {"triplet": loss, **measure(phi.net)}
        out["round0"][str(seed)] = row  # type: ignore[index]
        print(f"seed {seed}: {time.perf_counter() - t0:.0f} s, " + ", ".join(f"{k} {v:.3g}" for k, v in row.items()))
    dest = args.out or ROOT / "bench" / "results" / "probes" / f"phi_fold_{cfg.env.split('/')[-1]}.json"
    dest.write_text(json.dumps(out, indent=2))
    print(f"wrote {dest}")


if __name__ == "__main__":
    main()
