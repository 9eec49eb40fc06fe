"""Env wrapper cost: gymnasium env steps/s vs the raw MuJoCo rate of the same compiled model (docs/algorithm.md §6).

    .venv/bin/python bench/env_speed.py [--steps 5000] [--repeats 2] [--ids lesc/AntMaze-v0 ...]

For each id, with the same pre-drawn random actions and a reset every T steps:

- **raw**: ``mujoco.mj_step(model, data, nstep=frame_skip)`` after writing ``data.ctrl`` (no Python env
  layer), reported as physics steps/s and as the env-step limit (÷ frame_skip);
- **env**: ``gymnasium.make(id).step(action)`` (TimeLimit + OrderEnforcing wrappers, checker disabled;
  Images includes the view).

The Point is kinematic and never calls ``mj_step``: its raw figure is the cost of what the env must do at
minimum, writing qpos/qvel and calling ``mj_forward`` once per env step (marked ``mj_forward``).
Runs are interleaved in chunks of 50 env steps on the same trajectory (the raw MjData copies the env's
state before each chunk). Overhead = median over chunks of t_env / t_raw − 1 (robust on a shared CPU);
rates come from the best of ``--repeats`` runs; single-threaded.
Writes bench/results/speed/env_speed.json with the machine info.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from rich.console import Console
from rich.table import Table

from lesc_core.envs import ENV_SPECS, MazeEnv
from services.run.provenance import cpu_model
from services.run.runio import home_relative

RESULTS = Path(__file__).resolve().parent / "results" / "speed" / "env_speed.json"


CHUNK = 50  # env steps per interleaved chunk; divides every T so resets fall on chunk ends


def _raw_chunk(u: MazeEnv, d: mujoco.MjData, actions: np.ndarray) -> float:
    """Seconds for the raw equivalent of ``actions`` (CHUNK, act_dim) from the state already in ``d``."""
    m, fs = u.model, u.frame_skip
    if u.is_ant:
        t0 = time.perf_counter()
        for a in actions:
            d.ctrl[:] = a
            mujoco.mj_step(m, d, nstep=fs)
        return time.perf_counter() - t0
    # Point: the kinematic minimum, qpos/qvel writes + mj_forward, no Python logic
    t0 = time.perf_counter()
    for a in actions:
        d.qpos[0] += 0.01 * a[0]
        d.qvel[0] = a[0]
        mujoco.mj_forward(m, d)
    return time.perf_counter() - t0


def time_pair(env: gym.Env, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-chunk (env seconds, raw seconds), each shape (n_chunks,), interleaved chunks of CHUNK steps.

    Before each chunk the raw MjData copies the env's state (qpos, qvel, warm start), so both sides
    integrate the same trajectory with the same contacts; chunk order alternates to share CPU noise.
    """
    u = env.unwrapped
    assert isinstance(u, MazeEnv)
    d = mujoco.MjData(u.model)
    env.reset(seed=0)
    step = env.step
    t_env: list[float] = []
    t_raw: list[float] = []
    for c in range(0, len(actions), CHUNK):
        chunk = actions[c : c + CHUNK]
        saved = (u.data.qpos.copy(), u.data.qvel.copy(), u.data.qacc_warmstart.copy())
        raw_first = (c // CHUNK) % 2 == 1
        if raw_first:
            d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = saved
            t_raw.append(_raw_chunk(u, d, chunk))
        t0 = time.perf_counter()
        for a in chunk:
            _, _, term, trunc, _ = step(a)
            if term or trunc:
                env.reset()
        t_env.append(time.perf_counter() - t0)
        if not raw_first:
            d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = saved
            t_raw.append(_raw_chunk(u, d, chunk))
    return np.array(t_env), np.array(t_raw)


def time_point_physics(u: MazeEnv, n: int) -> float:
    """Physics steps/s of the Point model under mj_step (for reference only; the env does not use it)."""
    d = mujoco.MjData(u.model)
    t0 = time.perf_counter()
    mujoco.mj_step(u.model, d, nstep=n)
    return n / (time.perf_counter() - t0)


def bench_id(env_id: str, steps: int, repeats: int) -> dict[str, Any]:
    spec = ENV_SPECS[env_id]
    env = gym.make(env_id)
    u = env.unwrapped
    assert isinstance(u, MazeEnv)
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    actions = rng.uniform(low, high, (steps, spec.act_dim)).astype(np.float32)
    time_pair(env, actions[: min(2 * CHUNK, steps)])  # warm-up
    runs = [time_pair(env, actions) for _ in range(repeats)]
    best = min(range(repeats), key=lambda k: runs[k][0].sum() + runs[k][1].sum())
    env_rate = steps / runs[best][0].sum()
    raw_env_rate = steps / runs[best][1].sum()
    # paired chunks see the same CPU conditions: their median ratio is the robust overhead figure
    ratios = np.concatenate([te / tr for te, tr in runs])
    out: dict[str, Any] = {
        "id": env_id,
        "robot": spec.robot,
        "frame_skip": spec.frame_skip,
        "raw_kind": "mj_step" if spec.robot == "ant" else "mj_forward",
        "raw_physics_steps_per_s": raw_env_rate * spec.frame_skip,
        "raw_env_step_limit_per_s": raw_env_rate,
        "env_steps_per_s": env_rate,
        "ratio_env_over_raw": env_rate / raw_env_rate,
        "overhead_pct_median_paired": (float(np.median(ratios)) - 1.0) * 100.0,
        "overhead_pct_totals": (raw_env_rate / env_rate - 1.0) * 100.0,
        "paired_chunks": int(len(ratios)),
        "us_per_env_step": 1e6 / env_rate,
        "us_per_raw_env_step": 1e6 / raw_env_rate,
    }
    if spec.robot == "point":
        out["point_mj_step_physics_steps_per_s"] = time_point_physics(u, steps)
    env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--steps", type=int, default=5000, help="env steps per timed run")
    ap.add_argument("--repeats", type=int, default=2, help="interleaved runs; the best is reported")
    ap.add_argument("--ids", nargs="*", default=list(ENV_SPECS), help="env ids (default: all six)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()

    import torch  # only for its version string

    machine = {
        "cpu": cpu_model(),
        "cores_visible": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
        "threads": 1,
    }
    console = Console(width=140)
    console.print(
        f"machine: {machine['cpu']} ×{machine['cores_visible']}, python {machine['python']}, "
        f"mujoco {machine['mujoco']}, torch {machine['torch']}; {args.steps} steps, best of "
        f"{args.repeats}"
    )
    results = [bench_id(i, args.steps, args.repeats) for i in args.ids]

    table = Table(title="env steps/s vs raw MuJoCo (1 core)")
    cols = ("id", "raw", "raw physics/s", "raw env-step limit/s", "env steps/s", "env/raw", "overhead (median)")
    for col in cols:
        table.add_column(col, justify="left" if col in ("id", "raw") else "right")
    for r in results:
        table.add_row(
            r["id"],
            r["raw_kind"],
            f"{r['raw_physics_steps_per_s']:,.0f}",
            f"{r['raw_env_step_limit_per_s']:,.0f}",
            f"{r['env_steps_per_s']:,.0f}",
            f"{r['ratio_env_over_raw']:.3f}",
            f"{r['overhead_pct_median_paired']:+.1f} %",
        )
    console.print(table)
    console.print("Point: kinematic env; raw = qpos/qvel write + mj_forward per env step (no mj_step).")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "benchmark": "env_speed",
        "command": home_relative("python bench/env_speed.py " + " ".join(sys.argv[1:])),
        "steps": args.steps,
        "repeats": args.repeats,
        "machine": machine,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "results": results,
    }
    args.out.write_text(json.dumps(payload, indent=2) + "\n")
    console.print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
