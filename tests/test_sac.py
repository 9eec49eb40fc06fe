"""SAC (lesc_core/agent/sac.py): densities, bounds, target clamp, exact resume, Policy rebuild, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch.distributions import AffineTransform, Normal, TanhTransform, TransformedDistribution

from bench.lean_updates import reference_update
from lesc_core.agent.sac import SAC, Policy, SACConfig, SquashedGaussianActor

torch.set_num_threads(1)

LOW = np.array([-1.0, -0.25, -3.0], dtype=np.float32)  # asymmetric, like the Point (pitfall 24)
HIGH = np.array([1.0, 0.25, 20.0], dtype=np.float32)
SMALL = SACConfig(hidden=(32, 32), batch_size=16)


def _batch(obs_dim: int, act_low: np.ndarray, act_high: np.ndarray, n: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
        "action": rng.uniform(act_low, act_high, size=(n, len(act_low))).astype(np.float32),
        "reward": rng.normal(size=n).astype(np.float32) * 5.0,
        "next_obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
        "mask": (rng.uniform(size=n) > 0.2).astype(np.float32),
    }


def test_log_prob_matches_change_of_variables() -> None:
    torch.manual_seed(0)
    actor = SquashedGaussianActor(5, LOW, HIGH, (16,))
    obs = torch.randn(64, 5) * 3.0
    u, logp_u = actor.sample(obs, torch.Generator().manual_seed(1))
    a = actor.to_env(u)
    mean, log_std = actor.dist_params(obs)
    ref = TransformedDistribution(
        Normal(mean, log_std.exp()), [TanhTransform(), AffineTransform(actor.centre, actor.half)]
    )
    # Sampled log-density of u minus Σ log half = density of a in env units = torch's reference.
    half_log = actor.half.log().sum()
    keep = u.abs().max(-1).values < 0.999  # atanh is ill-conditioned right at the edges
    torch.testing.assert_close((logp_u - half_log)[keep], ref.log_prob(a).sum(-1)[keep], atol=1e-3, rtol=1e-4)
    torch.testing.assert_close(actor.log_prob_env(obs, a)[keep], (logp_u - half_log)[keep], atol=1e-3, rtol=1e-4)


def test_env_density_integrates_to_one_on_asymmetric_box() -> None:
    torch.manual_seed(0)
    actor = SquashedGaussianActor(3, np.array([-0.25]), np.array([3.0]), (8,))
    obs = torch.randn(4, 3)
    grid = torch.linspace(-0.25, 3.0, 200_001)[1:-1]
    dens = actor.log_prob_env(obs.repeat_interleave(len(grid), 0), grid.repeat(4).unsqueeze(-1)).exp()
    mass = torch.trapezoid(dens.view(4, -1), grid, dim=-1)
    torch.testing.assert_close(mass, torch.ones(4), atol=2e-3, rtol=0)


def test_actions_within_bounds_and_deterministic_is_scaled_tanh_mean() -> None:
    sac = SAC(5, LOW, HIGH, SMALL, seed=3)
    obs = np.random.default_rng(0).normal(size=(256, 5)).astype(np.float32) * 100.0  # saturate tanh
    for det in (False, True):
        a = sac.act(obs, deterministic=det)
        assert a.dtype == np.float32 and a.shape == (256, 3)
        assert (a >= LOW).all() and (a <= HIGH).all()
    single = sac.act(obs[0], deterministic=True)
    assert single.shape == (3,)
    with torch.no_grad():
        mean = sac.actor.dist_params(torch.as_tensor(obs[:1]))[0]
    expected = (HIGH + LOW) / 2 + (HIGH - LOW) / 2 * np.tanh(mean.numpy()[0])
    np.testing.assert_allclose(single, expected, rtol=1e-5, atol=1e-5)
    hi20 = SAC(4, -20 * np.ones(2), 20 * np.ones(2), SMALL).act(np.zeros(4), deterministic=True)
    assert np.abs(hi20).max() <= 20.0


@pytest.mark.parametrize("clamp", [(-5.0, 0.0), (None, 0.0), (-5.0, None)])
def test_target_clamp_respected(clamp: tuple[float | None, float | None]) -> None:
    cfg = SACConfig(hidden=(32, 32), auto_entropy=False, fixed_alpha=0.2, target_clamp=clamp)
    sac = SAC(4, -20 * np.ones(2), 20 * np.ones(2), cfg, seed=1)
    b = _batch(4, -20 * np.ones(2), 20 * np.ones(2), 512)
    reward = torch.linspace(-30.0, 30.0, 512)
    y = sac.soft_target(reward, torch.as_tensor(b["next_obs"]), torch.as_tensor(b["mask"]))
    lo, hi = clamp
    assert lo is None or y.min().item() >= lo
    assert hi is None or y.max().item() <= hi
    assert (lo is None or (y == lo).any()) and (hi is None or (y == hi).any())  # clamp was active
    # Unclamped entries equal the Eq. 1 formula computed by hand with the same noise.
    gen_state = sac.generator.get_state()
    y2 = sac.soft_target(reward, torch.as_tensor(b["next_obs"]), torch.as_tensor(b["mask"]))
    sac.generator.set_state(gen_state)
    with torch.no_grad():
        u, logp = sac.actor.sample(torch.as_tensor(b["next_obs"]), sac.generator)
        q = sac.critic_target(torch.as_tensor(b["next_obs"]), u).min(0).values
    raw = reward + 0.99 * torch.as_tensor(b["mask"]) * (q - 0.2 * logp)
    inside = (raw > (lo if lo is not None else -1e9)) & (raw < (hi if hi is not None else 1e9))
    torch.testing.assert_close(y2[inside], raw[inside], atol=1e-4, rtol=1e-5)
    for _ in range(3):
        sac.update(b)  # and the update path runs with a clamp


def test_init_is_seeded_and_leaves_global_rng_alone() -> None:
    torch.manual_seed(99)
    expected = torch.rand(3)
    torch.manual_seed(99)
    a, b = SAC(5, LOW, HIGH, SMALL, seed=4), SAC(5, LOW, HIGH, SMALL, seed=4)
    assert torch.equal(torch.rand(3), expected)
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k
    assert not torch.equal(a.actor.net[0].weight, SAC(5, LOW, HIGH, SMALL, seed=5).actor.net[0].weight)


@pytest.mark.parametrize("auto_entropy", [True, False])
def test_state_dict_safetensors_round_trip_is_exact_resume(auto_entropy: bool) -> None:
    cfg = SACConfig(hidden=(32, 32), auto_entropy=auto_entropy, target_clamp=(None, 0.0))
    a = SAC(6, LOW, HIGH, cfg, seed=7)
    batches = [_batch(6, LOW, HIGH, 32, seed=s) for s in range(6)]
    for b in batches[:4]:
        a.update(b)
    sd = a.state_dict()
    assert all(isinstance(v, torch.Tensor) for v in sd.values())
    assert {"log_alpha", "rng_state", "updates", "actor.low", "critic.weights.0"} <= sd.keys()
    assert any(k.startswith("critic_optim.state.") for k in sd) and any(k.startswith("critic_target.") for k in sd)
    restored = SAC(6, LOW, HIGH, cfg, seed=123)  # different init and RNG: everything must come from sd
    restored.load_state_dict(st_load(st_save(sd)))
    assert restored.updates == a.updates == 4
    obs = batches[0]["obs"]
    np.testing.assert_array_equal(restored.act(obs, deterministic=True), a.act(obs, deterministic=True))
    np.testing.assert_array_equal(restored.act(obs), a.act(obs))  # same exploration noise
    for b in batches[4:]:
        assert restored.update(b) == a.update(b)
    after_a, after_r = a.state_dict(), restored.state_dict()
    assert list(after_a) == list(after_r)
    for k, v in after_a.items():
        assert torch.equal(v, after_r[k]), k


def test_policy_rebuilds_actor_from_prefixed_bundle() -> None:
    sac = SAC(7, LOW, HIGH, SACConfig(hidden=(48, 24)), seed=2)
    sac.update(_batch(7, LOW, HIGH, 32))
    bundle = {f"lo_actor.{k}": v for k, v in sac.actor_state_dict().items()}
    bundle["phi.0.weight"] = torch.zeros(2, 7)  # other modules in the same blob are ignored
    policy = Policy(st_load(st_save(bundle)), prefix="lo_actor.")
    assert (policy.obs_dim, policy.act_dim) == (7, 3)
    obs = np.random.default_rng(1).normal(size=(10, 7)).astype(np.float32)
    np.testing.assert_array_equal(policy.act(obs, deterministic=True), sac.act(obs, deterministic=True))
    sampled = policy.act(obs)
    assert sampled.shape == (10, 3) and (sampled >= LOW).all() and (sampled <= HIGH).all()
    sac.update(_batch(7, LOW, HIGH, 32, seed=1))
    policy.load(sac.actor_state_dict())
    np.testing.assert_array_equal(policy.act(obs[0], deterministic=True), sac.act(obs[0], deterministic=True))


def test_entropy_in_env_units_shifts_target_by_log_scale() -> None:
    b = _batch(4, LOW, HIGH, 64)
    targets = []
    for env_units in (False, True):
        cfg = SACConfig(hidden=(16,), auto_entropy=False, fixed_alpha=0.2, entropy_in_env_units=env_units)
        sac = SAC(4, LOW, HIGH, cfg, seed=5)
        targets.append(sac.soft_target(*(torch.as_tensor(b[k]) for k in ("reward", "next_obs", "mask"))))
    shift = 0.99 * torch.as_tensor(b["mask"]) * 0.2 * float(np.log((HIGH - LOW) / 2).sum())
    torch.testing.assert_close(targets[1], targets[0] + shift, atol=1e-4, rtol=1e-5)


class PointGoal:
    """2-D point: obs (pos, goal), action = velocity in the asymmetric box [−1, 1]×[−0.5, 0.5] (the y axis
    is scaled ×2 so both axes move alike); reward −distance, 0 and terminal once within 0.3 of the goal."""

    low = np.array([-1.0, -0.5], dtype=np.float32)
    high = np.array([1.0, 0.5], dtype=np.float32)
    radius, horizon = 0.3, 12

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self) -> np.ndarray:
        self.pos = self.rng.uniform(-2.0, 2.0, 2).astype(np.float32)
        self.goal = self.rng.uniform(-2.0, 2.0, 2).astype(np.float32)
        self.t = 0
        return np.concatenate([self.pos, self.goal])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        self.pos = np.clip(self.pos + 0.5 * action * np.array([1.0, 2.0], np.float32), -2.5, 2.5)
        self.t += 1
        dist = float(np.linalg.norm(self.pos - self.goal))
        success = dist < self.radius
        reward = 0.0 if success else -dist
        return np.concatenate([self.pos, self.goal]), reward, success, self.t >= self.horizon


def _success_rate(sac: SAC, episodes: int, seed: int) -> float:
    env, wins = PointGoal(seed), 0
    for _ in range(episodes):
        obs, done, success = env.reset(), False, False
        while not done:
            obs, _, success, done = env.step(sac.act(obs, deterministic=True))
            done = done or success
        wins += success
    return wins / episodes


def test_sac_learns_point_goal_reaching() -> None:
    cfg = SACConfig(hidden=(64, 64), batch_size=128, gamma=0.9, target_clamp=(None, 0.0))
    sac = SAC(4, PointGoal.low, PointGoal.high, cfg, seed=0)
    before = _success_rate(sac, 100, seed=10_000)
    env, cap, n = PointGoal(0), 5000, 0
    buf = {k: np.zeros((cap, d), np.float32) for k, d in (("obs", 4), ("action", 2), ("next_obs", 4))}
    buf |= {"reward": np.zeros(cap, np.float32), "mask": np.zeros(cap, np.float32)}
    rng = np.random.default_rng(0)
    obs = env.reset()
    for step in range(3000):
        action = rng.uniform(env.low, env.high).astype(np.float32) if step < 300 else sac.act(obs)
        next_obs, reward, success, timeout = env.step(action)
        for key, val in (("obs", obs), ("action", action), ("next_obs", next_obs), ("reward", reward)):
            buf[key][n] = val
        buf["mask"][n] = 0.0 if success else 1.0  # a time-limit cut still bootstraps
        n += 1
        obs = env.reset() if success or timeout else next_obs
        if n >= cfg.batch_size:
            idx = rng.integers(0, n, cfg.batch_size)
            stats = sac.update({k: v[idx] for k, v in buf.items()})
    after = _success_rate(sac, 100, seed=10_000)
    assert all(np.isfinite(v) for v in stats.values())
    assert stats["q_mean"] <= 0.5  # rewards ≤ 0 and the target is clamped to ≤ 0
    assert before <= 0.2, before
    assert after >= 0.8 and after > before + 0.5, (before, after)


@pytest.mark.parametrize("auto_entropy", [True, False])
def test_lean_update_matches_the_textbook_step(auto_entropy: bool) -> None:
    """issue 9: autograd.grad per loss, no requires_grad toggles, foreach lerp — the same parameters
    as backward/zero_grad (bench/lean_updates.py's reference_update) after 20 steps."""
    cfg = SACConfig(hidden=(32, 32), batch_size=16, auto_entropy=auto_entropy)
    lean, ref = SAC(7, LOW, HIGH, cfg, seed=3), SAC(7, LOW, HIGH, cfg, seed=3)
    for i in range(20):
        batch = _batch(7, LOW, HIGH, 16, seed=i)
        lean.update(batch, stats=i % 2 == 0)
        reference_update(ref, {k: torch.as_tensor(v) for k, v in batch.items()})
    for name in ("actor", "critic", "critic_target"):
        for (k, a), b in zip(getattr(lean, name).state_dict().items(), getattr(ref, name).state_dict().values(),
                             strict=True):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6, msg=f"{name}.{k}")
    torch.testing.assert_close(lean.log_alpha, ref.log_alpha)
    assert lean.update(_batch(7, LOW, HIGH, 16), stats=False) == {}


def test_foreach_lerp_is_the_polyak_step() -> None:
    """torch._foreach_lerp_ (pinned torch 2.13.0) is θ′ ← (1 − τ)·θ′ + τ·θ."""
    target, source = [torch.randn(5, 3), torch.randn(4)], [torch.randn(5, 3), torch.randn(4)]
    want = [(1 - 0.005) * t + 0.005 * s for t, s in zip(target, source, strict=True)]
    torch._foreach_lerp_(target, source, 0.005)
    for got, w in zip(target, want, strict=True):
        torch.testing.assert_close(got, w)
