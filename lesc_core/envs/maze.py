"""Maze geometry (docs/algorithm.md §2.2) and the MJCF builder.

World frame: cell (i, j) (row i of the printed grid, top row 0; column j) has centre
``x = j·s − x_r, y = i·s − y_r`` with ``(x_r, y_r) = (j_r·s, i_r·s)`` and (i_r, j_r) the first ``r`` cell,
so the start is (0, 0) and y grows with the row index.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .layouts import Robot
from .robots import RobotModel, robot_model

TOKENS = frozenset("10rgB")


def parse_layout(layout: Sequence[str]) -> np.ndarray:
    """Parse rows of tokens (space-separated, or one character per cell) into an (n_rows, n_cols) array."""
    rows = [r.split() if " " in r.strip() else list(r.strip()) for r in layout]
    rows = [r for r in rows if r]
    if not rows:
        raise ValueError("empty layout")
    width = len(rows[0])
    for i, r in enumerate(rows):
        if len(r) != width:
            raise ValueError(f"layout row {i} has {len(r)} cells, expected {width}")
        bad = set(r) - TOKENS
        if bad:
            raise ValueError(f"layout row {i} has unknown tokens {sorted(bad)}; allowed: 1 0 r g B")
    return np.array(rows, dtype="<U1")


class MazeGeometry:
    """A parsed grid with world-coordinate helpers.

    Attributes:
        grid: (n_rows, n_cols) array of tokens.
        cell_size: s.
        origin: (i_r, j_r), the first ``r`` cell in row-major order.
        wall_mask: (n_rows, n_cols) bool, True on ``1`` cells.
        goal_cell: first ``g`` cell or None.
    """

    def __init__(self, layout: Sequence[str], cell_size: float) -> None:
        if cell_size <= 0:
            raise ValueError("cell_size must be positive")
        self.layout: list[str] = list(layout)
        self.grid: np.ndarray = parse_layout(layout)
        self.cell_size: float = float(cell_size)
        self.n_rows, self.n_cols = self.grid.shape
        starts = np.argwhere(self.grid == "r")
        if len(starts) == 0:
            raise ValueError("layout has no start cell 'r'")
        self.origin: tuple[int, int] = (int(starts[0][0]), int(starts[0][1]))
        goals = np.argwhere(self.grid == "g")
        self.goal_cell: tuple[int, int] | None = (int(goals[0][0]), int(goals[0][1])) if len(goals) else None
        self.wall_mask: np.ndarray = self.grid == "1"
        self._xr = self.origin[1] * self.cell_size
        self._yr = self.origin[0] * self.cell_size

    # --- cells and coordinates -------------------------------------------------------------------
    def cell_center(self, i: int, j: int) -> tuple[float, float]:
        """World xy of the centre of cell (i, j)."""
        return (j * self.cell_size - self._xr, i * self.cell_size - self._yr)

    def cell_of(self, xy: Sequence[float] | np.ndarray) -> tuple[int, int]:
        """Cell (i, j) of a world point: i = i_r + ceil(y/s − 0.5), j = j_r + ceil(x/s − 0.5)."""
        s = self.cell_size
        return (
            self.origin[0] + math.ceil(float(xy[1]) / s - 0.5),
            self.origin[1] + math.ceil(float(xy[0]) / s - 0.5),
        )

    def in_grid(self, i: int, j: int) -> bool:
        """Whether (i, j) indexes the grid."""
        return 0 <= i < self.n_rows and 0 <= j < self.n_cols

    def is_wall_cell(self, i: int, j: int) -> bool:
        """True for a ``1`` cell or any cell outside the grid."""
        return not self.in_grid(i, j) or bool(self.wall_mask[i, j])

    def is_wall(self, xy: Sequence[float] | np.ndarray) -> bool:
        """True if the point lies in a wall cell (or outside the grid)."""
        return self.is_wall_cell(*self.cell_of(xy))

    def cells_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`cell_of` of many points at once: (N, 2) → rows i (N,), columns j (N,), int64."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        i = self.origin[0] + np.ceil(xy[:, 1] / self.cell_size - 0.5).astype(np.int64)
        j = self.origin[1] + np.ceil(xy[:, 0] / self.cell_size - 0.5).astype(np.int64)
        return i, j

    def walls(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`is_wall` of many points at once: (N, 2) → (N,) bool."""
        i, j = self.cells_of(xy)
        inside = (i >= 0) & (i < self.n_rows) & (j >= 0) & (j < self.n_cols)
        out = np.ones(len(i), bool)
        out[inside] = self.wall_mask[i[inside], j[inside]]
        return out

    def cells(self, token: str) -> list[tuple[int, int]]:
        """All cells (i, j) holding ``token``, row-major."""
        return [(int(i), int(j)) for i, j in np.argwhere(self.grid == token)]

    def wall_cells(self) -> list[tuple[int, int]]:
        """Cells of token ``1``."""
        return self.cells("1")

    def block_cells(self) -> list[tuple[int, int]]:
        """Cells of token ``B`` (movable blocks, at their initial position)."""
        return self.cells("B")

    def free_cells(self) -> list[tuple[int, int]]:
        """Cells of token ``0``, ``r`` or ``g``."""
        return [(int(i), int(j)) for i, j in np.argwhere(np.isin(self.grid, ["0", "r", "g"]))]

    def centers(self, cells: Sequence[tuple[int, int]]) -> np.ndarray:
        """World centres of ``cells``, shape (len(cells), 2)."""
        if not cells:
            return np.zeros((0, 2))
        ij = np.asarray(cells, dtype=float)
        return np.stack([ij[:, 1] * self.cell_size - self._xr, ij[:, 0] * self.cell_size - self._yr], axis=1)

    @property
    def start_xy(self) -> tuple[float, float]:
        """Centre of the origin cell: always (0, 0)."""
        return self.cell_center(*self.origin)

    @property
    def goal_xy(self) -> tuple[float, float] | None:
        """Centre of the first ``g`` cell, or None when the grid has none."""
        return None if self.goal_cell is None else self.cell_center(*self.goal_cell)

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max): the interior inside the outer ring of cells.

        x ∈ [(0.5 − j_r)·s, (n_cols − 1.5 − j_r)·s], y likewise with i_r and n_rows.
        """
        s, (ir, jr) = self.cell_size, self.origin
        return ((0.5 - jr) * s, (self.n_cols - 1.5 - jr) * s, (0.5 - ir) * s, (self.n_rows - 1.5 - ir) * s)

    @property
    def wall_height(self) -> float:
        """Full height of the wall boxes: s/2 (:func:`build_mjcf`'s half-extent s/4)."""
        return self.cell_size / 2

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the whole grid including the outer walls."""
        s, h = self.cell_size, self.cell_size / 2
        x1 = (self.n_cols - 1) * s - self._xr + h
        y1 = (self.n_rows - 1) * s - self._yr + h
        return (-self._xr - h, x1, -self._yr - h, y1)

    def wall_rects(self) -> list[tuple[float, float, float, float]]:
        """Wall squares as (x_lo, y_lo, width, height) for plotting (``matplotlib.patches.Rectangle``)."""
        s = self.cell_size
        return [(x - s / 2, y - s / 2, s, s) for x, y in self.centers(self.wall_cells())]

    def distance_to_cells(self, xy: np.ndarray, centers: np.ndarray) -> np.ndarray:
        """Euclidean distance from points to the nearest of the s×s squares at ``centers``.

        Args:
            xy: points, shape (N, 2).
            centers: square centres, shape (K, 2).
        Returns:
            shape (N,); 0 inside a square, +inf when K = 0.
        """
        if len(centers) == 0:
            return np.full(len(xy), np.inf)
        d = np.abs(xy[:, None, :] - centers[None, :, :]) - self.cell_size / 2
        d = np.maximum(d, 0.0)
        return np.sqrt((d**2).sum(-1)).min(axis=1)


# --- MJCF ----------------------------------------------------------------------------------------
BLOCK_MASS = 0.0002


class GeodesicField:
    """Shortest free-space distance (m) from any point to one goal: Dijkstra over an 8-connected grid of
    points ``res`` apart (default: a 16th of a cell) outside the wall cells. The progress measure of a maze,
    where the straight line misleads (in the U the goal is 8 m from the start, 18 m along the corridor).
    Movable blocks count as free. ``clearance`` > 0 also drops the points that close to a wall, so routes keep
    a robot's body off the walls (the goal must then lie that far from any wall too).

    ``field(xy)``: one point (2,) → float; ``field.many(xy)``: (N, 2) → (N,), each point snapped to its
    nearest grid point."""

    def __init__(self, geometry: MazeGeometry, goal: Sequence[float] | np.ndarray, res: float | None = None,
                 clearance: float = 0.0) -> None:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra
        from scipy.spatial import cKDTree

        res = geometry.cell_size / 16 if res is None else float(res)
        x_min, x_max, y_min, y_max = geometry.extent
        gx, gy = np.meshgrid(np.arange(x_min + res / 2, x_max, res), np.arange(y_min + res / 2, y_max, res))
        pts = np.stack([gx.ravel(), gy.ravel()], 1)
        free = ~geometry.walls(pts)
        if clearance > 0:  # also drop points within ``clearance`` of a wall (16 directions around each)
            angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
            ring = clearance * np.stack([np.cos(angles), np.sin(angles)], 1)
            for offset in ring:
                free &= ~geometry.walls(pts + offset)
        index = np.full(len(pts), -1, np.int64)
        index[free] = np.arange(int(free.sum()))
        grid, (h, w) = index.reshape(gx.shape), gx.shape
        rows, cols, weights = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):  # each undirected neighbour pair once
            a = grid[0 : h - di, max(0, -dj) : w - max(0, dj)]
            b = grid[di:h, max(0, dj) : w - max(0, -dj)]
            ok = (a >= 0) & (b >= 0)
            rows.append(a[ok])
            cols.append(b[ok])
            weights.append(np.full(int(ok.sum()), res * math.hypot(di, dj)))
        self.points = pts[free]
        if not len(self.points):
            raise ValueError("the maze has no free space")
        self._tree = cKDTree(self.points)
        n = len(self.points)
        graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
        goal_index = int(self._tree.query(np.asarray(goal, np.float64)[:2])[1])
        self.dist, self._pred = dijkstra(graph.tocsr(), directed=False, indices=goal_index, return_predecessors=True)

    def __call__(self, xy: Sequence[float] | np.ndarray) -> float:
        return float(self.many(np.asarray(xy, np.float64)[None, :2])[0])

    def many(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) points → (N,) distances to the goal along the maze."""
        return self.dist[self._tree.query(np.asarray(xy, np.float64)[:, :2])[1]]

    def ahead(self, xy: Sequence[float] | np.ndarray, lead: float) -> np.ndarray:
        """The point ``lead`` metres further along the shortest route from ``xy`` to the goal (2,), the goal
        once it is nearer than that: the route is followed grid point by grid point, so it never cuts through
        a wall to a point that is merely close to the goal."""
        node = int(self._tree.query(np.asarray(xy, np.float64)[:2])[1])
        target = self.dist[node] - lead
        while self._pred[node] >= 0 and self.dist[node] > target:
            node = int(self._pred[node])
        return self.points[node].copy()


def build_mjcf(geom: MazeGeometry, robot: Robot | RobotModel) -> str:
    """The MJCF string of a maze: floor, static wall boxes, robot, then movable blocks.

    Walls: boxes ``wall_<i>_<j>`` at (x, y, s/4), half-extents (s/2, s/2, s/4), contype = conaffinity = 1.
    Blocks: bodies ``block_<k>`` at their cell centre with slide joints ``block_<k>_x``/``_y`` (unlimited,
    damping 0, armature 0), same box size, mass 0.0002; added after the robot so its qpos/qvel come first.
    """
    blocks = geom.block_cells()
    rm = robot if isinstance(robot, RobotModel) else robot_model(robot, has_block=bool(blocks))
    s = geom.cell_size
    hs, hz = s / 2, s / 4
    walls = "\n".join(
        f'    <geom name="wall_{i}_{j}" type="box" pos="{x:g} {y:g} {hz:g}" size="{hs:g} {hs:g} {hz:g}" '
        f'contype="1" conaffinity="1" condim="3" margin="0" rgba="0.4 0.4 0.4 1"/>'
        for (i, j), (x, y) in zip(geom.wall_cells(), geom.centers(geom.wall_cells()), strict=True)
    )
    block_xml = "\n".join(
        f"""    <body name="block_{k}" pos="{x:g} {y:g} {hz:g}">
      <joint name="block_{k}_x" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="block_{k}_y" type="slide" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="block_{k}_geom" type="box" size="{hs:g} {hs:g} {hz:g}" mass="{BLOCK_MASS:g}" contype="1"
            conaffinity="1" condim="3" rgba="0.9 0.1 0.1 1"/>
    </body>"""
        for k, (x, y) in enumerate(geom.centers(blocks))
    )
    return f"""<mujoco model="lesc_maze_{rm.name}">
  <compiler angle="degree" inertiafromgeom="true"/>
  {rm.option}
  <default>
    {rm.default}
  </default>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light directional="true" pos="0 0 20" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" type="plane" pos="0 0 0" size="40 40 40" contype="1" conaffinity="1" condim="3"
          rgba="0.8 0.9 0.8 1"/>
{walls}
{rm.body}
{block_xml}
  </worldbody>
  <actuator>
{rm.actuator}
  </actuator>
</mujoco>
"""
