"""The hand-derived SAC gradients (lesc_core/agent/grads.py, issue 9) are autograd's, piece by piece and
over whole updates."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lesc_core.agent import grads as G
from lesc_core.agent.components import PhiLearner, RNDLearner, ValueLearner
from lesc_core.agent.networks import mlp
from lesc_core.agent.replay import Episode, EpisodeReplay
from lesc_core.agent.representation import triplet_loss, triplet_loss_grad
from lesc_core.agent.sac import LOG_STD_MAX, LOG_STD_MIN, SAC, SACConfig, TwinQ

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


@pytest.mark.parametrize("rnd_input", ["obs", "obs_norm", "xy"])
def test_analytic_rnd_update_follows_autograd(rnd_input: str) -> None:
    rng = np.random.default_rng(0)
    obs = rng.normal(3.0, 2.0, size=(400, 9)).astype(np.float32)
    fast, slow = (RNDLearner(9, (16, 16, 8), batch_size=32, seed=5, input=rnd_input, analytic_grads=flag)
                  for flag in (True, False))
    for learner in (fast, slow):
        if rnd_input == "obs_norm":
            learner.fit_input(obs)
    for i in range(25):
        x = obs[i * 16:(i * 16) + 32, :2] if rnd_input == "xy" else obs[i * 16:(i * 16) + 32]
        assert fast.update(x)["rnd_loss"] == pytest.approx(slow.update(x)["rnd_loss"], rel=1e-4)
    for key, want in slow.state_dict().items():
        torch.testing.assert_close(fast.state_dict()[key], want, rtol=1e-4, atol=1e-6, msg=key)


def test_analytic_value_update_follows_autograd() -> None:
    rng = np.random.default_rng(1)
    fast, slow = (ValueLearner(9, (16, 16), seed=6, delta=0.5, analytic_grads=flag) for flag in (True, False))
    for _ in range(25):
        batch = {"obs": rng.normal(size=(32, 9)), "phi": rng.normal(size=(32, 2)), "next_obs": rng.normal(size=(32, 9)),
                 "next_phi": rng.normal(size=(32, 2)), "goal": rng.normal(size=(32, 2))}
        a, b = fast.update(batch), slow.update(batch)
        for key in b:
            assert a[key] == pytest.approx(b[key], rel=1e-4, abs=1e-6), key
    for key, want in slow.state_dict().items():
        torch.testing.assert_close(fast.state_dict()[key], want, rtol=1e-4, atol=1e-6, msg=key)


def test_split_mlp_refuses_what_it_cannot_differentiate() -> None:
    with pytest.raises(ValueError, match="ReLU MLP"):
        G.split_mlp(torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Tanh(), torch.nn.Linear(4, 1)))
    with pytest.raises(ValueError, match="ReLU MLP"):
        G.split_mlp(torch.nn.Sequential(torch.nn.LayerNorm(3), torch.nn.Linear(3, 1)))  # trainable input module


@pytest.mark.parametrize("form", ["hess", "paper"])
def test_triplet_loss_grad_is_autograds(form: str) -> None:
    torch.manual_seed(7)
    phi = torch.randn(3 * 12, 2) * 0.8
    phi[12] = phi[0]  # Δ₁ = 0 for one triplet (the norm's gradient is 0 there)
    phi[24 + 1] = phi[1] + 5.0  # one triplet far past the margin: its push term is inactive
    phi.requires_grad_(True)
    t, nxt, c = phi[:12], phi[12:24], phi[24:]
    want_per = triplet_loss(t, nxt, c, form=form, reduction="none")
    (want,) = torch.autograd.grad(want_per.mean(), [phi])
    per, got = triplet_loss_grad(t.detach(), nxt.detach(), c.detach(), form=form)
    torch.testing.assert_close(per, want_per.detach())
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(("form", "spread", "xy_floor"), [("hess", 0.0, 0.0), ("paper", 0.0, 0.0),
                                                       ("hess", 0.5, 0.0), ("paper", 0.5, 0.0),
                                                       ("hess", 0.0, 2.0), ("paper", 0.0, 2.0)])
def test_analytic_phi_round_follows_autograd(form: str, spread: float, xy_floor: float) -> None:
    """A φ round with the stability regulariser (and the spread term, the xy floor): the same losses,
    priorities and weights either way."""
    rng = np.random.default_rng(0)
    T, D = 30, 6
    rb = EpisodeReplay(8 * T, T, D, 2)
    for _ in range(8):
        p = np.cumsum(rng.normal(0, 0.5, (T + 1, 2)), 0)
        obs = np.concatenate([p, rng.normal(0, 1, (T + 1, D - 2))], 1).astype(np.float32)
        rb.add(Episode(obs=obs, xy=p.astype(np.float32), action=rng.uniform(-1, 1, (T, 2)).astype(np.float32),
                       reward=np.zeros(T, np.float32), success=np.zeros(T, bool),
                       hl_action=np.zeros((T, 2), np.float32), hl_t0=np.zeros(T, np.int32),
                       hl_source=np.zeros(T, np.uint8), kind="train", goal=np.zeros(2, np.float32), actor="test",
                       weights_version=0))
    fast, slow = (PhiLearner(D, c=5, lr=1e-3, form=form, batch_size=16, reg_batch_size=8, seed=2,
                             analytic_grads=flag, spread=spread, xy_floor=xy_floor) for flag in (True, False))
    for lam in (0.0, 0.1):  # round 0 without φ_old, round 1 with the regulariser
        stats = []
        for learner in (fast, slow):
            learner.begin_round(rb, lam)
            stats.append(learner.train_steps(40, rb, np.random.default_rng(int(lam * 10))))
            learner.end_round()
        assert ("phi_spread" in stats[0]) == (spread > 0)
        assert ("phi_xy_floor" in stats[0]) == (xy_floor > 0)
        for key in stats[1]:
            assert stats[0][key] == pytest.approx(stats[1][key], rel=1e-4, abs=1e-6), (lam, key)
    np.testing.assert_allclose(fast.prio, slow.prio, rtol=1e-4, atol=1e-6)
    for key, want in slow.state_dict().items():
        torch.testing.assert_close(fast.state_dict()[key], want, rtol=1e-4, atol=1e-6, msg=key)
