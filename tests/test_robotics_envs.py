"""The adapted gymnasium-robotics mazes (issue 11, part 4): real gymnasium-robotics envs on real MuJoCo.

The adapter's contract (obs layout, xy, sparse reward, success by distance, fixed task, seeded resets),
its specs against gymnasium-robotics' own maps and registry, config / CLI acceptance, and a short serial
training on PointMaze_UMaze-v3 and AntMaze_UMaze-v5.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("gymnasium_robotics")

from lesc_core.config import ROBOTICS_IDS, ConfigError, resolve_config
from lesc_core.envs import ROBOTICS_SPECS, RoboticsMazeEnv, env_spec, geometry_of, make_env
from lesc_core.envs.robotics import import_gymnasium_robotics
from services.run.runio import find_checkpoint, read_metrics, read_run_config
from tests.test_trainer import FAST, T

U_IDS = ["PointMaze_UMaze-v3", "AntMaze_UMaze-v5"]


def _raw(env: gym.Env) -> RoboticsMazeEnv:
    u = env.unwrapped
    assert isinstance(u, RoboticsMazeEnv)
    return u


def test_specs_match_gymnasium_robotics() -> None:
    from gymnasium_robotics.envs.maze import maps

    import_gymnasium_robotics("PointMaze_UMaze-v3")
    grid = {"UMaze": maps.U_MAZE, "Medium": maps.MEDIUM_MAZE, "Large": maps.LARGE_MAZE}
    assert set(ROBOTICS_SPECS) == set(ROBOTICS_IDS)
    for gid, spec in ROBOTICS_SPECS.items():
        name = gid.split("_", 1)[1].split("-")[0]
        assert [[int(c) for c in row] for row in spec.maze_rows] == grid[name]
        assert spec.max_episode_steps == gym.spec(gid).max_episode_steps  # 300/600/800, 700/1000/1000
        raw = gym.make(gid).unwrapped  # gymnasium-robotics' own env: its scale and cell centres
        assert spec.cell_size == raw.maze.maze_size_scaling
        assert spec.maze_height == raw.maze.maze_height  # walls maze_height·s tall (0.4 Point, 0.5 Ant)
        np.testing.assert_allclose(spec.goal, raw.maze.cell_rowcol_to_xy(np.array(spec.goal_cell)))
        np.testing.assert_allclose(spec.start, raw.maze.cell_rowcol_to_xy(np.array(spec.reset_cell)))
        geom = geometry_of(gid)
        assert geom.start_xy == spec.start and geom.goal_xy == spec.goal
        assert geom.wall_height == spec.maze_height * spec.cell_size
        walls = {raw.model.geom(k).name: raw.model.geom_pos[k][:2] for k in range(raw.model.ngeom)
                 if raw.model.geom(k).name.startswith("block_")}
        assert len(walls) == len(geom.wall_cells())
        for (i, j), xy in zip(geom.wall_cells(), geom.centers(geom.wall_cells()), strict=True):
            np.testing.assert_allclose(walls[f"block_{geom.n_rows - 1 - i}_{j}"], xy)  # gr rows are upside down
            assert geom.is_wall(xy)
        assert not geom.is_wall(spec.start) and not geom.is_wall(spec.goal)
        raw.close()
    assert env_spec("lesc/AntMaze_UMaze-v5") is env_spec("AntMaze_UMaze-v5")
    with pytest.raises(KeyError, match="PointMaze_UMaze-v3"):
        env_spec("PointMaze_Nope-v3")


@pytest.mark.parametrize("env_id", U_IDS)
def test_adapter_contract(env_id: str) -> None:
    spec = env_spec(env_id)
    env = make_env(env_id, seed=3)
    u = _raw(env)
    obs, info = env.reset()
    o = obs["observation"]
    assert o.shape == (spec.obs_dim,) == ((4,) if spec.robot == "point" else (29,)) and o.dtype == np.float64
    assert env.action_space.shape == (spec.act_dim,)
    qpos, qvel = u.data.qpos, u.data.qvel
    np.testing.assert_array_equal(o, np.concatenate((qpos, qvel)))  # xy first, then the rest of qpos, qvel
    np.testing.assert_array_equal(o[:2], info["xy"])
    np.testing.assert_array_equal(obs["achieved_goal"], qpos[:2])
    np.testing.assert_array_equal(obs["desired_goal"], spec.goal)  # exact: no goal noise
    np.testing.assert_array_equal(u.inner.goal, spec.goal)  # gymnasium-robotics' own goal agrees
    s = spec.cell_size
    assert np.all(np.abs(info["xy"] - spec.start) <= 0.25 * s)  # start cell + its ±0.25·s noise

    rewards, steps = set(), 0
    trunc = term = False
    while not (term or trunc):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        np.testing.assert_array_equal(obs["observation"][:2], u.data.qpos[:2])
        np.testing.assert_array_equal(info["xy"], u.xy)
        assert info["is_success"] == (np.linalg.norm(info["xy"] - spec.goal) <= spec.success_radius)
        rewards.add(r - (-10.0 if info["fell"] else 0.0))
        steps += 1
    assert steps == spec.max_episode_steps and trunc and not term and rewards == {-1.0}

    # success by distance, ≤ 0.45 as gymnasium-robotics' info["success"]; terminate only when asked
    g = np.array(spec.goal)
    for dx, success in ((0.4, True), (0.5, False)):
        obs, info = env.reset(options={"xy": g + [dx, 0.0]})
        assert info["is_success"] is success
        obs, r, term, trunc, info = env.step(np.zeros(spec.act_dim, np.float32))
        assert info["is_success"] is success and r == (0.0 if success else -1.0) and not term
    ev = make_env(env_id, terminate_on_success=True, seed=0)
    ev.reset(options={"xy": g})
    _, r, term, _, info = ev.step(np.zeros(spec.act_dim, np.float32))
    assert term and r == 0.0 and info["is_success"]
    np.testing.assert_array_equal(_raw(ev).compute_reward(np.stack([g, g + 1.0]), g), [0.0, -1.0])
    ev.close()
    env.close()


@pytest.mark.parametrize("env_id", U_IDS)
def test_reset_streams_continue_in_a_new_env(env_id: str) -> None:
    """What a serial resume needs (`Actor.rng_state`): the adapter's stream and gymnasium-robotics' own two,
    loaded into a fresh env, give the resets the first env would have made next."""
    first = make_env(env_id)
    first.reset(seed=3, options={"random_start": True})
    saved = first.unwrapped.np_random.bit_generator.state, first.unwrapped.inner_rng_state()
    fresh = make_env(env_id)
    fresh.unwrapped.np_random.bit_generator.state = saved[0]
    fresh.unwrapped.load_inner_rng_state(json.loads(json.dumps(saved[1])))  # as written to state.json
    for random_start in (True, False, True):
        a, b = (e.reset(options={"random_start": random_start})[0]["observation"] for e in (first, fresh))
        np.testing.assert_array_equal(a, b)
    first.close()
    fresh.close()


@pytest.mark.parametrize("env_id", U_IDS)
def test_reset_is_seeded(env_id: str) -> None:
    def rollout(seed: int, random_start: bool = False) -> list[np.ndarray]:
        env = make_env(env_id)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed, options={"random_start": random_start})
        out = [obs["observation"]]
        for _ in range(20):
            out.append(env.step(env.action_space.sample())[0]["observation"])
        env.reset()
        out.append(env.reset()[0]["observation"])  # the seeded stream goes on without a new seed
        env.close()
        return out

    a, b, c = rollout(5), rollout(5), rollout(6)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])
    np.testing.assert_array_equal(rollout(5, True)[0], rollout(5, True)[0])

    env = make_env(env_id, seed=0)
    geom = geometry_of(env_id)
    starts = {geom.cell_of(env.reset(options={"random_start": True})[1]["xy"]) for _ in range(60)}
    assert len(starts) > 3 and not any(geom.is_wall_cell(*c) for c in starts)  # free cells of the whole maze
    env.close()


def test_ant_fall_penalty() -> None:
    env = make_env("AntMaze_UMaze-v5", seed=0)
    u = _raw(env)
    env.reset()
    u.data.qpos[2] = 2.0  # torso lifted out of gymnasium's healthy range [0.2, 1.0]
    _, r, _, _, info = env.step(np.zeros(8, np.float32))
    assert info["fell"] and r == -11.0
    quiet = make_env("AntMaze_UMaze-v5", seed=0, fall_penalty=False)
    quiet.reset()
    _raw(quiet).data.qpos[2] = 2.0
    assert quiet.step(np.zeros(8, np.float32))[1] == -1.0
    env.close()
    quiet.close()


def test_config_and_missing_library(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = resolve_config({}, [], env="PointMaze_UMaze-v3")
    assert (cfg.task.c, cfg.task.n_cov, cfg.max_env_steps, cfg.horizon()) == (20, 20, 1_000_000, 300)
    ant = resolve_config({}, ["env_kwargs.success_radius=1.5"], env="AntMaze_UMaze-v5")
    assert (ant.task.n_cov, ant.value.delta, ant.plan.tau, ant.horizon()) == (100, 3.0, 98.1, 700)  # derived
    assert make_env(ant.env, **ant.env_kwargs).unwrapped.success_radius == 1.5
    with pytest.raises(ConfigError, match="AntMaze_UMaze-v5"):
        resolve_config({}, [], env="AntMaze_Nope-v5")

    import lesc_core.envs.robotics as robotics

    monkeypatch.setattr(robotics, "robotics_installed", lambda: False)
    with pytest.raises(ConfigError, match=r"pip install 'gymnasium-robotics==1\.4\.2'"):
        resolve_config({}, [], env="PointMaze_UMaze-v3")
    monkeypatch.setitem(sys.modules, "gymnasium_robotics", None)  # import fails as if not installed
    with pytest.raises(ModuleNotFoundError, match="gymnasium-robotics==1.4.2"):
        make_env("PointMaze_UMaze-v3")


def test_lesc_envs_lists_adapted_ids(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from services.cli import app
    from services.envtools import env_table

    assert env_table(robotics=True).row_count == 6 + len(ROBOTICS_SPECS) and env_table().row_count == 6
    result = CliRunner().invoke(app, ["envs", "--plot", str(tmp_path)], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    for gid in ROBOTICS_SPECS:
        assert gid in result.output
        assert (tmp_path / f"{gid}.png").stat().st_size > 1000


@pytest.mark.parametrize("env_id", U_IDS)
def test_short_serial_training(tmp_path: Path, env_id: str) -> None:
    from typer.testing import CliRunner

    from services.cli import app

    args = ["train", "--serial", "--env", env_id, "--max-env-steps", "300", "--seed", "0",
            "--run-dir", str(tmp_path), "--no-progress"]
    for item in FAST:  # T = 50, two pretrain episodes, tiny nets
        args += ["--set", item]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    cfg = read_run_config(tmp_path)
    assert cfg.env == env_id and cfg.horizon() == T
    records = read_metrics(tmp_path / "metrics.jsonl")
    actor = [r for r in records if r["role"] == "actor"]
    assert [r["env_steps"] for r in actor] == [50, 100, 150, 200, 250, 300]
    assert [r["kind"] for r in actor] == ["pretrain"] * 2 + ["train"] * 4
    assert all(-11.0 * T <= r["return"] <= 0.0 for r in actor)  # −1 a step unless at the goal (−10 more if fallen)
    evals = [r for r in records if r["role"] == "evaluator"]
    assert evals and all(0.0 <= r["eval_success_rate"] <= 1.0 for r in evals)
    assert any(r.get("event") == "done" for r in records)
    assert find_checkpoint(tmp_path).name == "ckpt-000000300"
