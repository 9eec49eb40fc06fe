"""SAC learner throughput: gradient updates per second for the three SAC instances of the system.

    .venv/bin/python bench/learner_speed.py [--updates 300] [--threads 1] [--batch 128]

| level | input                           | action         | entropy             | target clamp |
|-------|---------------------------------|----------------|---------------------|--------------|
| low   | obs ⊕ φ ⊕ g (29 + 4)            | 8, ±16 (Ant)   | auto (−8, α₀ = 1)   | ≤ 0          |
| high  | obs ⊕ g (29 + 2)                | 2, ±20         | fixed α = 0.2       | [−500, 0]    |
| flat  | obs ⊕ g (29 + 2), `flat-sac`    | 8, ±16         | auto                | none         |

Also times `Policy.act` on one observation (the actor-process inference path). Writes
bench/results/speed/learner_speed.json with the machine info.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from lesc_core.agent.sac import SAC, Policy, SACConfig
from services.run.provenance import cpu_model

RESULTS = Path(__file__).resolve().parent / "results" / "speed" / "learner_speed.json"


def cases(batch: int) -> dict[str, tuple[int, float, SACConfig]]:
    """name → (obs_dim, action bound, config) for the docs/algorithm.md §3.3/§3.4/§3.13 learners."""
    low = SACConfig(batch_size=batch, target_clamp=(None, 0.0))
    high = SACConfig(batch_size=batch, auto_entropy=False, fixed_alpha=0.2, target_clamp=(-500.0, 0.0))
    flat = SACConfig(batch_size=batch)
    return {"low": (29 + 4, 16.0, low), "high": (29 + 2, 20.0, high), "flat": (29 + 2, 16.0, flat)}


def time_case(obs_dim: int, act_dim: int, bound: float, cfg: SACConfig, updates: int, repeats: int) -> dict[str, float]:
    sac = SAC(obs_dim, -bound * np.ones(act_dim), bound * np.ones(act_dim), cfg, seed=0)
    rng = np.random.default_rng(0)
    n = cfg.batch_size
    pool = [
        {
            "obs": torch.as_tensor(rng.normal(size=(n, obs_dim)), dtype=torch.float32),
            "action": torch.as_tensor(rng.uniform(-bound, bound, (n, act_dim)), dtype=torch.float32),
            "reward": torch.as_tensor(-rng.uniform(0, 5, n), dtype=torch.float32),
            "next_obs": torch.as_tensor(rng.normal(size=(n, obs_dim)), dtype=torch.float32),
            "mask": torch.ones(n),
        }
        for _ in range(8)
    ]
    for i in range(30):  # warm-up (allocator, Adam state)
        sac.update(pool[i % len(pool)])
    per_update = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(updates):
            sac.update(pool[i % len(pool)])
        per_update.append((time.perf_counter() - t0) / updates)
    policy = Policy(sac.actor_state_dict())
    obs = rng.normal(size=obs_dim).astype(np.float32)
    for _ in range(50):
        policy.act(obs)
    t0 = time.perf_counter()
    for _ in range(500):
        policy.act(obs)
    act_us = (time.perf_counter() - t0) / 500 * 1e6
    best = min(per_update)
    return {
        "obs_dim": obs_dim,
        "act_dim": act_dim,
        "batch": n,
        "ms_per_update_best": best * 1e3,
        "ms_per_update_median": statistics.median(per_update) * 1e3,
        "updates_per_s": 1.0 / best,
        "policy_act_us": act_us,
    }


def vs_sb3(rounds: int, updates: int, batch: int) -> dict[str, float]:
    """lesc's low-level SAC update against Stable-Baselines3's SAC on the same shapes (obs 33, act 8, 2×256,
    batch 128), interleaved: each round times ``updates`` steps of each, both sampling a 5,000-transition
    numpy buffer (SB3 its own ReplayBuffer, lesc an index draw like EpisodeReplay's)."""
    import gymnasium as gym
    from stable_baselines3 import SAC as SB3SAC
    from stable_baselines3.common.logger import configure

    obs_dim, act_dim, n = 33, 8, 5000
    rng = np.random.default_rng(0)
    space_o = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    space_a = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)

    class Dummy(gym.Env):
        observation_space, action_space = space_o, space_a

        def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
            return np.zeros(obs_dim, np.float32), {}

        def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
            return np.zeros(obs_dim, np.float32), 0.0, False, False, {}

    sb3 = SB3SAC("MlpPolicy", Dummy(), buffer_size=n, batch_size=batch, learning_starts=0, device="cpu",
                 policy_kwargs={"net_arch": [256, 256]}, seed=0)
    sb3.set_logger(configure(None, []))
    data = {"obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
            "next_obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
            "action": rng.uniform(-1, 1, (n, act_dim)).astype(np.float32),
            "reward": -rng.random(n).astype(np.float32), "mask": np.ones(n, np.float32)}
    for i in range(n):
        sb3.replay_buffer.add(data["obs"][i], data["next_obs"][i], data["action"][i], data["reward"][i:i + 1],
                              np.zeros(1), [{}])
    lesc = SAC(obs_dim, -np.ones(act_dim), np.ones(act_dim), SACConfig(batch_size=batch, target_clamp=(None, 0.0)))

    def lesc_steps(k: int) -> None:
        for _ in range(k):
            idx = rng.integers(0, n, batch)
            lesc.update({key: v[idx] for key, v in data.items()}, stats=False)

    lesc_steps(20)
    sb3.train(gradient_steps=20, batch_size=batch)
    t_lesc, t_sb3 = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        lesc_steps(updates)
        t_lesc.append((time.perf_counter() - t0) / updates)
        t0 = time.perf_counter()
        sb3.train(gradient_steps=updates, batch_size=batch)
        t_sb3.append((time.perf_counter() - t0) / updates)
    ratios = [b / a for a, b in zip(t_lesc, t_sb3, strict=True)]
    out = {"lesc_ms": statistics.median(t_lesc) * 1e3, "sb3_ms": statistics.median(t_sb3) * 1e3,
           "speedup_median": statistics.median(ratios), "speedup_min": min(ratios), "speedup_max": max(ratios),
           "rounds": rounds, "updates_per_round": updates}
    print(f"vs SB3 {sb3.__class__.__module__.split('.')[0]}: lesc {out['lesc_ms']:.2f} ms, SB3 {out['sb3_ms']:.2f} ms "
          f"per update -> lesc ×{out['speedup_median']:.2f} (rounds {out['speedup_min']:.2f}–{out['speedup_max']:.2f})")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=300, help="updates per timed repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--vs-sb3", type=int, default=0, metavar="ROUNDS",
                        help="also time Stable-Baselines3's SAC on the same shapes, interleaved (pip install "
                             "stable-baselines3)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    act_dims = {"low": 8, "high": 2, "flat": 8}
    results = {
        name: time_case(obs_dim, act_dims[name], bound, cfg, args.updates, args.repeats)
        for name, (obs_dim, bound, cfg) in cases(args.batch).items()
    }
    print(f"{'level':<6} {'obs':>4} {'act':>4} {'batch':>6} {'ms/update':>10} {'median':>8} {'upd/s':>8} {'act µs':>8}")
    for name, r in results.items():
        print(
            f"{name:<6} {r['obs_dim']:>4} {r['act_dim']:>4} {r['batch']:>6} {r['ms_per_update_best']:>10.2f} "
            f"{r['ms_per_update_median']:>8.2f} {r['updates_per_s']:>8.0f} {r['policy_act_us']:>8.0f}"
        )
    machine = {
        "cpu": cpu_model(),
        "cores_visible": torch.multiprocessing.cpu_count(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "threads": torch.get_num_threads(),
        "platform": platform.platform(),
    }
    print(f"machine: {machine['cpu']}, torch {machine['torch']}, {machine['threads']} thread(s)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "benchmark": "learner_speed",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "settings": {"updates": args.updates, "repeats": args.repeats, "hidden": [256, 256]},
        "machine": machine,
        "results": results,
    }
    if args.vs_sb3:
        payload["vs_sb3"] = vs_sb3(args.vs_sb3, 100, args.batch)
    args.out.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
