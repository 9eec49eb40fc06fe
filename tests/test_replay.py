"""EpisodeReplay: FIFO, φ cache (no stale φ), samplers, pool, export (docs/algorithm.md §3.2–§3.4, §3.7)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lesc_core.agent.replay import Episode, EpisodeReplay, low_level_input
from lesc_core.config import ConfigError, resolve_config

D, A = 5, 2


def make_episode(ep_id: int, T: int, c: int, rng: np.random.Generator, kind: str = "train") -> Episode:
    """obs[:, 0] = episode id, obs[:, 1] = t, so every sampled state says where it came from."""
    obs = rng.normal(size=(T + 1, D)).astype(np.float32)
    obs[:, 0], obs[:, 1] = ep_id, np.arange(T + 1)
    t0 = (np.arange(T) // c * c).astype(np.int32)
    return Episode(
        obs=obs,
        xy=obs[:, :2].copy(),
        action=rng.uniform(-1, 1, (T, A)).astype(np.float32),
        reward=-np.ones(T, np.float32),
        success=np.zeros(T, bool),
        hl_action=np.repeat(rng.uniform(-20, 20, (T // c + 1, 2)), c, axis=0)[:T].astype(np.float32),
        hl_t0=t0,
        hl_source=np.ones(T, np.uint8),
        kind=kind,
        goal=np.array([ep_id, -ep_id], np.float32),
        actor=f"actor-{ep_id % 2}",
        weights_version=ep_id,
    )


def id_phi(obs: np.ndarray) -> np.ndarray:
    return obs[:, :2].copy()


def filled_replay(kinds: list[str], T: int, c: int, rng: np.random.Generator, capacity_episodes: int) -> EpisodeReplay:
    """A replay with φ = xy and one ``make_episode(i, ...)`` per entry of ``kinds``."""
    rb = EpisodeReplay(capacity_episodes * T, T, D, A)
    rb.set_phi(id_phi)
    for i, kind in enumerate(kinds):
        rb.add(make_episode(i, T, c, rng, kind=kind))
    return rb


def test_fifo_wraparound_keeps_newest() -> None:
    rng = np.random.default_rng(0)
    T = 10
    rb = EpisodeReplay(3 * T + 5, T, D, A)
    assert rb.n_slots == 3 and len(rb) == 0
    for i in range(5):
        rb.add(make_episode(i, T, 5, rng, kind="pretrain" if i == 3 else "train"))
    assert rb.insert_count == 5 and rb.n_episodes == 3 and len(rb) == 3 * T
    ids = [int(rb.obs[s, 0, 0]) for s in rb.all_slots()]
    assert ids == [2, 3, 4]  # oldest first
    assert [int(rb.obs[s, 0, 0]) for s in rb.train_slots()] == [2, 4]
    ep = rb.episode(int(rb.all_slots()[-1]))
    assert ep.kind == "train" and ep.actor == "actor-0" and ep.weights_version == 4
    states = rb.sample_states(500, rng)
    assert set(np.unique(states[:, 0]).astype(int)) == {2, 3, 4}
    with pytest.raises(ValueError):
        rb.add(make_episode(9, T + 1, 5, rng))


def test_value_goals_future_of_same_episode() -> None:
    rng = np.random.default_rng(1)
    T = 30
    rb = filled_replay(["train", "pretrain"] * 3, T, 5, rng, capacity_episodes=6)  # all kinds
    b = rb.sample_value(2000, rng, future_prob=1.0, window=7)
    assert b["future"].all()
    t, goal_t = b["obs"][:, 1], b["goal"][:, 1]
    np.testing.assert_array_equal(b["goal"][:, 0], b["obs"][:, 0])  # same episode
    k = goal_t - t
    assert k.min() == 1 and k.max() == 7 and (goal_t <= T).all()
    np.testing.assert_array_equal(b["next_obs"][:, 1], t + 1)
    np.testing.assert_array_equal(b["phi"], b["obs"][:, :2])
    np.testing.assert_array_equal(b["next_phi"], b["next_obs"][:, :2])
    # Near the end the window shrinks to T − t: t = T−1 only ever gets k = 1.
    assert (k[t == T - 1] == 1).all()
    b = rb.sample_value(2000, rng, future_prob=0.0)
    assert not b["future"].any() and (b["goal"][:, 0] != b["obs"][:, 0]).any()
    assert set(np.unique(b["obs"][:, 0]).astype(int)) == set(range(6))


def test_low_level_subgoal_rebuilt_from_current_phi() -> None:
    rng = np.random.default_rng(2)
    T, c = 20, 5
    rb = EpisodeReplay(4 * T, T, D, A)
    rb.set_phi(id_phi)
    eps = [make_episode(i, T, c, rng) for i in range(3)]
    for e in eps:
        rb.add(e)
    rb.add(make_episode(7, T, c, rng, kind="pretrain"))
    W = rng.normal(size=(D, 2)).astype(np.float32)

    def new_phi(o: np.ndarray) -> np.ndarray:
        return o @ W

    rb.set_phi(new_phi)  # a φ commit: the whole cache is recomputed
    np.testing.assert_allclose(rb.phi[rb.all_slots()], rb.obs[rb.all_slots()] @ W, rtol=1e-5, atol=1e-5)
    b = rb.sample_low(1000, rng)
    ep_id, t = b["obs"][:, 0].astype(int), b["obs"][:, 1].astype(int)
    assert 7 not in ep_id  # pretrain episodes are not SAC data
    obs_t = np.stack([eps[i].obs[j] for i, j in zip(ep_id, t, strict=True)])
    obs_t0 = np.stack([eps[i].obs[(j // c) * c] for i, j in zip(ep_id, t, strict=True)])
    obs_next = np.stack([eps[i].obs[j + 1] for i, j in zip(ep_id, t, strict=True)])
    hl = np.stack([eps[i].hl_action[j] for i, j in zip(ep_id, t, strict=True)])
    g = obs_t0 @ W + hl  # g_t = φ_current(s_{hl_t0}) + hl_action
    np.testing.assert_allclose(b["obs"][:, :D], obs_t)
    np.testing.assert_allclose(b["obs"][:, D : D + 2], obs_t @ W, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(b["obs"][:, D + 2 :], g, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(b["next_obs"][:, D : D + 2], obs_next @ W, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(b["next_obs"][:, D + 2 :], g, rtol=1e-5, atol=1e-4)  # same subgoal
    np.testing.assert_allclose(b["reward"], -np.linalg.norm(obs_next @ W - g, axis=1), rtol=1e-4, atol=1e-3)
    assert (b["mask"] == 1).all() and b["action"].shape == (1000, A)
    # An insert after the commit is cached with the current φ too.
    slot = rb.add(make_episode(8, T, c, rng))
    np.testing.assert_allclose(rb.phi[slot], rb.obs[slot] @ W, rtol=1e-5, atol=1e-5)


def test_low_level_relative_goal_input() -> None:
    """low.relative_goal: the last two inputs are g − φ(s) (for s_t and for s_{t+1}); the reward is unchanged."""
    rng = np.random.default_rng(3)
    T, c = 20, 5
    rb = filled_replay(["train"] * 3, T, c, rng, capacity_episodes=4)
    b_abs = rb.sample_low(500, np.random.default_rng(9))
    b_rel = rb.sample_low(500, np.random.default_rng(9), relative_goal=True)
    g = b_abs["subgoal"]
    np.testing.assert_allclose(b_rel["subgoal"], g)
    np.testing.assert_allclose(b_rel["obs"][:, : D + 2], b_abs["obs"][:, : D + 2])
    np.testing.assert_allclose(b_rel["obs"][:, D + 2 :], g - b_abs["obs"][:, D : D + 2], atol=1e-5)
    np.testing.assert_allclose(b_rel["next_obs"][:, D + 2 :], g - b_abs["next_obs"][:, D : D + 2], atol=1e-5)
    np.testing.assert_allclose(b_rel["reward"], b_abs["reward"])
    x = low_level_input(np.ones(D, np.float32), np.array([1.0, 2.0]), np.array([4.0, 6.0]), True)
    assert x.shape == (D + 4,) and x.dtype == np.float32 and x[D:].tolist() == [1.0, 2.0, 3.0, 4.0]


def test_low_level_egocentric_input_hides_the_position() -> None:
    """low.egocentric (R21): xy (obs[:2]) and φ(obs) are zero in both inputs, the rest is the relative input;
    so two states that differ only in where the robot is give the low level the same input."""
    rng = np.random.default_rng(4)
    T, c = 20, 5
    rb = filled_replay(["train"] * 3, T, c, rng, capacity_episodes=4)
    b_rel = rb.sample_low(500, np.random.default_rng(9), relative_goal=True)
    b_ego = rb.sample_low(500, np.random.default_rng(9), relative_goal=True, egocentric=True)
    for key in ("obs", "next_obs"):
        assert (b_ego[key][:, :2] == 0).all() and (b_ego[key][:, D : D + 2] == 0).all()
        np.testing.assert_allclose(b_ego[key][:, 2:D], b_rel[key][:, 2:D])
        np.testing.assert_allclose(b_ego[key][:, D + 2 :], b_rel[key][:, D + 2 :])
    np.testing.assert_allclose(b_ego["reward"], b_rel["reward"])
    obs, phi, g = np.arange(D, dtype=np.float32), np.array([1.0, 2.0]), np.array([4.0, 6.0])
    moved = obs.copy()
    moved[:2] += 5.0
    x = low_level_input(obs, phi, g, True, egocentric=True)
    np.testing.assert_array_equal(x, low_level_input(moved, phi + 7.0, g + 7.0, True, egocentric=True))
    assert x[D + 2 :].tolist() == [3.0, 4.0] and x.shape == (D + 4,)
    with pytest.raises(ConfigError, match="relative_goal"):
        resolve_config(overrides=["low.egocentric=true"], env="lesc/AntMaze-v0")


def test_low_level_relabel_to_a_subgoal_reached_later_in_the_segment() -> None:
    """low.relabel (R18): the relabelled share's subgoal is φ(s_k) of the same episode, k in [t+1, t0+c]
    capped at T; the reward and next input use it; relabel 0 is the plain batch."""
    rng = np.random.default_rng(4)
    T, c = 20, 6  # the last segment (t0 = 18) is cut at T
    rb = filled_replay(["train"] * 3, T, c, rng, capacity_episodes=4)
    plain = rb.sample_low(400, np.random.default_rng(5))
    same = rb.sample_low(400, np.random.default_rng(5), relabel=0.0, c=c)
    for key in plain:
        np.testing.assert_array_equal(plain[key], same[key])
    b = rb.sample_low(2000, np.random.default_rng(6), relabel=1.0, c=c)
    ep_id, t = b["obs"][:, 0], b["obs"][:, 1]
    g = b["subgoal"]  # id_phi: φ(s_k) = (episode, k)
    np.testing.assert_array_equal(g[:, 0], ep_id)
    k, t0 = g[:, 1], (t // c) * c
    assert (k >= t + 1).all() and (k <= np.minimum(t0 + c, T)).all() and k.max() == T
    assert ((k == t + 1) & (t % c == c - 1)).any() and (k > t + 1).any()
    np.testing.assert_allclose(b["reward"], -np.abs(k - (t + 1)), atol=1e-5)
    np.testing.assert_allclose(b["next_obs"][:, D + 2 :], g)
    half = rb.sample_low(4000, np.random.default_rng(7), relabel=0.5, c=c)
    moved = half["subgoal"][:, 0] == half["obs"][:, 0]  # a policy subgoal lies elsewhere (hl_action ≠ 0)
    assert 0.4 < moved.mean() < 0.6


def test_high_level_return_and_mask_hand_checked() -> None:
    rng = np.random.default_rng(3)
    T, c = 10, 4
    rb = EpisodeReplay(2 * T, T, D, A)
    ep = make_episode(0, T, c, rng)
    ep.reward = np.arange(T, dtype=np.float32)
    ep.success = np.zeros(T, bool)
    ep.success[5] = True
    rb.add(ep)
    rb.add(make_episode(1, T, c, rng, kind="pretrain"))
    assert rb.n_high_transitions(c) == 3  # segments at 0, 4, 8 of the one training episode
    b = rb.sample_high(300, c, rng)
    t0 = b["obs"][:, 1].astype(int)
    assert set(t0) == {0, 4, 8} and (b["obs"][:, 0] == 0).all()
    expect = {0: (6.0, 4, 1.0), 4: (22.0, 8, 0.0), 8: (17.0, 10, 1.0)}  # (R, next t, mask)
    for i, s in enumerate(t0):
        R, t_next, m = expect[int(s)]
        assert b["reward"][i] == R and b["next_obs"][i, 1] == t_next and b["mask"][i] == m
        np.testing.assert_array_equal(b["action"][i], ep.hl_action[s])
        np.testing.assert_array_equal(b["obs"][i, D:], ep.goal)
        np.testing.assert_array_equal(b["next_obs"][i, D:], ep.goal)
    f = rb.sample_flat(50, rng)
    np.testing.assert_array_equal(f["reward"], f["obs"][:, 1])  # reward[t] = t in this episode
    assert f["obs"].shape == (50, D + 2) and (f["mask"] == 1).all()
    np.testing.assert_array_equal(f["next_obs"][:, 1], f["obs"][:, 1] + 1)


def test_high_level_hindsight_relabel_hand_checked() -> None:
    """R25: the goal becomes the xy reached at t′ ∈ [t0 + 1, T]; reward and mask are the environment's for it,
    fall penalties kept. Here xy_t = (0, t), so g′ = (0, t′) is hit exactly at the step k with k + 1 = t′."""
    rng = np.random.default_rng(8)
    T, c = 10, 4
    rb = EpisodeReplay(2 * T, T, D, A)
    ep = make_episode(0, T, c, rng)
    ep.reward[6] = -11.0  # a fall penalty at step 6 (no success anywhere for the episode's own goal)
    rb.add(ep)
    b = rb.sample_high(2000, c, np.random.default_rng(9), relabel=1.0, success_radius=0.5)
    t0, t_goal = b["obs"][:, 1].astype(int), b["obs"][:, D + 1].astype(int)
    np.testing.assert_array_equal(b["obs"][:, D], 0.0)
    assert (t_goal >= t0 + 1).all() and (t_goal <= T).all() and t_goal.max() == T
    np.testing.assert_array_equal(b["next_obs"][:, D:], b["obs"][:, D:])
    for i in range(b["reward"].size):
        t1 = min(t0[i] + c, T)
        hit = t0[i] + 1 <= t_goal[i] <= t1
        fall = -10.0 if t0[i] <= 6 < t1 else 0.0
        assert b["reward"][i] == -(t1 - t0[i]) + int(hit) + fall, (t0[i], t_goal[i])
        assert b["mask"][i] == (0.0 if hit else 1.0)
    assert set(np.unique(b["mask"])) == {0.0, 1.0}
    half = rb.sample_high(4000, c, np.random.default_rng(9), relabel=0.5, success_radius=0.5)
    assert 0.4 < (half["obs"][:, D + 1] == 0.0).mean() < 0.6  # the episode's own goal (0, 0) kept; t′ ≥ 1
    # relabel = 0 draws nothing extra: the batch is the one the sampler gave before R25
    same = [rb.sample_high(64, c, np.random.default_rng(11), **kw) for kw in ({}, {"relabel": 0.0})]
    for key in same[0]:
        np.testing.assert_array_equal(same[0][key], same[1][key])


def test_pool_and_triplets() -> None:
    rng = np.random.default_rng(4)
    T, c = 12, 4
    rb = filled_replay(["train"] * 6 + ["pretrain"], T, c, rng, capacity_episodes=5)
    obs, xy, phi = rb.pool_arrays(3)
    assert obs.shape == (3 * (T + 1), D) and xy.shape == phi.shape == (3 * (T + 1), 2)
    np.testing.assert_array_equal(np.unique(obs[:, 0]), [4, 5, 6])
    slot, t = rb.pool_index(3)
    np.testing.assert_array_equal(obs, rb.obs[slot, t])
    np.testing.assert_array_equal(obs[:, 1], t)
    s, t = rb.sample_triplet_indices(500, c, rng)
    assert t.min() == 0 and t.max() == T - c
    o_t, o_1, o_c = rb.triplet_obs(s, t, c)
    np.testing.assert_array_equal(o_c[:, 0], o_t[:, 0])
    np.testing.assert_array_equal(o_c[:, 1] - o_t[:, 1], c)
    np.testing.assert_array_equal(o_1[:, 1] - o_t[:, 1], 1)


def test_state_dict_npz_roundtrip(tmp_path) -> None:
    rng = np.random.default_rng(5)
    T = 8
    rb = filled_replay(["train"] * 4 + ["pretrain", "train"], T, 4, rng, capacity_episodes=4)
    path = tmp_path / "buf.npz"
    rb.save_npz(str(path))
    small = EpisodeReplay(3 * T, T, D, A)
    small.load_npz(str(path))
    assert small.n_episodes == 3 and small.insert_count == 6
    assert [int(small.obs[s, 0, 0]) for s in small.all_slots()] == [3, 4, 5]
    assert [int(small.obs[s, 0, 0]) for s in small.train_slots()] == [3, 5]
    s = small.all_slots()[-1]
    np.testing.assert_array_equal(small.phi[s], rb.phi[rb.all_slots()[-1]])
    assert small.actor[s] == "actor-1" and small.weights_version[s] == 5
    small.add(make_episode(6, T, 4, rng))  # FIFO continues: the oldest (3) goes
    assert [int(small.obs[s, 0, 0]) for s in small.all_slots()] == [4, 5, 6]


def test_low_level_pretrain_share_draws_relabelled_pretraining_states() -> None:
    """low.pretrain_share (R19): that share of the batch comes from pretraining episodes, every one of them
    relabelled to φ(s_k) with k in [t+1, ⌊t/c⌋·c + c] capped at T; 0 leaves the batch as before."""
    rng = np.random.default_rng(8)
    T, c = 20, 6
    rb = filled_replay(["train", "pretrain", "train", "pretrain"], T, c, rng, capacity_episodes=5)
    np.testing.assert_array_equal(rb.sample_low(300, np.random.default_rng(1))["obs"],
                                  rb.sample_low(300, np.random.default_rng(1), pretrain_share=0.0)["obs"])
    b = rb.sample_low(4000, np.random.default_rng(2), relabel=0.0, c=c, pretrain_share=0.25)
    ep_id, t, g = b["obs"][:, 0], b["obs"][:, 1], b["subgoal"]
    pre = np.isin(ep_id, [1, 3])
    assert 0.2 < pre.mean() < 0.3
    np.testing.assert_array_equal(g[pre, 0], ep_id[pre])  # relabelled within its own episode
    k = g[pre, 1]
    assert (k >= t[pre] + 1).all() and (k <= np.minimum(t[pre] // c * c + c, T)).all()
    assert not (g[~pre, 0] == ep_id[~pre]).any()  # training rows keep their policy subgoals (relabel 0)


def test_learners_pass_low_relabel_to_the_replay() -> None:
    """Both low-level learners (serial learner core and the split low learner) sample with ``low.relabel``,
    ``low.pretrain_share`` and ``low.egocentric``."""
    from lesc_core.roles.learner import Learner
    from lesc_core.roles.low_learner import LowLearner
    from lesc_core.wire.transport import InMemoryTransport
    from tests.test_roles import make_cfg

    cfg = make_cfg("low.relabel=0.25", "low.pretrain_share=0.125", "low.relative_goal=true", "low.egocentric=true")
    seen: list[tuple[bool, float, int, float, bool]] = []

    class Sampled(Exception):
        pass

    class Spy(EpisodeReplay):
        def sample_low(self, batch: int, rng: np.random.Generator | None = None, relative_goal: bool = False,
                       relabel: float = 0.0, c: int = 1, pretrain_share: float = 0.0,
                       egocentric: bool = False) -> dict[str, np.ndarray]:
            seen.append((relative_goal, relabel, c, pretrain_share, egocentric))
            raise Sampled

    learner = Learner(cfg, InMemoryTransport(), serial=True)
    try:
        learner.core.components["low"].sample(Spy(10, 5, 3, 2), np.random.default_rng(0))
    except Sampled:
        pass
    low = LowLearner(cfg, InMemoryTransport())
    low.replay = Spy(10, 5, 3, 2)
    low.owed = lambda: 1  # type: ignore[method-assign]
    try:
        low.pump()
    except Sampled:
        pass
    assert seen == [(True, 0.25, cfg.task.c, 0.125, True)] * 2


def test_keep_pretrain_evicts_the_oldest_training_episode_and_survives_a_reload(tmp_path) -> None:
    """R20 (pretrain.keep_episodes): a full buffer replaces its oldest *training* episode, the pool keeps every
    pretraining episode, and after a save / load (with or without the ``slot`` key older buffers hold)
    eviction goes on the same;
    plain FIFO (the default of the class) evicts the pretraining episodes like any other."""
    rng = np.random.default_rng(9)
    T, c = 6, 3
    kinds = ["pretrain", "pretrain"] + ["train"] * 5
    fifo = filled_replay(kinds, T, c, rng, capacity_episodes=4)
    assert [int(fifo.obs[s, 0, 0]) for s in fifo.all_slots()] == [3, 4, 5, 6]
    kept = EpisodeReplay(4 * T, T, D, A, keep_pretrain=True)
    kept.set_phi(id_phi)
    for i, kind in enumerate(kinds):
        kept.add(make_episode(i, T, c, rng, kind=kind))
    assert [int(kept.obs[s, 0, 0]) for s in kept.all_slots()] == [0, 1, 5, 6]
    assert [int(kept.obs[s, 0, 0]) for s in kept.pool_slots(3)] == [0, 1, 6]
    assert [int(kept.obs[s, 0, 0]) for s in kept.pool_slots(1)] == [1]
    path = tmp_path / "kept.npz"
    kept.save_npz(str(path))
    again = EpisodeReplay(4 * T, T, D, A, keep_pretrain=True)
    again.load_npz(str(path))
    assert [int(again.obs[s, 0, 0]) for s in again.all_slots()] == [0, 1, 5, 6]
    again.add(make_episode(7, T, c, rng))
    assert [int(again.obs[s, 0, 0]) for s in again.all_slots()] == [0, 1, 6, 7]
    with np.load(path, allow_pickle=False) as f:  # an older buffer also holds each episode's slot
        saved = {k: f[k] for k in f.files} | {"slot": np.array([2, 3, 0, 1])}
    packed = EpisodeReplay(4 * T, T, D, A, keep_pretrain=True)
    packed.load_state_dict(saved)  # insert_seq 0, 1, 5, 6: they would collide mod 4
    assert [int(packed.obs[s, 0, 0]) for s in packed.all_slots()] == [0, 1, 5, 6]
    packed.add(make_episode(7, T, c, rng))
    assert [int(packed.obs[s, 0, 0]) for s in packed.all_slots()] == [0, 1, 6, 7]


def test_keep_pretrain_pins_the_pool_in_the_learner_and_the_planner() -> None:
    """R20: the learner's pool manifest and the planner's pool mirror both keep the pretraining episodes past
    ``plan.pool_episodes`` training ones; with ``pretrain.keep_episodes=false`` both are plain FIFO."""
    from lesc_core.roles.learner import Learner, encode_pool_episode
    from lesc_core.roles.planner import Planner
    from lesc_core.wire.transport import InMemoryTransport
    from tests.test_roles import make_cfg

    T, rng = 50, np.random.default_rng(3)
    for keep, want in ((True, ["p0", "p1", "t3", "t4"]), (False, ["t1", "t2", "t3", "t4"])):
        cfg = make_cfg("plan.pool_episodes=4", f"pretrain.keep_episodes={str(keep).lower()}")
        learner, planner = Learner(cfg, InMemoryTransport(), serial=True), Planner(cfg, InMemoryTransport())
        names = ["p0", "p1"] + [f"t{i}" for i in range(5)]
        for name in names:
            ep = make_episode(len(learner.core.outbox), T, 5, rng, kind="pretrain" if name[0] == "p" else "train")
            ep.obs, ep.xy = np.zeros((T + 1, 6), np.float32), np.zeros((T + 1, 2), np.float32)
            learner.core._insert(name, ep)
        assert json.loads(learner.pool_manifest()) == want
        assert all(learner.pool_blob(n.encode()) is None for n in names if n not in want)
        for entry in learner.core.outbox:
            assert planner.add_pool_episode(encode_pool_episode(entry))
        assert list(planner.pool) == want
