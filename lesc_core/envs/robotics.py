"""gymnasium-robotics mazes behind the lesc maze contract (issue 11, part 4).

``PointMaze_{UMaze,Medium,Large}-v3`` and ``AntMaze_{UMaze,Medium,Large}-v5`` are built by
gymnasium-robotics itself (``gymnasium.make(<its id>)``, its physics, its maze, its frame) and wrapped so they
look like the ``lesc/*-v0`` mazes to the actor, learner, planner and evaluator:

- one fixed task per id, D4RL's: start cell (1, 1) and goal cell (3, 1) / (6, 6) / (7, 9) (U / Medium /
  Large); the goal is the exact cell centre (gymnasium-robotics' ±0.25·s goal noise is overridden), the start
  keeps its ±0.25·s noise; ``random_start`` (the pretrain episodes) starts at a uniformly drawn free cell;
- ``obs["observation"]`` is xy first, qpos ⊕ qvel: the Point's own 4-D observation (x, y, vx, vy), the
  Ant's ``achieved_goal`` ⊕ its 27-D observation (contact forces off) = 29-D, the same layout as our Ant;
- reward −1 per step, 0 when ‖xy − g‖ ≤ r_succ after the step (gymnasium-robotics' sparse reward − 1),
  plus −10 while gymnasium's Ant is unhealthy, torso z ∉ [0.2, 1.0] (``fall_penalty``; our Ant's range,
  [0.3, 1.0], would flag this Ant's ordinary crouch at z ≈ 0.27); r_succ defaults to gymnasium-robotics' own
  0.45, so success means what its ``info["success"]`` means;
- coordinates stay gymnasium-robotics' (map centred on the origin, row 0 at the top); training episodes
  are truncated at the id's registered T, ``terminate_on_success=True`` ends evaluation episodes.

Import ``lesc_core.envs`` and use ``make_env("PointMaze_UMaze-v3")`` (registered as ``lesc/PointMaze_UMaze-v3``);
the specs and geometries here need no gymnasium-robotics, building an env does (``GR_REQUIREMENT``).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from .layouts import MazeEnvSpec
from .maze import MazeGeometry

Obs = dict[str, np.ndarray]
GR_REQUIREMENT = "gymnasium-robotics==1.4.2"
GR_SUCCESS_RADIUS = 0.45  # gymnasium-robotics' success / sparse-reward distance (both robots)

# gymnasium_robotics.envs.maze.maps, printed as there (row 0 = top = largest y); D4RL's start / goal cells
_MAPS: dict[str, tuple[tuple[str, ...], tuple[int, int], tuple[int, int]]] = {
    "UMaze": (("11111", "10001", "11101", "10001", "11111"), (1, 1), (3, 1)),
    "Medium": (("11111111", "10011001", "10010001", "11000111", "10010001", "10100101", "10001001",
                "11111111"), (1, 1), (6, 6)),
    "Large": (("111111111111", "100001000001", "101101010101", "100000010001", "101111011101",
               "100101000001", "110101010111", "100100010001", "111111111111"), (1, 1), (7, 9)),
}
_ROBOTS = {"PointMaze": ("point", "v3", 1.0, 1, 4, 0.4), "AntMaze": ("ant", "v5", 4.0, 5, 29, 0.5)}
"""family → (robot, version, cell size, frame_skip, obs dim, gymnasium-robotics' maze_height)."""
_T = {("PointMaze", "UMaze"): 300, ("PointMaze", "Medium"): 600, ("PointMaze", "Large"): 800,
      ("AntMaze", "UMaze"): 700, ("AntMaze", "Medium"): 1000, ("AntMaze", "Large"): 1000}
"""gymnasium-robotics' registered max_episode_steps."""


@dataclass(frozen=True)
class RoboticsMazeSpec(MazeEnvSpec):
    """A :class:`MazeEnvSpec` for a gymnasium-robotics id (``id`` is that id, e.g. ``"PointMaze_UMaze-v3"``).

    Attributes (beyond the base):
        maze_rows: gymnasium-robotics' map as printed there ("1" wall, "0" free; row 0 = largest y).
        reset_cell: fixed start cell (i, j) in that map.
        goal_cell: fixed goal cell (i, j).
        point_obs: obs dim (4 Point, 29 Ant).
        skip: MuJoCo steps per env step (Point 1, Ant 5).
        maze_height: gymnasium-robotics' ``maze_height`` (Point 0.4, Ant 0.5): walls are maze_height·s tall.
    """

    maze_rows: tuple[str, ...] = ()
    reset_cell: tuple[int, int] = (1, 1)
    goal_cell: tuple[int, int] = (1, 1)
    point_obs: int = 0
    skip: int = 1
    maze_height: float = 0.5

    @property
    def gym_id(self) -> str:
        """The adapter's gymnasium id, ``lesc/<id>`` (the bare id is gymnasium-robotics' raw env)."""
        return f"lesc/{self.id}"

    @property
    def grid(self) -> list[str]:
        """lesc layout rows (tokens ``1 0 r g``) in lesc's row order: gymnasium-robotics' map upside down,
        so row k lies at y = k·s − (n_rows − 1)·s/2, as :class:`RoboticsGeometry` places it."""
        rows = [list(r) for r in self.maze_rows]
        rows[self.reset_cell[0]][self.reset_cell[1]] = "r"
        rows[self.goal_cell[0]][self.goal_cell[1]] = "g"
        return [" ".join(r) for r in reversed(rows)]

    @property
    def obs_dim(self) -> int:
        return self.point_obs

    @property
    def frame_skip(self) -> int:
        return self.skip

    def maze_map(self) -> list[list[int | str]]:
        """gymnasium-robotics' ``maze_map`` with one ``"r"`` and one ``"g"`` cell (a single-goal task)."""
        out: list[list[int | str]] = [[int(c) for c in row] for row in self.maze_rows]
        out[self.reset_cell[0]][self.reset_cell[1]] = "r"
        out[self.goal_cell[0]][self.goal_cell[1]] = "g"
        return out

    def env_kwargs(self) -> dict[str, Any]:
        return {"env_id": self.id}


def _cell_xy(rows: Sequence[str], cell: tuple[int, int], s: float) -> tuple[float, float]:
    """gymnasium-robotics' ``Maze.cell_rowcol_to_xy``."""
    return ((cell[1] + 0.5) * s - len(rows[0]) * s / 2, len(rows) * s / 2 - (cell[0] + 0.5) * s)


def _make_specs() -> dict[str, RoboticsMazeSpec]:
    out: dict[str, RoboticsMazeSpec] = {}
    for family, (robot, version, s, skip, obs_dim, height) in _ROBOTS.items():
        for name, (rows, start, goal) in _MAPS.items():
            gid = f"{family}_{name}-{version}"
            out[gid] = RoboticsMazeSpec(
                gid, f"gr-{name}", robot, s, _T[(family, name)], _cell_xy(rows, goal, s), GR_SUCCESS_RADIUS,
                start=_cell_xy(rows, start, s), maze_rows=rows, reset_cell=start, goal_cell=goal,
                point_obs=obs_dim, skip=skip, maze_height=height)
    return out


#: gymnasium-robotics id -> spec, Point ids first.
ROBOTICS_SPECS: dict[str, RoboticsMazeSpec] = _make_specs()


class RoboticsGeometry(MazeGeometry):
    """:class:`MazeGeometry` in gymnasium-robotics' frame: the map centred on the origin (not on the start),
    walls ``wall_height`` tall (gymnasium-robotics' maze_height·s; default s/2)."""

    def __init__(self, layout: Sequence[str], cell_size: float, wall_height: float | None = None) -> None:
        super().__init__(layout, cell_size)
        self._xr = (self.n_cols - 1) * self.cell_size / 2
        self._yr = (self.n_rows - 1) * self.cell_size / 2
        self._wall_height = self.cell_size / 2 if wall_height is None else float(wall_height)

    @property
    def wall_height(self) -> float:
        return self._wall_height

    def cell_of(self, xy: Sequence[float] | np.ndarray) -> tuple[int, int]:
        s = self.cell_size
        return (math.ceil((float(xy[1]) + self._yr) / s - 0.5), math.ceil((float(xy[0]) + self._xr) / s - 0.5))

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        s = self.cell_size
        x0, y0 = s / 2 - self._xr, s / 2 - self._yr
        return (x0, x0 + (self.n_cols - 2) * s, y0, y0 + (self.n_rows - 2) * s)


def robotics_geometry(env_id: str) -> RoboticsGeometry:
    """The geometry of an adapted id, without gymnasium-robotics."""
    spec = ROBOTICS_SPECS[env_id]
    return RoboticsGeometry(spec.grid, spec.cell_size, spec.maze_height * spec.cell_size)


def missing_message(env_id: str) -> str:
    """What to tell a person whose environment lacks gymnasium-robotics."""
    return f"env {env_id!r} is a gymnasium-robotics maze; install it: pip install '{GR_REQUIREMENT}'"


def robotics_installed() -> bool:
    """Whether ``gymnasium_robotics`` can be imported here (without importing it)."""
    return importlib.util.find_spec("gymnasium_robotics") is not None


def import_gymnasium_robotics(env_id: str) -> ModuleType:
    """Import gymnasium-robotics (its ids register on import), hiding its Adroit-only import notice."""
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            import gymnasium_robotics
    except ImportError as exc:
        raise ModuleNotFoundError(f"{missing_message(env_id)} ({exc})") from exc
    return gymnasium_robotics


class RoboticsMazeEnv(gym.Env[Obs, np.ndarray]):
    """A gymnasium-robotics maze with lesc's observation, reward and success (module docstring).

    Args:
        env_id: a key of :data:`ROBOTICS_SPECS`.
        success_radius: r_succ (success when ‖xy − g‖ ≤ r_succ).
        terminate_on_success: ``terminated=True`` on success (evaluation).
        fall_penalty: the Ant's −10 per step while gymnasium's Ant is unhealthy (torso z ∉ [0.2, 1.0]).
        random_start: start at a uniformly drawn free cell (plus gymnasium-robotics' reset noise).
        seed: seed used by the first ``reset()`` that is not given one (also seeds ``action_space``).
        render_mode: None or ``"rgb_array"`` (gymnasium-robotics' renderer).
        **gr_kwargs: passed to gymnasium-robotics' env (e.g. ``position_noise_range``); the Ant's contact
            forces stay out of the observation.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, env_id: str, success_radius: float = GR_SUCCESS_RADIUS, terminate_on_success: bool = False,
                 fall_penalty: bool = True, random_start: bool = False, seed: int | None = None,
                 render_mode: str | None = None, **gr_kwargs: Any) -> None:
        self.maze_spec = ROBOTICS_SPECS[env_id]
        import_gymnasium_robotics(env_id)
        self.is_ant = self.maze_spec.robot == "ant"
        kw: dict[str, Any] = {"maze_map": self.maze_spec.maze_map(), "continuing_task": True,
                              "reset_target": False, "render_mode": render_mode, **gr_kwargs}
        if self.is_ant:
            kw["include_cfrc_ext_in_observation"] = False  # qpos[2:] ⊕ qvel: the 29-D layout of our Ant
        self.inner: Any = gym.make(env_id, disable_env_checker=True, **kw).unwrapped
        self.geometry = robotics_geometry(env_id)
        self._default_goal = np.array(self.maze_spec.goal, dtype=np.float64)
        self._goal = self._default_goal.copy()
        self.success_radius = float(success_radius)
        self._r2 = self.success_radius**2
        self.terminate_on_success = bool(terminate_on_success)
        self.fall_penalty = bool(fall_penalty)
        self.random_start = bool(random_start)
        rows = self.maze_spec.maze_rows
        self.free_cells = [(i, j) for i, row in enumerate(rows) for j, c in enumerate(row) if c == "0"]
        box = lambda n: spaces.Box(-np.inf, np.inf, (n,), np.float64)  # noqa: E731
        self.observation_space = spaces.Dict(
            {"observation": box(self.maze_spec.obs_dim), "achieved_goal": box(2), "desired_goal": box(2)})
        self.action_space = self.inner.action_space
        self._pending_seed = seed
        if seed is not None:
            self.action_space.seed(seed)
        self.render_mode = render_mode

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, dict]:
        """Start an episode. Options: ``random_start`` (bool, per-episode override), ``xy`` (exact start xy,
        no noise), ``goal`` (goal xy for this episode)."""
        if seed is None and self._pending_seed is not None:
            seed = self._pending_seed
        self._pending_seed = None
        super().reset(seed=seed)
        opts = options or {}
        cell = self.maze_spec.reset_cell
        if opts.get("random_start", self.random_start):
            cell = self.free_cells[int(self.np_random.integers(len(self.free_cells)))]
        o, _ = self.inner.reset(seed=seed, options={"reset_cell": np.array(cell),
                                                    "goal_cell": np.array(self.maze_spec.goal_cell)})
        goal = opts.get("goal")
        self._goal = self._default_goal.copy() if goal is None else np.array(goal, dtype=np.float64).reshape(2)
        self.inner.goal = self._goal.copy()  # exact goal, not gymnasium-robotics' noisy one
        self.inner.update_target_site_pos()
        if opts.get("xy") is not None:
            self.inner.data.qpos[0:2] = np.asarray(opts["xy"], dtype=np.float64)
            mujoco.mj_forward(self.inner.model, self.inner.data)
            # a private method of gymnasium-robotics (pinned ==1.4.2; tests/test_robotics_envs.py runs it)
            o = self.inner._get_obs(np.concatenate((self.inner.data.qpos, self.inner.data.qvel)))  # both robots
        obs, _, _, _, info = self._finish(o)
        return obs, info

    def inner_rng_state(self) -> dict[str, Any]:
        """The reset streams of gymnasium-robotics' own envs, JSON-able: the maze env's (start and goal noise)
        and its robot env's (qpos/qvel noise). This adapter's own ``np_random`` is the caller's to save; with
        :meth:`load_inner_rng_state` a resumed serial run repeats the uninterrupted one (`lesc_core.roles.actor`)."""
        return {"maze": self.inner.np_random.bit_generator.state,
                "robot": self._robot_env.np_random.bit_generator.state}

    def load_inner_rng_state(self, state: dict[str, Any]) -> None:
        """Continue the streams of :meth:`inner_rng_state`; no pending constructor seed reseeds them after."""
        self.inner.np_random.bit_generator.state = state["maze"]
        self._robot_env.np_random.bit_generator.state = state["robot"]
        self._pending_seed = None

    @property
    def _robot_env(self) -> Any:
        """gymnasium-robotics' inner robot env (``ant_env`` or ``point_env``), which resets with its own stream."""
        return self.inner.ant_env if self.is_ant else self.inner.point_env

    def step(self, action: np.ndarray) -> tuple[Obs, float, bool, bool, dict]:
        """One gymnasium-robotics step (its reward, termination and info are replaced)."""
        o, _r, _term, _trunc, _info = self.inner.step(action)
        return self._finish(o)

    def _finish(self, o: Obs) -> tuple[Obs, float, bool, bool, dict]:
        xy = np.asarray(o["achieved_goal"], dtype=np.float64)
        obs = np.concatenate((xy, o["observation"])) if self.is_ant else np.array(o["observation"], np.float64)
        dx, dy = xy[0] - self._goal[0], xy[1] - self._goal[1]
        success = dx * dx + dy * dy <= self._r2
        reward = 0.0 if success else -1.0
        fell = bool(self.is_ant and not self.inner.ant_env.is_healthy)  # gymnasium Ant: torso z ∉ [0.2, 1.0]
        if fell and self.fall_penalty:
            reward -= 10.0
        info = {"is_success": bool(success), "xy": xy.copy(), "fell": fell}
        out = {"observation": obs, "achieved_goal": xy, "desired_goal": self._goal.copy()}
        return out, reward, bool(success and self.terminate_on_success), False, info

    def render(self) -> np.ndarray | None:
        return self.inner.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.inner.close()

    @property
    def goal(self) -> np.ndarray:
        """Current desired goal xy, shape (2,)."""
        return self._goal.copy()

    @property
    def xy(self) -> np.ndarray:
        """True robot xy (MuJoCo qpos[0:2]), shape (2,)."""
        return self.inner.data.qpos[0:2].copy()

    @property
    def model(self) -> mujoco.MjModel:
        return self.inner.model

    @property
    def data(self) -> mujoco.MjData:
        return self.inner.data

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> np.ndarray:
        """Sparse goal reward for relabelling, shape (...,): 0 within r_succ, else −1 (no fall penalty)."""
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return np.where(d <= self.success_radius, 0.0, -1.0)
