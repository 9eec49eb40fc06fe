"""Lean updates and numpy inference against the code they replaced, interleaved in one process (issue 9).

    .venv/bin/python bench/lean_updates.py [--rounds 15] [--updates 100]

Each round times the same work both ways back to back, so a busy machine slows both alike; the figure
is the median per-round ratio. Cases (Ant shapes, batch 128, 2×256, one torch thread):

* ``sac_low``: the textbook SAC step (backward, zero_grad, critic requires_grad toggles, polyak by
  mul/add; :func:`reference_update`) vs ``SAC.update`` (autograd.grad per loss, foreach lerp);
* ``value``: V's update with the non-fused Adam it had vs fused Adam (φ and RND changed the same way);
* ``actor_inference``: batch-1 φ(obs) and π_l(obs ⊕ φ ⊕ g) in torch vs the numpy mirrors;
* ``lean_adam_sac_low`` / ``lean_adam_value``: ``SAC.update`` / V's update with ``Adam.step()`` vs the lean
  Adam step of :mod:`lesc_core.agent.optim` (the same fused kernel, called directly);
* ``analytic_sac_low`` / ``analytic_value`` / ``analytic_rnd``: ``SAC.update``, V's and RND's update through
  autograd (``analytic_grads=False``) vs the hand-derived gradients of :mod:`lesc_core.agent.grads` (the default).

Writes bench/results/speed/lean_updates.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from lesc_core.agent import optim as lean_optim
from lesc_core.agent.components import RNDLearner, ValueLearner
from lesc_core.agent.inference import NumpyGaussianPolicy, NumpyMLP
from lesc_core.agent.networks import mlp
from lesc_core.agent.sac import SAC, SACConfig
from services.run.provenance import machine_info

ROOT = Path(__file__).resolve().parents[1]

RESULTS = ROOT / "bench" / "results" / "speed" / "lean_updates.json"


def reference_update(sac: SAC, batch: dict[str, torch.Tensor]) -> None:
    """The SAC step before issue 9: what the lean ``SAC.update`` computes, written the textbook way."""
    cfg = sac.config
    obs, action, reward, mask = batch["obs"], batch["action"], batch["reward"], batch["mask"]
    alpha = sac.log_alpha.detach().exp()
    y = sac.soft_target(reward, batch["next_obs"], mask)
    q = sac.critic(obs, sac.actor.to_unit(action))
    sac.critic_optim.zero_grad(set_to_none=True)
    (0.5 * (q - y).pow(2).mean(1).sum()).backward()
    sac.critic_optim.step()
    u, logp = sac.actor.sample(obs, sac.generator)
    sac.critic.requires_grad_(False)
    pi_loss = (alpha * logp - sac.critic(obs, u).min(0).values).mean()
    sac.critic.requires_grad_(True)
    sac.actor_optim.zero_grad(set_to_none=True)
    pi_loss.backward()
    sac.actor_optim.step()
    if sac.alpha_optim is not None:
        sac.alpha_optim.zero_grad(set_to_none=True)
        (-(sac.log_alpha * (logp.detach() + sac.target_entropy)).mean()).backward()
        sac.alpha_optim.step()
    with torch.no_grad():
        for tp, sp in zip(sac.critic_target.parameters(), sac.critic.parameters(), strict=True):
            tp.mul_(1.0 - cfg.polyak).add_(sp, alpha=cfg.polyak)


def _paired(old: Callable[[], None], new: Callable[[], None], n: int, rounds: int) -> dict[str, float]:
    for _ in range(max(3, n // 10)):
        old()
        new()
    t_old, t_new = [], []
    for _ in range(rounds):
        for fn, acc in ((old, t_old), (new, t_new)):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            acc.append((time.perf_counter() - t0) / n)
    ratios = [a / b for a, b in zip(t_old, t_new, strict=True)]
    return {"old_us": statistics.median(t_old) * 1e6, "new_us": statistics.median(t_new) * 1e6,
            "speedup_median": statistics.median(ratios), "speedup_min": min(ratios), "speedup_max": max(ratios)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--updates", type=int, default=100)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    D, A, B = 29, 8, 128

    def batch() -> dict[str, torch.Tensor]:
        return {"obs": torch.randn(B, D + 4), "action": torch.rand(B, A) * 32 - 16, "reward": -torch.rand(B),
                "next_obs": torch.randn(B, D + 4), "mask": torch.ones(B)}

    pool = [batch() for _ in range(8)]
    cfg = SACConfig(target_clamp=(None, 0.0))
    box = 16.0 * np.ones(A)
    lean, ref = SAC(D + 4, -box, box, cfg), SAC(D + 4, -box, box, cfg)
    i = [0]

    def nxt() -> dict[str, torch.Tensor]:
        i[0] += 1
        return pool[i[0] % len(pool)]

    out: dict[str, object] = {"machine": machine_info(), "rounds": args.rounds}
    out["sac_low"] = _paired(lambda: reference_update(ref, nxt()), lambda: lean.update(nxt(), stats=False),
                             args.updates, args.rounds)

    v_new = ValueLearner(D)
    v_old = ValueLearner(D, analytic_grads=False)
    v_old.opt = torch.optim.Adam(v_old.net.parameters(), lr=3e-4)  # the optimiser before issue 9

    def v_batch() -> dict[str, np.ndarray]:
        return {"obs": rng.normal(size=(256, D)).astype(np.float32), "phi": rng.normal(size=(256, 2)),
                "next_obs": rng.normal(size=(256, D)).astype(np.float32), "next_phi": rng.normal(size=(256, 2)),
                "goal": rng.normal(size=(256, 2))}

    vb = [v_batch() for _ in range(4)]

    out["value"] = _paired(lambda: v_old.update(vb[i[0] % 4]), lambda: v_new.update(vb[i[0] % 4]),
                           args.updates, args.rounds)

    phi_t = mlp([D, 100, 100, 2]).eval()
    phi_np = NumpyMLP(phi_t)
    pi = NumpyGaussianPolicy(D + 4, -box.astype(np.float32), box.astype(np.float32), (256, 256))
    gen = torch.Generator().manual_seed(0)
    obs = rng.normal(size=D).astype(np.float32)
    g = np.zeros(2, np.float32)

    @torch.inference_mode()
    def torch_step() -> None:
        p = phi_t(torch.as_tensor(obs)).numpy()
        x = torch.as_tensor(np.concatenate([obs, p, g]))[None]
        pi.net.to_env(pi.net.sample(x, gen)[0])[0].numpy()

    def numpy_step() -> None:
        p = phi_np(obs)
        pi.act(np.concatenate([obs, p, g]), False, rng)

    out["actor_inference"] = _paired(torch_step, numpy_step, 20 * args.updates, args.rounds)

    def with_lean(enabled: bool, fn: Callable[[], object]) -> Callable[[], None]:
        def run() -> None:
            lean_optim.LEAN_ADAM = enabled
            fn()
        return run

    other = SAC(D + 4, -box, box, cfg)
    out["lean_adam_sac_low"] = _paired(with_lean(False, lambda: other.update(nxt(), stats=False)),
                                       with_lean(True, lambda: lean.update(nxt(), stats=False)),
                                       args.updates, args.rounds)
    v_other = ValueLearner(D)
    out["lean_adam_value"] = _paired(with_lean(False, lambda: v_other.update(vb[i[0] % 4])),
                                     with_lean(True, lambda: v_new.update(vb[i[0] % 4])), args.updates, args.rounds)
    lean_optim.LEAN_ADAM = True
    via_autograd = SAC(D + 4, -box, box, dataclasses.replace(cfg, analytic_grads=False))
    out["analytic_sac_low"] = _paired(lambda: via_autograd.update(nxt(), stats=False),
                                      lambda: lean.update(nxt(), stats=False), args.updates, args.rounds)
    v_autograd = ValueLearner(D, analytic_grads=False)
    out["analytic_value"] = _paired(lambda: v_autograd.update(vb[i[0] % 4]), lambda: v_new.update(vb[i[0] % 4]),
                                    args.updates, args.rounds)
    rnd_obs = [rng.normal(size=(128, D)).astype(np.float32) for _ in range(4)]
    rnd_new, rnd_autograd = RNDLearner(D, input="obs_norm"), RNDLearner(D, input="obs_norm", analytic_grads=False)
    out["analytic_rnd"] = _paired(lambda: rnd_autograd.update(rnd_obs[i[0] % 4]),
                                  lambda: rnd_new.update(rnd_obs[i[0] % 4]), args.updates, args.rounds)
    for k in ("sac_low", "value", "actor_inference", "lean_adam_sac_low", "lean_adam_value", "analytic_sac_low",
              "analytic_value", "analytic_rnd"):
        r = out[k]
        assert isinstance(r, dict)
        print(f"{k:16s} old {r['old_us']:8.1f} µs  new {r['new_us']:8.1f} µs  speedup ×{r['speedup_median']:.2f} "
              f"(rounds {r['speedup_min']:.2f}–{r['speedup_max']:.2f})")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
