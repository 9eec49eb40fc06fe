"""Goal-conditioned MuJoCo maze environment (docs/algorithm.md §2.4–§2.7).

Observation: a dict of float64 arrays ``observation`` (D,), ``achieved_goal`` (2,) = true robot xy and
``desired_goal`` (2,) = g. Reward −1 per step unless ‖xy − g‖ < r_succ after the step (then 0), plus −10
while the Ant's torso z ∉ [0.3, 1.0] (``fall_penalty=True``). Info: ``is_success``, ``xy``, ``fell``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from .maze import MazeGeometry, build_mjcf
from .robots import ANT_HEALTHY_Z, robot_model
from .view import VIEW_DIM, TopDownView

Obs = dict[str, np.ndarray]
_POINT_CLIP = 100.0
_MAX_REJECTION_BATCHES = 2000


class MazeEnv(gym.Env[Obs, np.ndarray]):
    """A maze (any layout grid) with the Ant or the Point.

    Args:
        layout: rows of tokens ``1 0 r g B`` (docs/algorithm.md §2.3).
        robot: ``"ant"`` or ``"point"``.
        cell_size: s.
        goal: goal xy; None → the centre of the ``g`` cell.
        success_radius: r_succ.
        top_down_view: Images variant: obs[0:2] zeroed, 5×5×3 view appended (Ant: 104-D).
        random_start: sample the start uniformly in the box, ``start_margin`` away from walls/blocks.
        start_cells: start at a uniformly chosen cell of ``start_cell_list`` (plus reset noise).
        start_cell_list: cells (i, j) for ``start_cells``; None → all free cells.
        terminate_on_success: ``terminated=True`` on success (evaluation).
        fall_penalty: Ant's −10 per step while torso z ∉ [0.3, 1.0].
        start_margin: override of the random-start margin (1.0 Ant, 0.5 Point).
        forward_scale: Point forward step scale (1.0 as HESS).
        seed: seed used by the first ``reset()`` that is not given one (also seeds ``action_space``).
        render_mode: None or ``"rgb_array"`` (needs an OpenGL backend, e.g. ``MUJOCO_GL=egl``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        layout: Sequence[str],
        robot: Literal["ant", "point"],
        cell_size: float,
        goal: Sequence[float] | None = None,
        success_radius: float = 1.5,
        top_down_view: bool = False,
        random_start: bool = False,
        start_cells: bool = False,
        start_cell_list: Sequence[Sequence[int]] | None = None,
        terminate_on_success: bool = False,
        fall_penalty: bool = True,
        start_margin: float | None = None,
        forward_scale: float = 1.0,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.geometry = MazeGeometry(layout, cell_size)
        blocks = self.geometry.block_cells()
        if robot == "point" and blocks:
            raise ValueError("movable blocks need the physical Ant; the Point is kinematic")
        self.robot = robot_model(robot, has_block=bool(blocks))
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.geometry, self.robot))
        self.data = mujoco.MjData(self.model)
        self.is_ant = robot == "ant"
        self.frame_skip = self.robot.frame_skip
        self.dt = self.model.opt.timestep * self.frame_skip

        if goal is None:
            goal = self.geometry.goal_xy
            if goal is None:
                raise ValueError("no goal given and the layout has no 'g' cell")
        self._default_goal = np.array(goal, dtype=np.float64).reshape(2)
        self._goal = self._default_goal.copy()
        self.success_radius = float(success_radius)
        self._r2 = self.success_radius**2
        self.top_down_view = bool(top_down_view)
        self.random_start = bool(random_start)
        self.start_cells = bool(start_cells)
        cells = start_cell_list if start_cell_list is not None else self.geometry.free_cells()
        self.start_cell_list: list[tuple[int, int]] = [(int(c[0]), int(c[1])) for c in cells]
        self._start_cell_xy = self.geometry.centers(self.start_cell_list)
        self.terminate_on_success = bool(terminate_on_success)
        self.fall_penalty = bool(fall_penalty)
        self.start_margin = self.robot.start_margin if start_margin is None else float(start_margin)
        self.forward_scale = float(forward_scale)
        self._obstacles = self.geometry.centers(self.geometry.wall_cells() + blocks)

        # block bookkeeping: initial centres and qpos addresses of their x / y slides
        self._block_xy0 = self.geometry.centers(blocks)
        self._block_adr = np.array(
            [[self.model.joint(f"block_{k}_{a}").qposadr[0] for a in "xy"] for k in range(len(blocks))],
            dtype=np.int64,
        ).reshape(-1, 2)
        self._nq, self._nv = self.robot.nq, self.robot.nv
        self._view = TopDownView(self.geometry) if self.top_down_view else None

        obs_dim = self.robot.obs_dim + (VIEW_DIM if self.top_down_view else 0)
        box = lambda n: spaces.Box(-np.inf, np.inf, (n,), np.float64)  # noqa: E731
        self.observation_space = spaces.Dict(
            {"observation": box(obs_dim), "achieved_goal": box(2), "desired_goal": box(2)}
        )
        self.action_space = spaces.Box(
            self.robot.act_low.astype(np.float32), self.robot.act_high.astype(np.float32), dtype=np.float32
        )
        self._act_low, self._act_high = self.robot.act_low, self.robot.act_high
        self._pending_seed = seed
        if seed is not None:
            self.action_space.seed(seed)
        self.render_mode = render_mode
        self._renderer: Any = None
        self._step_impl = self._step_ant if self.is_ant else self._step_point

    # --- gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, dict]:
        """Start an episode. Options: ``random_start`` / ``start_cells`` (bool, per-episode override),
        ``xy`` (exact start xy, no noise), ``goal`` (goal xy for this episode)."""
        if seed is None and self._pending_seed is not None:
            seed = self._pending_seed
        self._pending_seed = None
        super().reset(seed=seed)
        opts = options or {}
        rng = self.np_random
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if self.is_ant:
            qpos = self.robot.qpos0 + rng.uniform(-0.1, 0.1, self._nq)
            qpos[3:7] /= np.linalg.norm(qpos[3:7])
            qvel = 0.1 * rng.standard_normal(self._nv)
        else:
            qpos = rng.uniform(-0.1, 0.1, self._nq)
            qvel = np.zeros(self._nv)
        if opts.get("xy") is not None:
            qpos[0:2] = np.asarray(opts["xy"], dtype=np.float64)
        elif opts.get("random_start", self.random_start):
            qpos[0:2] = self.sample_random_start(rng)
        elif opts.get("start_cells", self.start_cells):
            qpos[0:2] += self._start_cell_xy[rng.integers(len(self._start_cell_xy))]
        d.qpos[: self._nq] = qpos
        d.qvel[: self._nv] = qvel
        goal = opts.get("goal")
        self._goal = self._default_goal.copy() if goal is None else np.array(goal, dtype=np.float64).reshape(2)
        mujoco.mj_forward(m, d)
        obs, _, _, _, info = self._finish()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[Obs, float, bool, bool, dict]:
        """One env step (Ant: 10 physics steps of 0.02 s; Point: one kinematic move)."""
        self._step_impl(action)
        return self._finish()

    def _step_ant(self, action: np.ndarray) -> None:
        self.data.ctrl[:] = action  # MuJoCo clamps to ctrlrange ±16
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)

    def _step_point(self, action: np.ndarray) -> None:
        d = self.data
        qpos = d.qpos
        fwd = min(max(float(action[0]), self._act_low[0]), self._act_high[0]) * self.forward_scale
        turn = min(max(float(action[1]), self._act_low[1]), self._act_high[1])
        x, y = float(qpos[0]), float(qpos[1])
        th = float(qpos[2]) + turn
        nx = min(max(x + fwd * math.cos(th), -_POINT_CLIP), _POINT_CLIP)
        ny = min(max(y + fwd * math.sin(th), -_POINT_CLIP), _POINT_CLIP)
        if self.geometry.is_wall((nx, ny)):
            nx, ny = x, y
        qpos[0], qpos[1], qpos[2] = nx, ny, th
        inv_dt = 1.0 / self.model.opt.timestep
        d.qvel[0], d.qvel[1], d.qvel[2] = (nx - x) * inv_dt, (ny - y) * inv_dt, turn * inv_dt
        mujoco.mj_forward(self.model, d)

    def _finish(self) -> tuple[Obs, float, bool, bool, dict]:
        """Observation, reward, terminated, truncated (always False: TimeLimit truncates), info."""
        d = self.data
        nq, nv = self._nq, self._nv
        if self._view is None:
            obs = np.concatenate((d.qpos[:nq], d.qvel[:nv]))
        else:
            obs = np.zeros(nq + nv + VIEW_DIM)
            obs[:nq] = d.qpos[:nq]
            obs[nq : nq + nv] = d.qvel[:nv]
        x, y = float(obs[0]), float(obs[1])
        dx, dy = x - self._goal[0], y - self._goal[1]
        success = dx * dx + dy * dy < self._r2
        reward = 0.0 if success else -1.0
        fell = False
        if self.is_ant:
            z = obs[2]
            fell = not (ANT_HEALTHY_Z[0] <= z <= ANT_HEALTHY_Z[1])
            if fell and self.fall_penalty:
                reward -= 10.0
        ag = obs[0:2].copy()
        if self._view is not None:
            self._view.render_into(obs[nq + nv :], x, y, self.block_xy if len(self._block_adr) else None)
            obs[0:2] = 0.0
        info = {"is_success": bool(success), "xy": ag.copy(), "fell": fell}
        out = {"observation": obs, "achieved_goal": ag, "desired_goal": self._goal.copy()}
        return out, reward, bool(success and self.terminate_on_success), False, info

    def render(self) -> np.ndarray | None:
        """RGB frame (H, W, 3) uint8 from the free camera when ``render_mode == "rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 480, 640)
            x0, x1, y0, y1 = self.geometry.extent
            self._camera = mujoco.MjvCamera()
            self._camera.lookat[:] = ((x0 + x1) / 2, (y0 + y1) / 2, 0.0)
            self._camera.distance = 1.3 * max(x1 - x0, y1 - y0)
            self._camera.azimuth, self._camera.elevation = 90.0, -70.0
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- helpers ---------------------------------------------------------------------------------
    @property
    def goal(self) -> np.ndarray:
        """Current desired goal xy, shape (2,)."""
        return self._goal.copy()

    @property
    def xy(self) -> np.ndarray:
        """True robot xy, shape (2,)."""
        return self.data.qpos[0:2].copy()

    @property
    def block_xy(self) -> np.ndarray:
        """Current block centres, shape (K, 2) (K = 0 without blocks)."""
        return self._block_xy0 + self.data.qpos[self._block_adr]

    def set_xy(self, xy: Sequence[float]) -> None:
        """Teleport the robot to ``xy`` (velocities untouched) and recompute kinematics."""
        self.data.qpos[0:2] = np.asarray(xy, dtype=np.float64)
        mujoco.mj_forward(self.model, self.data)

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write the full model qpos (nq,) and qvel (nv,) and recompute kinematics."""
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)

    def sample_random_start(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Rejection-sample a start xy uniform in the box, ≥ ``start_margin`` from wall and block cells."""
        rng = self.np_random if rng is None else rng
        x0, x1, y0, y1 = self.geometry.bbox
        for _ in range(_MAX_REJECTION_BATCHES):
            cand = np.stack([rng.uniform(x0, x1, 32), rng.uniform(y0, y1, 32)], axis=1)
            ok = np.flatnonzero(self.geometry.distance_to_cells(cand, self._obstacles) >= self.start_margin)
            if len(ok):
                return cand[ok[0]]
        raise RuntimeError(f"no free start with margin {self.start_margin} in this layout")

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> np.ndarray:
        """Sparse goal reward for relabelling, shape (...,): 0 within r_succ, else −1 (no fall penalty)."""
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return np.where(d < self.success_radius, 0.0, -1.0)


def make_maze_env(
    layout: list[str],
    robot: Literal["ant", "point"],
    cell_size: float,
    max_episode_steps: int,
    goal: tuple[float, float] | None = None,
    success_radius: float = 1.5,
    top_down_view: bool = False,
    random_start: bool = False,
    seed: int | None = None,
    **kwargs: Any,
) -> TimeLimit:
    """Build a :class:`MazeEnv` on any layout, wrapped in ``TimeLimit(max_episode_steps)``.

    Extra ``kwargs`` go to :class:`MazeEnv` (e.g. ``terminate_on_success``, ``fall_penalty``,
    ``start_cells``, ``start_cell_list``, ``forward_scale``).
    """
    env = MazeEnv(
        layout,
        robot,
        cell_size,
        goal=goal,
        success_radius=success_radius,
        top_down_view=top_down_view,
        random_start=random_start,
        seed=seed,
        **kwargs,
    )
    return TimeLimit(env, max_episode_steps=max_episode_steps)
