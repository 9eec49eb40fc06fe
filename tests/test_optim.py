"""The lean Adam step (``lesc_core.agent.optim``, issue 9) is ``torch.optim.Adam(fused=True).step()`` bit for bit:
SAC and RND trained with and without it end with identical weights and optimiser state, and after its
first step an optimiser's own ``step()`` is no longer called."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lesc_core.agent import optim as lean
from lesc_core.agent.components import RNDLearner
from lesc_core.agent.sac import SAC, SACConfig


def _batches(n: int = 6, B: int = 32, D: int = 9, A: int = 3) -> list[dict[str, torch.Tensor]]:
    g = torch.Generator().manual_seed(0)
    return [{"obs": torch.randn(B, D, generator=g), "action": torch.rand(B, A, generator=g) * 2 - 1,
             "reward": -torch.rand(B, generator=g), "next_obs": torch.randn(B, D, generator=g),
             "mask": torch.ones(B)} for _ in range(n)]


def _train_sac(enabled: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[SAC, int]:
    monkeypatch.setattr(lean, "LEAN_ADAM", enabled)
    sac = SAC(9, -np.ones(3), np.ones(3), SACConfig(hidden=(32, 32), target_clamp=(None, 0.0)), seed=3)
    calls = {"n": 0}
    step = sac.critic_optim.step

    def counted(*a, **k):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        return step(*a, **k)

    sac.critic_optim.step = counted  # type: ignore[method-assign]
    for b in _batches() * 4:
        sac.update(b)
    return sac, calls["n"]


def test_lean_adam_equals_torch_adam_for_sac(monkeypatch: pytest.MonkeyPatch) -> None:
    fast, fast_calls = _train_sac(True, monkeypatch)
    slow, slow_calls = _train_sac(False, monkeypatch)
    assert fast_calls == 1 and slow_calls == 24  # the fast path took every step after the first
    a, b = fast.state_dict(), slow.state_dict()
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k  # weights, Adam moments and step counts alike


def test_lean_adam_equals_torch_adam_for_rnd(monkeypatch: pytest.MonkeyPatch) -> None:
    x = np.random.default_rng(0).normal(size=(20, 64, 7)).astype(np.float32)
    out = []
    for enabled in (True, False):
        monkeypatch.setattr(lean, "LEAN_ADAM", enabled)
        rnd = RNDLearner(7, hidden=(16, 16), seed=1)
        for batch in x:
            rnd.update(batch)
        out.append(rnd.state_dict())
    for k in out[0]:
        assert torch.equal(out[0][k], out[1][k]), k


def test_uncovered_optimisers_fall_back_to_step() -> None:
    w = torch.nn.Parameter(torch.ones(3))
    opt = torch.optim.Adam([w], lr=0.1, weight_decay=0.01)  # weight decay: not the fast path
    for _ in range(3):
        lean.grad_step(opt, (w * w).sum())
    ref = torch.nn.Parameter(torch.ones(3))
    ref_opt = torch.optim.Adam([ref], lr=0.1, weight_decay=0.01)
    for _ in range(3):
        ref_opt.zero_grad()
        (ref * ref).sum().backward()
        ref_opt.step()
    assert torch.equal(w.detach(), ref.detach())
