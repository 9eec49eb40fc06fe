"""Maze layouts and the registered task table (docs/algorithm.md §2.1, §2.3).

Layouts are data: each is a list of printed rows, top row first, with space-separated tokens
``1`` (wall), ``0`` (free), ``r`` (start / origin cell), ``g`` (goal cell) and ``B`` (movable block).
Every registered id is one :class:`MazeEnvSpec` entry in :data:`ENV_SPECS`; no code branches per maze.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

Robot = Literal["ant", "point"]

U_MAZE: list[str] = [
    "1 1 1 1 1",
    "1 r 0 0 1",
    "1 1 1 0 1",
    "1 g 0 0 1",
    "1 1 1 1 1",
]

PUSH: list[str] = [
    "1 1 1 1 1",
    "1 0 r 1 1",
    "1 0 B 0 1",
    "1 1 g 1 1",
    "1 1 1 1 1",
]

FOUR_ROOMS: list[str] = [
    "1 1 1 1 1 1 1 1 1 1 1",
    "1 0 0 0 0 1 0 0 0 0 1",
    "1 0 r 0 0 1 0 0 0 0 1",
    "1 0 0 0 0 0 0 0 0 0 1",
    "1 0 0 0 0 1 0 0 0 0 1",
    "1 1 0 1 1 1 1 1 0 1 1",
    "1 0 0 0 0 1 0 0 0 0 1",
    "1 0 0 0 0 1 0 0 0 0 1",
    "1 0 0 0 0 0 0 0 0 0 1",
    "1 0 0 0 0 1 0 0 0 g 1",
    "1 1 1 1 1 1 1 1 1 1 1",
]

W_MAZE: list[str] = [
    "1 1 1 1 1 1 1 1 1 1",
    "1 r 0 0 0 0 0 0 0 1",
    "1 0 0 0 0 0 0 0 0 1",
    "1 1 1 1 1 1 1 0 0 1",
    "1 0 0 0 0 0 0 0 0 1",
    "1 0 g 0 0 0 0 0 0 1",
    "1 1 1 1 1 1 1 0 0 1",
    "1 0 0 0 0 0 0 0 0 1",
    "1 0 0 0 0 0 0 0 0 1",
    "1 1 1 1 1 1 1 1 1 1",
]

#: The layouts by name; ``Images`` reuses the U grid.
LAYOUTS: dict[str, list[str]] = {
    "U": U_MAZE,
    "Push": PUSH,
    "FourRooms": FOUR_ROOMS,
    "W": W_MAZE,
    "Images": U_MAZE,
}


def free_cells(layout: list[str], exclude: tuple[tuple[int, int], ...] = ()) -> tuple[tuple[int, int], ...]:
    """All non-wall, non-block cells (i, j) of ``layout`` in row-major order, minus ``exclude``."""
    out: list[tuple[int, int]] = []
    for i, row in enumerate(layout):
        for j, tok in enumerate(row.split()):
            if tok in ("0", "r", "g") and (i, j) not in exclude:
                out.append((i, j))
    return tuple(out)


#: HIGL's 50 W start cells: every free cell except (4, 1) and (5, 1) (docs/algorithm.md §2.3, §2.7).
W_START_CELLS: tuple[tuple[int, int], ...] = free_cells(W_MAZE, exclude=((4, 1), (5, 1)))

ROBOT_DIMS: dict[str, tuple[int, int, int]] = {"ant": (29, 8, 10), "point": (6, 2, 1)}
"""robot -> (obs dim, act dim, frame_skip)."""

VIEW_DIM = 75  # 5 x 5 x 3 top-down view appended in the Images variant


@dataclass(frozen=True)
class MazeEnvSpec:
    """Key numbers of one registered id, readable without building the env.

    Attributes:
        id: gymnasium id, e.g. ``"lesc/AntMaze-v0"``.
        layout: key into :data:`LAYOUTS`.
        robot: ``"ant"`` or ``"point"``.
        cell_size: s, world units per grid cell.
        max_episode_steps: T.
        goal: fixed goal xy.
        success_radius: r_succ.
        top_down_view: Images variant (obs[0:2] zeroed, 75 view values appended).
        start: fixed start xy (always the origin cell centre, (0, 0)).
        start_cells: optional per-reset start cells (i, j), used with ``start_cells=True``.
    """

    id: str
    layout: str
    robot: Robot
    cell_size: float
    max_episode_steps: int
    goal: tuple[float, float]
    success_radius: float
    top_down_view: bool = False
    start: tuple[float, float] = (0.0, 0.0)
    start_cells: tuple[tuple[int, int], ...] | None = field(default=None, repr=False)

    @property
    def gym_id(self) -> str:
        """The gymnasium id :func:`lesc_core.envs.make_env` builds (the id itself)."""
        return self.id

    @property
    def T(self) -> int:
        """Episode length (alias of ``max_episode_steps``)."""
        return self.max_episode_steps

    @property
    def grid(self) -> list[str]:
        """The layout rows."""
        return LAYOUTS[self.layout]

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(n_rows, n_cols) of the layout."""
        return len(self.grid), len(self.grid[0].split())

    @property
    def obs_dim(self) -> int:
        """Length of ``obs["observation"]``: 6 (Point), 29 (Ant), 104 (Ant + view)."""
        return ROBOT_DIMS[self.robot][0] + (VIEW_DIM if self.top_down_view else 0)

    @property
    def act_dim(self) -> int:
        """Action dimension: 2 (Point) or 8 (Ant)."""
        return ROBOT_DIMS[self.robot][1]

    @property
    def frame_skip(self) -> int:
        """Physics steps per env step: 10 (Ant), 1 (Point, kinematic)."""
        return ROBOT_DIMS[self.robot][2]

    def env_kwargs(self) -> dict[str, Any]:
        """Constructor kwargs of :class:`lesc_core.envs.maze_env.MazeEnv` for this id."""
        kw: dict[str, Any] = {
            "layout": list(self.grid),
            "robot": self.robot,
            "cell_size": self.cell_size,
            "goal": self.goal,
            "success_radius": self.success_radius,
            "top_down_view": self.top_down_view,
        }
        if self.start_cells is not None:
            kw["start_cell_list"] = [list(c) for c in self.start_cells]
        return kw


_SPECS: tuple[MazeEnvSpec, ...] = (
    MazeEnvSpec("lesc/PointMaze-v0", "U", "point", 4.0, 500, (0.0, 8.0), 1.5),
    MazeEnvSpec("lesc/AntMaze-v0", "U", "ant", 4.0, 500, (0.0, 8.0), 1.5),
    MazeEnvSpec("lesc/AntPush-v0", "Push", "ant", 4.0, 500, (0.0, 8.0), 1.5),
    MazeEnvSpec("lesc/AntMazeW-v0", "W", "ant", 2.0, 500, (2.0, 9.0), 1.0, start_cells=W_START_CELLS),
    MazeEnvSpec("lesc/AntFourRooms-v0", "FourRooms", "ant", 2.0, 1000, (14.0, 14.0), 1.5),
    MazeEnvSpec("lesc/AntMazeImages-v0", "Images", "ant", 4.0, 500, (0.0, 8.0), 1.5, top_down_view=True),
)

#: id -> spec, in docs/algorithm.md §2.1 order.
ENV_SPECS: dict[str, MazeEnvSpec] = {s.id: s for s in _SPECS}
