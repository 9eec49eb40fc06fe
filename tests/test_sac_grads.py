"""The hand-derived SAC gradients (lesc_core/sac_grads.py, issue 9) are autograd's, piece by piece and
over whole updates."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lesc_core import sac_grads as G
from lesc_core.networks import mlp
from lesc_core.sac import LOG_STD_MAX, LOG_STD_MIN, SAC, SACConfig, TwinQ

LOW = np.array([-1.0, -0.25, -3.0], np.float32)
HIGH = np.array([1.0, 0.25, 5.0], np.float32)


def _close(got: list[torch.Tensor], want: tuple[torch.Tensor, ...]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("sizes", [[5, 3], [5, 16, 3], [7, 32, 16, 4]])
def test_mlp_backward_is_autograds(sizes: list[int]) -> None:
    torch.manual_seed(0)
    net = mlp(sizes)
    x, d_out = torch.randn(11, sizes[0]), torch.randn(11, sizes[-1])
    layers = [(m.weight, m.bias) for m in net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        acts = G.mlp_forward(layers, x)
    torch.testing.assert_close(acts[-1], net(x).detach())
    want = torch.autograd.grad((net(x) * d_out).sum(), list(net.parameters()))
    _close(G.mlp_backward(layers, acts[:-1], d_out), want)


@pytest.mark.parametrize("hidden", [(16,), (32, 16)])
def test_twin_param_grads_are_autograds(hidden: tuple[int, ...]) -> None:
    torch.manual_seed(1)
    q = TwinQ(6, hidden)
    x, d_q = torch.randn(9, 6), torch.randn(2, 9, 1)
    weights, biases = q.layers()
    with torch.no_grad():
        acts = G.twin_forward(weights, biases, x)
    out = q(x[:, :4], x[:, 4:])
    torch.testing.assert_close(acts[-1].squeeze(-1), out.detach())
    want = torch.autograd.grad((out * d_q.squeeze(-1)).sum(), list(q.parameters()))
    _close(G.twin_param_grads(weights, acts, d_q), want)


@pytest.mark.parametrize("which", ["argmin", "all-first", "all-second"])
def test_twin_min_input_grad_is_autograds(which: str) -> None:
    torch.manual_seed(2)
    q = TwinQ(6, (16, 8))
    obs, u = torch.randn(10, 4), torch.randn(10, 2, requires_grad=True)
    weights, biases = q.layers()
    with torch.no_grad():
        acts = G.twin_forward(weights, biases, torch.cat([obs, u.detach()], 1))
    out = q(obs, u)  # (2, B)
    idx = {"argmin": out.min(0).indices, "all-first": torch.zeros(10, dtype=torch.long),
           "all-second": torch.ones(10, dtype=torch.long)}[which]
    (want,) = torch.autograd.grad(out.gather(0, idx[None]).sum(), [u])
    got = G.twin_min_input_grad(weights, acts, idx, slice(4, None))
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)


def test_policy_output_grad_is_autograds_including_the_log_std_clamp() -> None:
    torch.manual_seed(3)
    out = torch.randn(12, 6) * 3
    out[0, 3], out[1, 4] = 5.0, -25.0  # log σ outside [−20, 2]: no gradient there
    out.requires_grad_(True)
    eps, dq_du, alpha = torch.randn(12, 3), torch.randn(12, 3), torch.tensor(0.3)
    u, logp, std, inside = G.squashed_sample(out, eps, LOG_STD_MIN, LOG_STD_MAX)
    # min Q stands in as a linear function of u with slope dq_du (what the critic contributes)
    loss = (alpha * logp - (u * dq_du).sum(1)).mean()
    (want,) = torch.autograd.grad(loss, [out])
    with torch.no_grad():
        got = G.policy_output_grad(u, std, eps, inside, dq_du, alpha)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    assert float(got[0, 3]) == 0.0 and float(got[1, 4]) == 0.0


def _batch(obs_dim: int, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
            "action": rng.uniform(LOW, HIGH, (n, 3)).astype(np.float32),
            "reward": -rng.uniform(0, 2, n).astype(np.float32),
            "next_obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
            "mask": (rng.random(n) > 0.1).astype(np.float32)}


@pytest.mark.parametrize(("hidden", "extra"), [
    ((32, 32), {}),
    ((16,), {"auto_entropy": False, "fixed_alpha": 0.2, "target_clamp": (-10.0, 0.0)}),
    ((24, 16, 8), {"entropy_in_env_units": True, "target_clamp": (None, 0.0)}),
])
def test_analytic_update_follows_the_autograd_update(hidden: tuple[int, ...], extra: dict) -> None:
    """Same seed, same batches: 30 analytic updates end where 30 autograd updates do (parameters, α,
    optimiser state, the generator), and report the same statistics."""
    base = {"hidden": hidden, "batch_size": 16, **extra}
    fast = SAC(7, LOW, HIGH, SACConfig(**base), seed=4)
    slow = SAC(7, LOW, HIGH, SACConfig(**base, analytic_grads=False), seed=4)
    for i in range(30):
        batch = _batch(7, 16, seed=i)
        a, b = fast.update(batch), slow.update(batch)
        for key in a:
            assert a[key] == pytest.approx(b[key], rel=1e-4, abs=1e-5), (i, key)
    got, want = fast.state_dict(), slow.state_dict()
    assert got.keys() == want.keys()
    for key in want:
        if key == "rng_state":
            assert torch.equal(got[key], want[key])
        else:
            torch.testing.assert_close(got[key], want[key], rtol=1e-4, atol=1e-5, msg=key)


def test_analytic_update_refuses_a_non_finite_loss_and_changes_nothing() -> None:
    sac = SAC(7, LOW, HIGH, SACConfig(hidden=(16,), batch_size=8), seed=0)
    batch = _batch(7, 8, seed=0)
    sac.update(batch)
    before = {k: v.clone() for k, v in sac.critic.state_dict().items()}
    batch["reward"][3] = np.nan
    assert sac.update(batch) == {"skipped_nonfinite": 1.0}
    assert sac.skipped_nonfinite == 1 and sac.updates == 1
    for k, v in sac.critic.state_dict().items():
        assert torch.equal(v, before[k])
