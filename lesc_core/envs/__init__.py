"""MuJoCo maze environments (docs/algorithm.md §2).

Importing this package registers the six gymnasium ids of :data:`ENV_SPECS`::

    import gymnasium as gym
    import lesc_core.envs
    env = gym.make("lesc/AntMaze-v0", terminate_on_success=True, seed=0)

Any :class:`MazeEnv` keyword (``fall_penalty``, ``random_start``, ``start_cells``, ``seed`` ...) passes
through ``gymnasium.make``; ``max_episode_steps`` overrides T.

It also registers the adapted gymnasium-robotics mazes of :data:`ROBOTICS_SPECS` as ``lesc/<their id>``
(``lesc/PointMaze_UMaze-v3`` ...; :mod:`lesc_core.envs.robotics`). :func:`env_spec`, :func:`make_env` and
:func:`geometry_of` take either kind of id, so ``make_env("AntMaze_UMaze-v5")`` is the adapted Ant maze.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import register, registry

from .layouts import ENV_SPECS, LAYOUTS, W_START_CELLS, MazeEnvSpec
from .maze import GeodesicField, MazeGeometry, build_mjcf, parse_layout
from .maze_env import MazeEnv, make_maze_env
from .robotics import ROBOTICS_SPECS, RoboticsGeometry, RoboticsMazeEnv, RoboticsMazeSpec, robotics_geometry
from .robots import RobotModel, robot_model
from .view import VIEW_DIM, TopDownView, top_down_view

EnvSpec = MazeEnvSpec
"""Alias: the key numbers of one id (not gymnasium's ``EnvSpec``)."""

__all__ = [
    "ENV_SPECS",
    "EnvSpec",
    "GeodesicField",
    "LAYOUTS",
    "MazeEnv",
    "MazeEnvSpec",
    "MazeGeometry",
    "ROBOTICS_SPECS",
    "RoboticsGeometry",
    "RoboticsMazeEnv",
    "RoboticsMazeSpec",
    "RobotModel",
    "TopDownView",
    "VIEW_DIM",
    "W_START_CELLS",
    "build_mjcf",
    "env_spec",
    "geometry_of",
    "make_env",
    "make_maze_env",
    "parse_layout",
    "robot_model",
    "top_down_view",
]


def _register_all() -> None:
    ours = [(s.id, "lesc_core.envs.maze_env:MazeEnv", s) for s in ENV_SPECS.values()]
    adapted = [(s.gym_id, "lesc_core.envs.robotics:RoboticsMazeEnv", s) for s in ROBOTICS_SPECS.values()]
    for gym_id, entry_point, spec in ours + adapted:
        if gym_id not in registry:
            register(id=gym_id, entry_point=entry_point, max_episode_steps=spec.max_episode_steps,
                     disable_env_checker=True, kwargs=spec.env_kwargs())


def env_spec(env_id: str) -> MazeEnvSpec:
    """The spec of one of our ids or of an adapted gymnasium-robotics id (``lesc/`` prefix optional)."""
    for key in (env_id, f"lesc/{env_id}"):
        if key in ENV_SPECS:
            return ENV_SPECS[key]
    name = env_id.removeprefix("lesc/")
    if name in ROBOTICS_SPECS:
        return ROBOTICS_SPECS[name]
    raise KeyError(f"unknown env id {env_id!r}; known: {sorted(ENV_SPECS)} and the gymnasium-robotics mazes "
                   f"{sorted(ROBOTICS_SPECS)}")


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` of the registered id behind ``env_id`` (:func:`env_spec`'s ids)."""
    return gym.make(env_spec(env_id).gym_id, **kwargs)


def geometry_of(env_id: str) -> MazeGeometry:
    """The :class:`MazeGeometry` of a registered id, without building MuJoCo."""
    spec = env_spec(env_id)
    if isinstance(spec, RoboticsMazeSpec):
        return robotics_geometry(spec.id)
    return MazeGeometry(spec.grid, spec.cell_size)


_register_all()
