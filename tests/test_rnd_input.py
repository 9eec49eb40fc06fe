"""Revision R8: what RND sees (``rnd.input``): the raw observation, the standardised observation (the Ant
tasks' default) or the achieved goal xy — the learner trains it on that input, the planner scores its pool
with it, and a checkpoint whose RND saw another input is resumed with a fresh RND caught up on the buffer
instead of failing (issue 8)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from lesc_core.agent.components import RNDLearner
from lesc_core.agent.nets import RNDNets, Standardize
from lesc_core.agent.replay import Episode, EpisodeReplay
from lesc_core.config import ConfigError, resolve_config
from lesc_core.planning.measures import discounted_novelty
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.roles.planner import Planner
from lesc_core.wire.transport import InMemoryTransport
from tests.test_roles import FAST, make_cfg


def test_ant_tasks_default_to_obs_norm_and_the_point_keeps_the_observation() -> None:
    for env in ("lesc/AntMaze-v0", "lesc/AntPush-v0", "lesc/AntMazeW-v0", "lesc/AntFourRooms-v0",
                "lesc/AntMazeImages-v0"):
        assert resolve_config({}, [], env=env).rnd.input == "obs_norm", env
    assert resolve_config({}, [], env="lesc/PointMaze-v0").rnd.input == "obs"
    assert resolve_config({}, ["rnd.input=obs"], env="lesc/AntMaze-v0").rnd.input == "obs"
    with pytest.raises((ConfigError, ValidationError)):
        resolve_config({}, ["rnd.input=pixels"], env="lesc/AntMaze-v0")
    with pytest.raises(ValueError, match="RND input"):
        RNDNets(5, input="pixels")  # type: ignore[arg-type]


def _replay(rng: np.random.Generator, T: int = 40, D: int = 7, n: int = 6) -> EpisodeReplay:
    """Episodes whose xy walk within [0, 2]² while the other observation terms are noise."""
    rb = EpisodeReplay(10_000, T, D, 2, seed=0)
    for _ in range(n):
        xy = np.cumsum(rng.normal(0, 0.05, (T + 1, 2)), axis=0).clip(0, 2).astype(np.float32)
        obs = np.concatenate([xy, rng.normal(0, 1, (T + 1, D - 2))], axis=1).astype(np.float32)
        rb.add(Episode(obs=obs, xy=xy, action=np.zeros((T, 2), np.float32), reward=-np.ones(T, np.float32),
                       success=np.zeros(T, bool), hl_action=np.zeros((T, 2), np.float32),
                       hl_t0=np.zeros(T, np.int32), hl_source=np.zeros(T, np.uint8), goal=np.zeros(2, np.float32),
                       kind="train"))
    return rb


def test_rnd_on_xy_learns_where_the_states_are() -> None:
    rng = np.random.default_rng(0)
    rb = _replay(rng)
    rnd = RNDLearner(rb.obs_dim, hidden=(64, 64), seed=0, input="xy")
    obs0, xy0 = rb.obs[0], rb.xy[0]
    assert rnd.in_dim == 2 and rnd.features(obs0, xy0) is xy0
    assert rb.sample_states(5, rng, field="xy").shape == (5, 2)
    seen, far = rb.xy[0], rng.uniform(8, 10, (200, 2)).astype(np.float32)
    e0 = rnd.errors(seen).mean()
    for _ in range(400):
        rnd.step(rb, rng)
    assert rnd.errors(seen).mean() < 0.3 * e0
    assert rnd.errors(far).mean() > 3.0 * rnd.errors(seen).mean()  # unvisited places stay novel
    slots = rb.pool_slots(2)
    nov = rnd.episode_novelty(rb, slots, 5, 0.99, normalized=True)
    np.testing.assert_allclose(nov[1], discounted_novelty(rnd.errors(rb.xy[slots[1]]), 5, 0.99, True), rtol=1e-6)


def _pretrained(cfg_extra: tuple[str, ...] = ()) -> tuple[Learner, Planner, Actor, list[dict]]:
    records: list[dict] = []
    cfg = make_cfg(*cfg_extra)
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, metrics=records.append, serial=True)
    planner = Planner(cfg, tx)
    planner.serve()
    actor = Actor(cfg, tx, "actor-0", 0)
    learner.publish_status()
    for _ in range(2):
        actor.run_episode()
        learner.pump()
    assert learner.phase == "train"
    return learner, planner, actor, records


def test_the_planner_scores_its_pool_with_rnd_on_xy() -> None:
    learner, planner, actor, _ = _pretrained(("rnd.input=xy",))
    assert learner.core.rnd.in_dim == 2 and planner.rnd.in_dim == 2
    s = actor.run_episode()
    assert s.sources.get("explore", 0) > 0
    planner.rebuild_caches()
    T1 = learner.cfg.horizon() + 1
    xy = planner.pool_xy[:T1]
    expected = discounted_novelty(planner.rnd.errors(xy), learner.cfg.task.c, learner.cfg.gamma, True)
    np.testing.assert_allclose(planner.pool_novelty[:T1], expected, rtol=1e-5)


def test_resume_with_another_rnd_input_starts_a_fresh_rnd_and_catches_it_up() -> None:
    old, _, _, _ = _pretrained()  # RND on the observation
    tensors, state = old.state_dict()
    records: list[dict] = []
    cfg = resolve_config({}, [*FAST, "rnd.input=xy"], env="lesc/PointMaze-v0", seed=0)
    new = Learner(cfg, InMemoryTransport(), metrics=records.append, serial=True)
    new.replay.load_state_dict(old.replay.state_dict())
    new.load_state_dict(tensors, state, with_buffer=True)
    event = next(r for r in records if r.get("event") == "rnd_reinit")
    assert event["input"] == "xy" and event["catch_up_updates"] == int(cfg.rnd.utd * old.core.env_steps_pretrain) > 0
    assert new.updates["rnd_reinit"] == event["catch_up_updates"] and new.updates["rnd"] == old.updates["rnd"]
    assert new.core.rnd.in_dim == 2
    # every other component came back as saved
    for a, b in zip(old.core.low.actor.parameters(), new.core.low.actor.parameters(), strict=True):
        np.testing.assert_array_equal(a.detach().numpy(), b.detach().numpy())
    # the same input resumes without a re-init
    again: list[dict] = []
    same = Learner(make_cfg(), InMemoryTransport(), metrics=again.append, serial=True)
    same.replay.load_state_dict(old.replay.state_dict())
    same.load_state_dict(tensors, state, with_buffer=True)
    assert not any(r.get("event") == "rnd_reinit" for r in again)


def test_obs_norm_fixes_the_statistics_at_fit_and_ships_them_to_the_planner() -> None:
    learner, planner, actor, records = _pretrained(("rnd.input=obs_norm",))
    assert any(r.get("event") == "rnd_input_fit" for r in records)
    slots = learner.replay.pool_slots(learner.replay.n_episodes)
    obs = learner.replay.obs[slots].reshape(-1, learner.core.D)
    first = learner.core.rnd.target[0]
    assert isinstance(first, Standardize)
    np.testing.assert_allclose(first.mean.numpy(), obs.mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(learner.core.rnd.predictor[0].std.numpy(), np.maximum(obs.std(0), 1e-6), rtol=1e-4)
    actor.run_episode()
    learner.pump()
    bundle = learner.pack_bundle("planner")
    assert bundle is not None
    planner.tx.publish("weights/planner", bundle)
    planner.catch_up()
    planner.refresh()
    # the planner's RND (statistics included) came with the bundle: both compute the same errors
    np.testing.assert_allclose(planner.rnd.errors(obs[:50]), learner.core.rnd.errors(obs[:50]), rtol=1e-5)
    assert planner.rnd.target[0].std.numpy().min() > 0 and not np.allclose(planner.rnd.target[0].std.numpy(), 1.0)


def test_cell_density_counts_the_points_in_each_square() -> None:
    """lesc_lab/rnd_input.py's visitation density: how many points share each point's xy cell."""
    from lesc_lab.rnd_input import cell_density

    xy = np.array([[0.1, 0.1], [0.4, 0.2], [0.6, 0.1], [-0.1, 0.1], [0.2, 0.3]])
    assert cell_density(xy, 0.5).tolist() == [3, 3, 1, 1, 3]
