"""A robot model's pace from its physics alone: metres per env step under full actions and under random ones.

    .venv/bin/python -m lesc_lab.robot_pace                      # our Point and Ant, gymnasium-robotics' Point and Ant
    .venv/bin/python -m lesc_lab.robot_pace --env PointMaze_UMaze-v3 --out /tmp/pace.json

``lesc_core.task_scale.PACE_M_PER_STEP`` (u, the τ rule of R34) is the median step of a *trained run's* replay
buffer. On a maze where the run never learned to move (PointMaze_UMaze-v3, R34's s0: most travel under 2 m in
300 steps), that median measures the run, not the robot. This probe measures the robot: from the start state, a
constant full action along +x, −x, +y and −y (each until T or 200 steps; the first axes of the action, the rest
zero), the largest xy step of the four (the top speed the maze lets it reach), and the median step under uniform
random actions. Writes bench/results/probes/robot_pace.json with the machine record.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lesc_core.envs import env_spec, make_env
from lesc_core.task_scale import PACE_M_PER_STEP, model_family
from services.run.provenance import machine_info

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ENVS = ("lesc/PointMaze-v0", "lesc/AntMaze-v0", "PointMaze_UMaze-v3", "AntMaze_UMaze-v5")


def xy_steps(env_id: str, action: np.ndarray | None, steps: int, seed: int = 0) -> np.ndarray:
    """‖Δxy‖ of each env step (m), under ``action`` held constant (scaled to the action box), or uniform random
    actions when None."""
    env = make_env(env_id)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    high, low = env.action_space.high, env.action_space.low
    prev, out = np.array(env.unwrapped.xy, copy=True), []
    for _ in range(steps):
        a = rng.uniform(low, high) if action is None else action * high
        _obs, _r, term, trunc, _info = env.step(a.astype(np.float32))
        xy = np.array(env.unwrapped.xy, copy=True)
        out.append(float(np.linalg.norm(xy - prev)))
        prev = xy
        if term or trunc:
            break
    env.close()
    return np.asarray(out)


def robot_pace(env_id: str, steps: int = 200) -> dict[str, float]:
    """``top_m_per_step``: the largest step under a full action along ±x, ±y; ``random_median_m_per_step``."""
    dim = env_spec(env_id).act_dim
    tops = []
    for axis, sign in ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)):
        a = np.zeros(dim)
        a[axis] = sign
        tops.append(float(xy_steps(env_id, a, steps).max()))
    return {"top_m_per_step": round(max(tops), 5),
            "random_median_m_per_step": round(float(np.median(xy_steps(env_id, None, steps))), 5)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", action="append", help="an env id (repeatable; default: our Point and Ant, and "
                                                   "gymnasium-robotics' U mazes)")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "probes" / "robot_pace.json")
    args = ap.parse_args()
    rows = {}
    for env_id in args.env or DEFAULT_ENVS:
        spec = env_spec(env_id)
        row = robot_pace(env_id, args.steps)
        row["table_m_per_step"] = PACE_M_PER_STEP.get((model_family(spec), spec.robot))
        rows[env_id] = row
        print(env_id, row)
    host = machine_info()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"probe": "lesc_lab/robot_pace.py", "steps": args.steps, "envs": rows,
                                    "machine": {k: host[k] for k in ("cpu", "cpu_capability", "torch")}},
                                   indent=2) + "\n")


if __name__ == "__main__":
    main()
