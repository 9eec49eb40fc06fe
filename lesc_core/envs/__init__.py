"""MuJoCo maze environments (SPEC §2).

Importing this package registers the six gymnasium ids of :data:`ENV_SPECS`::

    import gymnasium as gym
    import lesc_core.envs
    env = gym.make("lesc/AntMaze-v0", terminate_on_success=True, seed=0)

Any :class:`MazeEnv` keyword (``fall_penalty``, ``random_start``, ``start_cells``, ``seed`` ...) passes
through ``gymnasium.make``; ``max_episode_steps`` overrides T.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import register, registry

from .layouts import ENV_SPECS, LAYOUTS, W_START_CELLS, MazeEnvSpec
from .maze import MazeGeometry, build_mjcf, parse_layout
from .maze_env import MazeEnv, make_maze_env
from .robots import RobotModel, robot_model
from .view import VIEW_DIM, TopDownView, top_down_view

EnvSpec = MazeEnvSpec
"""Alias: the key numbers of one id (not gymnasium's ``EnvSpec``)."""

__all__ = [
    "ENV_SPECS",
    "EnvSpec",
    "LAYOUTS",
    "MazeEnv",
    "MazeEnvSpec",
    "MazeGeometry",
    "RobotModel",
    "TopDownView",
    "VIEW_DIM",
    "W_START_CELLS",
    "build_mjcf",
    "geometry_of",
    "make_env",
    "make_maze_env",
    "parse_layout",
    "robot_model",
    "top_down_view",
]


def _register_all() -> None:
    for spec in ENV_SPECS.values():
        if spec.id in registry:
            continue
        register(
            id=spec.id,
            entry_point="lesc_core.envs.maze_env:MazeEnv",
            max_episode_steps=spec.max_episode_steps,
            disable_env_checker=True,
            kwargs=spec.env_kwargs(),
        )


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)`` for a registered id (``lesc/`` prefix optional)."""
    if env_id not in ENV_SPECS and f"lesc/{env_id}" in ENV_SPECS:
        env_id = f"lesc/{env_id}"
    if env_id not in ENV_SPECS:
        raise KeyError(f"unknown env id {env_id!r}; known: {sorted(ENV_SPECS)}")
    return gym.make(env_id, **kwargs)


def geometry_of(env_id: str) -> MazeGeometry:
    """The :class:`MazeGeometry` of a registered id, without building MuJoCo."""
    spec = ENV_SPECS[env_id]
    return MazeGeometry(spec.grid, spec.cell_size)


_register_all()
