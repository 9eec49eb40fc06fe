"""Minari export (issue 11): a real actor's MCAP recording becomes a local Minari dataset that
``minari.load_dataset`` reads back with the same episodes, steps and arrays, and whose env spec rebuilds
the maze: our own ``lesc/PointMaze-v0``, and an adapted gymnasium-robotics id (``PointMaze_UMaze-v3``), whose
spec must be the adapter's ``lesc/<id>``, not gymnasium-robotics' raw env."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import minari
import numpy as np
import pytest

from lesc_core.config import RunConfig
from lesc_core.envs import env_spec, make_env
from lesc_core.roles.actor import Actor
from lesc_core.wire.transport import InMemoryTransport
from services.recording.minari_export import export_minari
from services.recording.observer import McapObserver
from services.recording.replaytools import RecordedEpisode, load_episodes
from tests.test_roles import make_cfg


def _record(run_dir: Path, cfg: RunConfig, episodes: int = 3) -> list[Path]:
    """``episodes`` real actor episodes recorded by the actor's own MCAP observer; the finished files."""
    observer = McapObserver(run_dir, cfg, "actor", "0", "b00t")
    actor = Actor(cfg, InMemoryTransport(), "actor-0", 0, boot="b00t", observer=observer)
    for _ in range(episodes):
        actor.run_episode()
    observer.close()
    actor.close()
    files = sorted((run_dir / "recordings").rglob("*.mcap"))
    assert files
    return files


def _assert_same_episodes(episodes: list[RecordedEpisode], ds: Any) -> None:
    """The dataset's episodes are the recorded ones, array for array."""
    for ep, got in zip(episodes, ds.iterate_episodes(), strict=True):
        steps = [ep.steps[t] for t in range(ep.length)]
        assert ep.final is not None
        np.testing.assert_array_equal(got.observations["observation"][:-1], np.asarray([s["obs"] for s in steps]))
        np.testing.assert_array_equal(got.observations["observation"][-1], np.asarray(ep.final["obs"]))
        np.testing.assert_array_equal(got.observations["achieved_goal"][:-1], np.asarray([s["xy"] for s in steps]))
        np.testing.assert_array_equal(got.observations["achieved_goal"][-1], np.asarray(ep.final["xy"]))
        np.testing.assert_array_equal(got.observations["desired_goal"],
                                      np.repeat(np.asarray([steps[0]["goal"]]), ep.length + 1, axis=0))
        np.testing.assert_array_equal(got.actions, np.asarray([s["action"] for s in steps], np.float32))
        np.testing.assert_array_equal(got.rewards, np.asarray([s["reward"] for s in steps]))
        assert not got.terminations.any() and got.truncations[-1] and not got.truncations[:-1].any()
        np.testing.assert_array_equal(got.infos["xy"][:-1], np.asarray([s["xy"] for s in steps]))
        np.testing.assert_array_equal(got.infos["success"][:-1], np.asarray([bool(s["success"]) for s in steps]))
        assert got.infos["subgoal"].shape == (ep.length + 1, 2)


def test_export_round_trip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    files = _record(tmp_path / "run", make_cfg())
    out = export_minari(files, "lesc/pointmaze-test-v0")
    episodes, _meta = load_episodes(files)
    assert out["episodes"] == len(episodes) == 3 and out["steps"] == sum(ep.length for ep in episodes)
    ds = minari.load_dataset("lesc/pointmaze-test-v0")
    assert ds.total_episodes == 3 and ds.total_steps == out["steps"]
    assert ds.spec.env_spec is not None and ds.spec.env_spec.id == "lesc/PointMaze-v0"  # our ids: unchanged
    _assert_same_episodes(episodes, ds)
    env = ds.recover_environment()
    obs, _ = env.reset(seed=0)
    assert obs["observation"].shape == (6,)
    env.close()


def test_export_round_trip_adapted_gymnasium_robotics_maze(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``PointMaze_UMaze-v3`` runs through the adapter (``lesc/PointMaze_UMaze-v3``): the dataset's env spec
    must rebuild that env (lesc obs, −1/0 reward, fixed exact goal), not gymnasium-robotics' raw one of the
    bare id (0/1 reward, noisy goal), and replaying a recorded episode in the recovered env gives the
    recorded observations and rewards back."""
    pytest.importorskip("gymnasium_robotics")
    from lesc_core.envs import RoboticsMazeEnv

    env_id = "PointMaze_UMaze-v3"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    cfg = make_cfg(env=env_id)
    files = _record(tmp_path / "run", cfg)
    episodes, meta = load_episodes(files)
    assert meta["env_id"] == env_id and len(episodes) == 3
    out = export_minari(files, "lesc/gr-pointmaze-umaze-test-v0")
    assert out["env_id"] == env_id and out["episodes"] == 3
    assert out["steps"] == sum(ep.length for ep in episodes) == 3 * cfg.horizon()
    ds = minari.load_dataset("lesc/gr-pointmaze-umaze-test-v0")
    assert ds.total_episodes == 3 and ds.total_steps == out["steps"]
    _assert_same_episodes(episodes, ds)
    spec = env_spec(env_id)
    assert ds.spec.env_spec is not None
    assert ds.spec.env_spec.id == f"lesc/{env_id}"
    assert ds.spec.env_spec.entry_point == "lesc_core.envs.robotics:RoboticsMazeEnv"
    assert ds.spec.env_spec.kwargs["env_id"] == env_id

    env = ds.recover_environment()
    ref = make_env(env_id)  # what the actor ran
    try:
        assert isinstance(env.unwrapped, RoboticsMazeEnv)
        assert env.observation_space == ref.observation_space == ds.spec.observation_space
        assert env.action_space == ref.action_space == ds.spec.action_space
        assert env.observation_space["observation"].shape == (spec.obs_dim,) == (4,)
        obs, _ = env.reset(seed=0)
        ref_obs, _ = ref.reset(seed=0)
        assert list(obs) == list(ref_obs)
        for key in obs:
            np.testing.assert_array_equal(obs[key], ref_obs[key])
        # the adapter's layout: x, y, vx, vy with xy = achieved_goal; the exact D4RL goal cell centre
        np.testing.assert_array_equal(obs["observation"][:2], obs["achieved_goal"])
        np.testing.assert_array_equal(obs["desired_goal"], np.asarray(spec.goal))
        # replay the first recorded episode from its recorded start: same observations (the actor records
        # float32), same −1/0 rewards
        got = next(iter(ds.iterate_episodes()))
        obs, _ = env.reset(seed=0, options={"xy": got.observations["achieved_goal"][0],
                                            "goal": got.observations["desired_goal"][0]})
        np.testing.assert_array_equal(obs["observation"], got.observations["observation"][0])
        rewards = []
        for t, action in enumerate(got.actions):
            obs, reward, _term, _trunc, _info = env.step(action)
            rewards.append(reward)
            np.testing.assert_allclose(obs["observation"], got.observations["observation"][t + 1], rtol=0, atol=1e-5)
        np.testing.assert_array_equal(rewards, got.rewards)
        assert set(rewards) <= {-1.0, 0.0}
    finally:
        env.close()
        ref.close()
