"""Maze environments: real MuJoCo physics, no mocks (docs/algorithm.md §2)."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lesc_core.envs import (
    ENV_SPECS,
    W_START_CELLS,
    GeodesicField,
    MazeEnv,
    MazeGeometry,
    geometry_of,
    make_maze_env,
)
from lesc_core.envs.view import top_down_view

IDS = list(ENV_SPECS)


def _unwrapped(env: gym.Env) -> MazeEnv:
    u = env.unwrapped
    assert isinstance(u, MazeEnv)
    return u


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_and_spaces(env_id: str) -> None:
    spec = ENV_SPECS[env_id]
    env = gym.make(env_id)
    assert env.spec is not None and env.spec.max_episode_steps == spec.max_episode_steps
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert obs["observation"].shape == (spec.obs_dim,) and obs["observation"].dtype == np.float64
    assert obs["achieved_goal"].dtype == np.float64 and obs["desired_goal"].dtype == np.float64
    assert env.action_space.shape == (spec.act_dim,)
    np.testing.assert_allclose(obs["desired_goal"], spec.goal)
    # fixed start: origin plus reset noise U(-0.1, 0.1)
    assert np.all(np.abs(obs["achieved_goal"]) <= 0.1 + 1e-12)
    np.testing.assert_array_equal(info["xy"], obs["achieved_goal"])
    assert set(info) >= {"is_success", "xy", "fell"}


def test_table_numbers() -> None:
    assert [ENV_SPECS[i].obs_dim for i in IDS] == [6, 29, 29, 29, 29, 104]
    assert [ENV_SPECS[i].max_episode_steps for i in IDS] == [500, 500, 500, 500, 1000, 500]
    u, p, w, f = (
        geometry_of(i) for i in ("lesc/AntMaze-v0", "lesc/AntPush-v0", "lesc/AntMazeW-v0", "lesc/AntFourRooms-v0")
    )
    assert u.bbox == (-2, 10, -2, 10) and u.goal_xy == (0, 8) and u.origin == (1, 1)
    assert p.bbox == (-6, 6, -2, 10) and p.origin == (1, 2) and p.block_cells() == [(2, 2)]
    assert p.cell_center(2, 2) == (0, 4) and p.is_wall((4, 0)) and not p.is_wall((-4, 0))
    assert f.bbox == (-3, 15, -3, 15) and f.goal_xy == (14, 14) and not f.is_wall((6, 2))
    assert w.bbox == (-1, 15, -1, 15) and ENV_SPECS["lesc/AntMazeW-v0"].goal == (2.0, 9.0)
    assert w.is_wall((2, 9.01)) and not w.is_wall((2, 9.0))  # goal on the face of wall cell (6, 2)
    assert len(W_START_CELLS) == 50 and (4, 1) not in W_START_CELLS and (1, 1) in W_START_CELLS
    assert u.cell_of((8.0, 4.0)) == (2, 3) and u.cell_of((2.0, 0.0)) == (1, 1) and u.cell_of((2.01, 0)) == (1, 2)
    probe = np.random.default_rng(0).uniform(-8, 20, (2000, 2))  # the vectorised test agrees, grid edges included
    for g in (u, p, w, f):
        np.testing.assert_array_equal(g.walls(probe), [g.is_wall(q) for q in probe])
        np.testing.assert_array_equal(np.stack(g.cells_of(probe), 1), [g.cell_of(q) for q in probe])


def test_truncation_at_T() -> None:
    env = gym.make("lesc/PointMaze-v0", max_episode_steps=25)
    env.reset(seed=0)
    for t in range(25):
        _, _, term, trunc, _ = env.step(np.zeros(2, dtype=np.float32))
        assert not term
        assert trunc == (t == 24)
    env = gym.make("lesc/AntMaze-v0", max_episode_steps=5, fall_penalty=False)
    env.reset(seed=0)
    truncs = [env.step(env.action_space.sample())[3] for _ in range(5)]
    assert truncs == [False] * 4 + [True]


def test_point_random_rollouts_never_enter_walls() -> None:
    env = gym.make("lesc/PointMaze-v0", random_start=True)
    geom = _unwrapped(env).geometry
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    for ep in range(4):
        env.reset(seed=ep)
        for _ in range(400):
            a = rng.uniform(low, high).astype(np.float32)
            a[0] = np.sign(a[0])  # full-speed moves stress the collision rule
            obs, _, _, _, info = env.step(a)
            assert not geom.is_wall(info["xy"])
            np.testing.assert_array_equal(obs["observation"][:2], info["xy"])


def test_point_kinematics_and_bounds() -> None:
    env = _unwrapped(gym.make("lesc/PointMaze-v0"))
    env.reset(seed=0, options={"xy": (0.0, 0.0)})
    env.data.qpos[2] = 0.0
    obs, *_ = env.step(np.array([5.0, 3.0]))  # clipped per dim to (1, 0.25)
    th = 0.25
    np.testing.assert_allclose(obs["observation"][:3], [np.cos(th), np.sin(th), th])
    np.testing.assert_allclose(obs["observation"][3:], np.array([np.cos(th), np.sin(th), th]) / 0.02)
    env.data.qpos[2] = np.pi  # face -x; wall cell (1, 0) starts at x = -2
    for _ in range(5):
        obs, *_ = env.step(np.array([1.0, 0.0]))
    assert obs["observation"][0] > -2.0


def _push_ant(env: MazeEnv, force: tuple[float, float], steps: int) -> list[np.ndarray]:
    torso = env.model.body("torso").id
    xs = []
    for _ in range(steps):
        env.data.xfrc_applied[torso, :2] = force
        env.step(np.zeros(8))
        xs.append(env.xy)
    return xs


def test_ant_does_not_pass_walls() -> None:
    env = _unwrapped(gym.make("lesc/AntMaze-v0"))
    env.reset(seed=0, options={"xy": (0.0, 0.0)})
    xs = np.array(_push_ant(env, (-25.0, 0.0), 60))  # hard push towards wall cell (1, 0): x < -2
    assert xs[:, 0].min() < -0.8, "the force should drive the ant up to the wall"
    assert xs[:, 0].min() > -2.0
    env.reset(seed=1, options={"xy": (8.0, 0.0)})
    ys = np.array(_push_ant(env, (0.0, -25.0), 60))  # into the outer wall below y = -2
    assert ys[:, 1].min() > -2.0 and ys[:, 1].min() < -0.8


def test_push_block_moves() -> None:
    env = _unwrapped(gym.make("lesc/AntPush-v0"))
    env.reset(seed=0, options={"xy": (-4.0, 4.0)})
    np.testing.assert_allclose(env.block_xy, [[0.0, 4.0]])
    _push_ant(env, (12.0, 0.0), 60)
    bx, by = env.block_xy[0]
    assert bx > 0.5, f"block did not move: {env.block_xy}"
    assert abs(by - 4.0) < 0.5
    assert env.model.geom_solimp[env.model.geom("torso_geom").id][0] == pytest.approx(0.995)
    plain = _unwrapped(gym.make("lesc/AntMaze-v0"))
    assert plain.model.geom_solimp[plain.model.geom("torso_geom").id][0] == pytest.approx(0.8)


@pytest.mark.parametrize("env_id", ["lesc/PointMaze-v0", "lesc/AntMaze-v0"])
def test_success_inside_radius_only(env_id: str) -> None:
    env = gym.make(env_id, terminate_on_success=True, fall_penalty=False)
    act = np.zeros(env.action_space.shape, dtype=np.float32)
    env.reset(seed=0, options={"xy": (2.0, 8.0)})
    _, r, term, _, info = env.step(act)
    assert not info["is_success"] and r == -1.0 and not term
    env.reset(seed=0, options={"xy": (1.0, 8.0)})
    _, r, term, _, info = env.step(act)
    assert info["is_success"] and r == 0.0 and term
    assert np.linalg.norm(info["xy"] - np.array([0.0, 8.0])) < 1.5


def test_fall_penalty() -> None:
    env = _unwrapped(gym.make("lesc/AntMaze-v0"))
    env.reset(seed=0)
    env.data.qpos[2] = 1.5  # torso too high: the penalty applies for this step
    env.data.qvel[:] = 0.0
    _, r, _, _, info = env.step(np.zeros(8))
    assert info["fell"] and r == -11.0
    env = _unwrapped(gym.make("lesc/AntMaze-v0", fall_penalty=False))
    env.reset(seed=0)
    env.data.qpos[2] = 1.5
    _, r, _, _, info = env.step(np.zeros(8))
    assert info["fell"] and r == -1.0


def test_images_view_hand_checked() -> None:
    g = geometry_of("lesc/AntMazeImages-v0")
    v = top_down_view(g, (0.0, 0.0)).reshape(5, 5, 3)
    assert np.all(v[:, :, 1:] == 0)
    expect = np.array(  # rows +y (grid rows 0..3 from r = 1), cols +x (grid cols -1..3)
        [[0, 0, 0, 0, 0], [0, 1, 1, 1, 1], [0, 1, 0, 0, 0], [0, 1, 1, 1, 0], [0, 1, 0, 0, 0]], dtype=float
    )
    np.testing.assert_allclose(v[:, :, 0], expect)
    # one cell east of (4, 4)... robot at (8, 4): wall (2,4) east at pixel (2, 3), wall (2,2) west at (2, 1)
    v = top_down_view(g, (8.0, 4.0)).reshape(5, 5, 3)[:, :, 0]
    assert v[2, 3] == 1.0 and v[2, 1] == 1.0 and v[2, 2] == 0.0
    # half a cell east of the start: mass spreads over two columns
    v = top_down_view(g, (2.0, 0.0)).reshape(5, 5, 3)[:, :, 0]
    np.testing.assert_allclose(v[2], [0.5, 0.5, 0.0, 0.0, 0.5])
    # fractional offsets in both axes: every wall fully inside the view keeps unit total mass
    v = top_down_view(g, (1.3, 2.7)).reshape(5, 5, 3)[:, :, 0]
    assert (v >= 0).all() and v.max() <= 1.0 + 1e-12
    # negative offset (floor-based, not truncation): at x = -1 the west wall [-6, -2] covers 3/4 of pixel
    # (2, 1) = [-7, -3] and 1/4 of pixel (2, 2) = [-3, 1]
    v = top_down_view(g, (-1.0, 0.0)).reshape(5, 5, 3)[:, :, 0]
    np.testing.assert_allclose(v[2], [0.0, 0.75, 0.25, 0.0, 0.0])
    assert top_down_view(g, (100.0, -100.0)).sum() == 0.0  # far outside the grid: empty view
    # blocks in channel 2 at their current position (Push: block one cell +y of the start)
    p = geometry_of("lesc/AntPush-v0")
    vb = top_down_view(p, (0.0, 0.0), blocks=p.centers(p.block_cells())).reshape(5, 5, 3)[:, :, 2]
    assert vb[3, 2] == 1.0 and vb.sum() == 1.0


def test_images_env_zeroes_xy_after_goal() -> None:
    env = gym.make("lesc/AntMazeImages-v0")
    obs, info = env.reset(seed=3)
    for _ in range(3):
        obs, _, _, _, info = env.step(env.action_space.sample())
    o = obs["observation"]
    assert o.shape == (104,) and o[0] == 0.0 and o[1] == 0.0
    assert np.any(obs["achieved_goal"] != 0.0)
    np.testing.assert_array_equal(obs["achieved_goal"], info["xy"])
    g = _unwrapped(env).geometry
    np.testing.assert_allclose(o[29:], top_down_view(g, tuple(info["xy"])))
    np.testing.assert_allclose(
        o[2:29], np.concatenate((_unwrapped(env).data.qpos[2:15], _unwrapped(env).data.qvel[:14]))
    )


@pytest.mark.parametrize("env_id", ["lesc/PointMaze-v0", "lesc/AntPush-v0"])
def test_seeding_reproducible(env_id: str) -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make(env_id, random_start=True)
        env.action_space.seed(seed)
        out = [env.reset(seed=seed)[0]["observation"]]
        out += [env.step(env.action_space.sample())[0]["observation"] for _ in range(5)]
        return np.array(out)

    np.testing.assert_array_equal(rollout(7), rollout(7))
    assert not np.array_equal(rollout(7), rollout(8))
    a = gym.make(env_id, seed=11).reset()[0]["observation"]
    b = gym.make(env_id).reset(seed=11)[0]["observation"]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id", ["lesc/PointMaze-v0", "lesc/AntPush-v0", "lesc/AntFourRooms-v0"])
def test_random_start_margin(env_id: str) -> None:
    env = _unwrapped(gym.make(env_id))
    g = env.geometry
    obstacles = g.centers(g.wall_cells() + g.block_cells())
    x0, x1, y0, y1 = g.bbox
    starts = []
    for k in range(40):
        _, info = env.reset(seed=k, options={"random_start": True})
        starts.append(info["xy"])
    starts = np.array(starts)
    assert np.all((starts[:, 0] >= x0) & (starts[:, 0] <= x1) & (starts[:, 1] >= y0) & (starts[:, 1] <= y1))
    assert g.distance_to_cells(starts, obstacles).min() >= env.start_margin
    assert starts.std(axis=0).min() > 1.0  # spread over the maze
    _, info = env.reset(seed=0, options={"random_start": False})
    assert np.all(np.abs(info["xy"]) <= 0.1)


def test_w_start_cells() -> None:
    env = gym.make("lesc/AntMazeW-v0", start_cells=True)
    g = _unwrapped(env).geometry
    cells = set()
    for k in range(30):
        _, info = env.reset(seed=k)
        cell = g.cell_of(info["xy"])
        assert cell in W_START_CELLS
        assert np.all(np.abs(info["xy"] - np.array(g.cell_center(*cell))) <= 0.1 + 1e-12)
        cells.add(cell)
    assert len(cells) > 10


def test_make_maze_env_new_layout() -> None:
    layout = ["1 1 1 1 1 1", "1 r 0 1 0 1", "1 0 1 0 0 1", "1 0 0 0 g 1", "1 1 1 1 1 1"]
    env = make_maze_env(layout, "point", 3.0, max_episode_steps=7, seed=0)
    u = _unwrapped(env)
    g = MazeGeometry(layout, 3.0)
    walls = g.wall_cells()
    assert (1, 3) in walls and (2, 2) in walls and len(walls) == 20
    wall_geoms = [i for i in range(u.model.ngeom) if (u.model.geom(i).name or "").startswith("wall_")]
    assert len(wall_geoms) == len(walls)
    for (i, j), (x, y) in zip(walls, g.centers(walls), strict=True):
        gid = u.model.geom(f"wall_{i}_{j}").id
        np.testing.assert_allclose(u.model.geom_pos[gid], [x, y, 0.75])
        np.testing.assert_allclose(u.model.geom_size[gid], [1.5, 1.5, 0.75])
        assert u.model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX
    assert u.model.geom("wall_1_3").pos.tolist() == [6.0, 0.0, 0.75]
    obs, _ = env.reset()
    np.testing.assert_allclose(obs["desired_goal"], (9.0, 6.0))  # g cell (3, 4) centre
    steps = 0
    trunc = False
    while not trunc:
        _, _, _, trunc, info = env.step(env.action_space.sample())
        assert not g.is_wall(info["xy"])
        steps += 1
    assert steps == 7
    ant = make_maze_env(layout, "ant", 3.0, max_episode_steps=10, goal=(3.0, 6.0), top_down_view=True)
    obs, _ = ant.reset(seed=0)
    assert obs["observation"].shape == (104,) and obs["desired_goal"].tolist() == [3.0, 6.0]


def test_ant_model_structure() -> None:
    u = _unwrapped(gym.make("lesc/AntPush-v0"))
    m = u.model
    assert m.opt.timestep == 0.02 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and u.frame_skip == 10
    names = [m.joint(k).name for k in range(m.njnt)]
    assert names == ["root"] + [f"{p}_{k}" for k in range(1, 5) for p in ("hip", "ankle")] + [
        "block_0_x",
        "block_0_y",
    ]
    motors = [m.joint(m.actuator_trnid[k, 0]).name for k in range(m.nu)]
    assert motors == ["hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3"]
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-16, 16]] * 8)
    assert m.nq == 17 and m.nv == 16  # robot first (15 / 14), then the block's two slides
    assert m.body("block_0").mass[0] == pytest.approx(0.0002)
    np.testing.assert_allclose(np.rad2deg(m.jnt_range[m.joint("ankle_2").id]), [-70, -30])
    torso = m.geom("torso_geom").id
    assert m.geom_conaffinity[torso] == 0 and m.geom_size[torso][0] == pytest.approx(0.25)


def test_envtools_table_and_plots(tmp_path: Path) -> None:
    from services.envtools import env_table, plot_layouts

    assert env_table().row_count == len(ENV_SPECS)
    paths = plot_layouts(tmp_path)
    assert len(paths) == len(ENV_SPECS) and all(p.exists() and p.stat().st_size > 1000 for p in paths)


def test_geodesic_field_goes_around_walls() -> None:
    """Along the U from its goal: top arm, right arm, bottom arm; never through the wall between the arms."""
    geo = geometry_of("lesc/AntMaze-v0")
    field = GeodesicField(geo, (0.0, 8.0))
    assert field((0.0, 8.0)) == 0.0
    route = np.array([(4.0, 8.0), (8.0, 8.0), (8.0, 4.0), (8.0, 0.0), (4.0, 0.0), (0.0, 0.0)])
    along = field.many(route)
    assert np.all(np.diff(along) > 0) and along[0] == pytest.approx(4.0, abs=0.3)
    assert along[-1] > 16.0  # the start is 8 m from the goal in a straight line
    assert not any(geo.is_wall(p) for p in field.points)
    # every free point is connected (a finite distance), and the grid follows the cell size
    assert np.isfinite(field.dist).all()
    fine = GeodesicField(geometry_of("lesc/AntMazeW-v0"), ENV_SPECS["lesc/AntMazeW-v0"].goal)
    assert np.min(np.abs(np.diff(np.unique(fine.points[:, 0])))) == pytest.approx(2.0 / 16)


def test_geodesic_route_ahead_follows_the_corridor_and_keeps_clearance() -> None:
    """``ahead`` walks the shortest route point by point: from the start it goes along the bottom arm, never
    across the wall to the (nearer to the goal) top arm; with clearance the route stays off the walls."""
    geo = geometry_of("lesc/AntMaze-v0")
    field = GeodesicField(geo, (0.0, 8.0))
    p = field.ahead((0.0, 0.0), 2.0)
    assert field((0.0, 0.0)) - field(p) == pytest.approx(2.0, abs=0.3)
    assert np.linalg.norm(p - (0.0, 0.0)) == pytest.approx(2.0, abs=0.3)
    assert -2.0 < p[1] < 2.0  # still in the bottom arm
    assert np.allclose(field.ahead((0.0, 0.0), 100.0), (0.0, 8.0), atol=0.2)  # the goal once nearer
    # walking the route in 1 m steps reaches the goal through the right arm
    walked, xy = [], np.array([0.0, 0.0])
    for _ in range(40):
        xy = field.ahead(xy, 1.0)
        walked.append(xy)
        if field(xy) < 0.2:
            break
    walked = np.array(walked)
    assert field(walked[-1]) < 0.2 and walked[:, 0].max() > 6.0
    assert not any(geo.is_wall(q) for q in walked)
    clear = GeodesicField(geo, (0.0, 7.0), clearance=1.0)  # the goal is 1 m off the wall there
    assert all(not geo.is_wall(q + d) for q in clear.points for d in ((1.0, 0), (-1.0, 0), (0, 1.0), (0, -1.0)))
    assert clear((0.0, 0.0)) > field((0.0, 0.0)) - 1.0  # the route around the inner corner is no shorter


def test_lesc_envs_never_cuts_an_id_and_speaks_csv_and_json() -> None:
    """In a pipe (rich's 80 columns) every id is printed whole; --format csv|json give the same rows to scripts."""
    import csv
    import io
    import json
    import os
    import subprocess
    import sys

    from services.envtools import env_rows

    ids = [r["id"] for r in env_rows(robotics=True)]
    run = {"capture_output": True, "text": True, "timeout": 120, "check": True,
           "env": {**os.environ, "COLUMNS": "80"}}
    table = subprocess.run([sys.executable, "-m", "services.cli", "envs"], **run).stdout
    assert all(i in table for i in ids), [i for i in ids if i not in table]
    rows = list(csv.DictReader(io.StringIO(subprocess.run(
        [sys.executable, "-m", "services.cli", "envs", "--format", "csv"], **run).stdout)))
    assert [r["id"] for r in rows] == ids
    assert json.loads(subprocess.run([sys.executable, "-m", "services.cli", "envs", "--format", "json"],
                                     **run).stdout) == rows
