"""φ, RND and V learners on real data: a 2-D random walk and random-start Point Maze (docs/algorithm.md §3.5–§3.7)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lesc_core.agent.components import PhiLearner, RNDLearner, ValueLearner
from lesc_core.agent.replay import Episode, EpisodeReplay
from lesc_core.planning.measures import discounted_novelty

torch.set_num_threads(1)

T, C, NOISE = 100, 10, 4
D = 2 + NOISE


def _episode(obs: np.ndarray, xy: np.ndarray, actions: np.ndarray, goal: np.ndarray, **kw) -> Episode:
    n = len(actions)
    return Episode(
        obs=np.asarray(obs, np.float32),
        xy=np.asarray(xy, np.float32),
        action=np.asarray(actions, np.float32),
        reward=np.asarray(kw.get("reward", np.zeros(n)), np.float32),
        success=np.asarray(kw.get("success", np.zeros(n, bool))),
        hl_action=np.zeros((n, 2), np.float32),
        hl_t0=np.zeros(n, np.int32),
        hl_source=np.full(n, 4, np.uint8),
        kind="pretrain",
        goal=np.asarray(goal, np.float32),
    )


@pytest.fixture(scope="module")
def walk() -> EpisodeReplay:
    """40 episodes of a clipped Gaussian random walk (σ = 0.5) on [−8, 8]²; obs = position ⊕ 4 noise dims."""
    rng = np.random.default_rng(0)
    rb = EpisodeReplay(40 * T, T, D, 2)
    for _ in range(40):
        p = np.zeros((T + 1, 2))
        p[0] = rng.uniform(-8, 8, 2)
        for t in range(T):
            p[t + 1] = np.clip(p[t] + rng.normal(0, 0.5, 2), -8, 8)
        obs = np.concatenate([p, rng.normal(0, 1, (T + 1, NOISE))], axis=1)
        rb.add(_episode(obs, p, rng.uniform(-1, 1, (T, 2)), np.zeros(2)))
    return rb


@pytest.fixture(scope="module")
def point_maze() -> EpisodeReplay:
    """40 random-start Point Maze episodes of 100 uniform random actions (docs/algorithm.md §3.1 collect, shortened)."""
    gymnasium = pytest.importorskip("gymnasium")
    pytest.importorskip("lesc_core.envs")
    env = gymnasium.make("lesc/PointMaze-v0", random_start=True, max_episode_steps=T)
    env.action_space.seed(0)
    rb = EpisodeReplay(40 * T, T, 6, 2)
    for i in range(40):
        o, _ = env.reset(seed=i)
        obs, xy, acts, rew, suc = [o["observation"]], [o["achieved_goal"]], [], [], []
        for _ in range(T):
            a = env.action_space.sample()
            o, r, _, _, info = env.step(a)
            obs.append(o["observation"])
            xy.append(info["xy"])
            acts.append(a)
            rew.append(r)
            suc.append(info["is_success"])
        rb.add(_episode(np.array(obs), np.array(xy), np.array(acts), o["desired_goal"], reward=rew, success=suc))
    env.close()
    return rb


def _phi_round(rb: EpisodeReplay, c: int, steps: int, lam: float = 0.0, phi: PhiLearner | None = None):
    rng = np.random.default_rng(1)
    phi = phi or PhiLearner(rb.obs_dim, c=c, lr=1e-3, seed=0)  # lr × 10 to keep the test short
    phi.begin_round(rb, lam)
    before = phi.triplet_eval(rb, 2000, rng)
    first = phi.train_steps(100, rb, rng)
    phi.train_steps(steps - 200, rb, rng)
    last = phi.train_steps(100, rb, rng)
    phi.end_round()
    return phi, before, first, last, phi.triplet_eval(rb, 2000, rng)


def test_phi_round_on_random_walk(walk: EpisodeReplay, tmp_path) -> None:
    phi, before, first, last, after = _phi_round(walk, C, 1200)
    assert last["phi_triplet"] < 0.8 * first["phi_triplet"]
    assert after["phi_triplet"] < 0.6 * before["phi_triplet"]
    assert after["phi_dist_c"] > 2.0 * after["phi_dist_1"]  # c-step pairs pushed apart, 1-step pulled in
    assert after["phi_dist_c"] > 1.2  # HESS margin: ½‖Δ‖² → 1 means ‖Δ‖ → √2
    assert first["phi_reg"] == 0.0 and phi.round_index == 1
    assert not np.allclose(phi.prio[walk.all_slots()], 1.0)  # losses written back
    # Round 1: φ_old frozen, regulariser active; the cache follows set_phi.
    walk.set_phi(phi.phi_numpy)
    np.testing.assert_allclose(walk.phi[0], phi.phi_numpy(walk.obs[0]), atol=1e-6)
    phi.begin_round(walk, lam=0.1)
    m = phi.train_steps(20, walk, np.random.default_rng(2))
    assert m["phi_reg"] > 0.0 and m["phi_loss"] > m["phi_triplet"]
    # Checkpoint round trip through safetensors (flat tensors, optimiser state included).
    safetensors = pytest.importorskip("safetensors.torch")
    sd = phi.state_dict()
    assert any(k.startswith("phi_opt.") for k in sd) and any(k.startswith("phi_old.") for k in sd)
    safetensors.save_file(sd, str(tmp_path / "phi.safetensors"))
    other = PhiLearner(D, c=C, seed=5)
    other.load_state_dict(safetensors.load_file(str(tmp_path / "phi.safetensors")))
    np.testing.assert_allclose(other.phi_numpy(walk.obs[1]), phi.phi_numpy(walk.obs[1]), atol=1e-6)
    np.testing.assert_array_equal(other.prio, phi.prio)
    assert other.round_index == phi.round_index
    phi.end_round()


def test_value_ranks_near_goals_on_random_walk(walk: EpisodeReplay) -> None:
    walk.set_phi(lambda o: o[:, :2].copy())  # φ = position, so the test isolates V
    rng = np.random.default_rng(3)
    v = ValueLearner(D, seed=0)
    for _ in range(800):
        m = v.step(walk, rng)
    assert np.isfinite(m["v_loss"])
    obs = walk.sample_states(400, rng)
    ang = rng.uniform(0, 2 * np.pi, 400)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1).astype(np.float32)
    near = v.value(obs, obs[:, :2], obs[:, :2] + 1.5 * u)
    far = v.value(obs, obs[:, :2], obs[:, :2] + 8.0 * u)
    assert (near > far).mean() > 0.85
    assert near.max() <= 0.0 and far.min() >= -100.0
    fn = v.value_fn_for(lambda o: o[:, :2].copy())
    np.testing.assert_allclose(fn(obs, obs[:, :2] + 1.5 * u), near, atol=1e-6)
    other = ValueLearner(D, seed=9)
    other.load_state_dict(v.state_dict())
    np.testing.assert_allclose(other.value(obs, obs[:, :2], obs[:, :2]), v.value(obs, obs[:, :2], obs[:, :2]))


def test_phi_then_value_on_point_maze(point_maze: EpisodeReplay) -> None:
    """algorithm.md §3.1 `fit` in miniature: φ round 0, commit, V pre-training; V ranks near goals above far ones."""
    rb, c = point_maze, 20
    phi, before, _, _, after = _phi_round(rb, c, 1000)
    assert after["phi_triplet"] < 0.6 * before["phi_triplet"]
    assert after["phi_dist_c"] > 2.0 * after["phi_dist_1"]
    rb.set_phi(phi.phi_numpy)
    rng = np.random.default_rng(4)
    v = ValueLearner(6, seed=0)
    for _ in range(1000):
        v.step(rb, rng)
    slots = rb.all_slots()
    s, t = rng.choice(slots, 300), rng.integers(0, T - 5, 300)
    all_xy, all_phi = rb.xy[slots].reshape(-1, 2), rb.phi[slots].reshape(-1, 2)
    far = np.stack([all_phi[rng.choice(np.flatnonzero(np.linalg.norm(all_xy - x, axis=1) > 8.0))] for x in rb.xy[s, t]])
    v_near = v.value(rb.obs[s, t], rb.phi[s, t], rb.phi[s, t + 5])  # 5 steps later on the same trajectory
    v_far = v.value(rb.obs[s, t], rb.phi[s, t], far)  # a visited state > 8 maze units away
    assert (v_near > v_far).mean() > 0.85


def test_rnd_error_drops_on_trained_states_only(walk: EpisodeReplay) -> None:
    rng = np.random.default_rng(5)
    rnd = RNDLearner(D, seed=0)
    seen = walk.sample_states(500, rng)
    novel = np.concatenate([rng.uniform(20, 30, (500, 2)), rng.normal(3, 1, (500, NOISE))], axis=1)
    novel = novel.astype(np.float32)
    e_seen0 = rnd.errors(seen).mean()
    for _ in range(600):
        m = rnd.step(walk, rng)
    e_seen, e_novel = rnd.errors(seen).mean(), rnd.errors(novel).mean()
    assert e_seen < 0.2 * e_seen0 and e_novel > 3.0 * e_seen and m["rnd_loss"] > 0
    # Eq. 6 per stored episode, along that episode only.
    slots = walk.pool_slots(3)
    nov = rnd.episode_novelty(walk, slots, C, 0.99)
    assert nov.shape == (3, T + 1)
    np.testing.assert_allclose(nov[1], discounted_novelty(rnd.errors(walk.obs[slots[1]]), C, 0.99), rtol=1e-6)
    # The target is fixed; the predictor round-trips with its optimiser.
    other = RNDLearner(D, seed=7)
    other.load_state_dict(rnd.state_dict())
    np.testing.assert_allclose(other.errors(novel), rnd.errors(novel), rtol=1e-6)
    assert all(not p.requires_grad for p in rnd.target.parameters())


def test_phi_align_to_undoes_a_rigid_drift() -> None:
    """align_to: a rotated, reflected and shifted φ is mapped back onto φ_old; distances are unchanged."""
    rng = np.random.default_rng(0)
    phi = PhiLearner(obs_dim=5, c=5, seed=3)
    obs = rng.normal(size=(2000, 5)).astype(np.float32)
    old = phi.phi_numpy(obs)
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) @ np.diag([1.0, -1.0])
    with torch.no_grad():  # drift the output layer rigidly: y ↦ y·R + (3, −2)
        last = phi.net[-1]
        Rt = torch.as_tensor(R, dtype=torch.float32)
        last.weight.copy_(Rt.T @ last.weight)
        last.bias.copy_(last.bias @ Rt + torch.tensor([3.0, -2.0]))
    drifted = phi.phi_numpy(obs)
    assert np.abs(drifted - old).max() > 1.0
    info = phi.align_to(obs, old)
    aligned = phi.phi_numpy(obs)
    assert info["phi_align_rms_before"] > 1.0 and info["phi_align_rms_after"] < 1e-3
    np.testing.assert_allclose(aligned, old, atol=1e-3)
    d = lambda x: np.linalg.norm(x[:100, None] - x[None, :100], axis=-1)  # noqa: E731
    np.testing.assert_allclose(d(aligned), d(drifted), atol=1e-3)
