"""The Images variant's robot-centred 5×5×3 top-down view (docs/algorithm.md §2.6).

Pixel (r, c), r, c ∈ {0..4}, is an s×s square centred at robot xy + ((c − 2)·s, (r − 2)·s): rows follow +y,
columns +x, and the view translates with the robot without rotating. Its value in channel ch is the summed
overlap area, in s² units, between the pixel and every object's s×s square: channel 0 walls, 1 chasms
(none here), 2 movable blocks at their current position. The flat index is (5r + c)·3 + ch.

Overlap is exact (floor-based): with the robot at fractional cell coordinate q = base + f (base = floor q),
pixel c overlaps cell base + c − 2 by (1 − f) and cell base + c − 1 by f along each axis.
"""

from __future__ import annotations

import math

import numpy as np

from .maze import MazeGeometry

VIEW_SIZE = 5
VIEW_CHANNELS = 3
VIEW_DIM = VIEW_SIZE * VIEW_SIZE * VIEW_CHANNELS  # 75
_PAD = 7  # zero padding (> 5 cells) around the wall mask so every window slice is in range


class TopDownView:
    """Precomputed wall windows; :meth:`render` maps robot xy (+ block xys) to the flat 75-vector.

    Args:
        geom: the maze geometry (walls are read once).
    """

    def __init__(self, geom: MazeGeometry) -> None:
        self.s = geom.cell_size
        self.i_r, self.j_r = geom.origin
        self.n_rows, self.n_cols = geom.n_rows, geom.n_cols
        walls = np.pad(geom.wall_mask.astype(np.float64), _PAD)
        # per window origin (i0, j0): the 4 corner-shifted 5×5 wall windows, flattened -> (H, W, 4, 25),
        # so one step is a 4-weight dot product (weights (1-fy)(1-fx), (1-fy)fx, fy(1-fx), fy·fx)
        h, w = walls.shape[0] - VIEW_SIZE, walls.shape[1] - VIEW_SIZE
        table = np.zeros((h, w, 4, VIEW_SIZE * VIEW_SIZE))
        n = VIEW_SIZE
        for i0 in range(h):
            for j0 in range(w):
                win = walls[i0 : i0 + n + 1, j0 : j0 + n + 1]
                table[i0, j0] = [win[:-1, :-1].ravel(), win[:-1, 1:].ravel(), win[1:, :-1].ravel(), win[1:, 1:].ravel()]
        self._table = table

    def render(self, x: float, y: float, blocks: np.ndarray | None = None) -> np.ndarray:
        """The view at robot position (x, y).

        Args:
            x, y: robot world position.
            blocks: current block centres, shape (K, 2), or None.
        Returns:
            float64 array of shape (75,), index (5r + c)·3 + ch.
        """
        out = np.zeros(VIEW_DIM)
        self.render_into(out, x, y, blocks)
        return out

    def render_into(self, out: np.ndarray, x: float, y: float, blocks: np.ndarray | None = None) -> None:
        """Write the view into ``out`` (shape (75,), zero-initialised by the caller)."""
        qx = x / self.s + self.j_r
        qy = y / self.s + self.i_r
        bx, by = math.floor(qx), math.floor(qy)
        fx, fy = qx - bx, qy - by
        # clamp far-away positions to an all-empty window inside the padding
        bx = min(max(bx, -_PAD + 2), self.n_cols + _PAD - 4)
        by = min(max(by, -_PAD + 2), self.n_rows + _PAD - 4)
        gx, gy = 1.0 - fx, 1.0 - fy
        weights = np.array((gy * gx, gy * fx, fy * gx, fy * fx))
        out[0::VIEW_CHANNELS] = weights @ self._table[by - 2 + _PAD, bx - 2 + _PAD]
        if blocks is not None:
            chan = out[2::VIEW_CHANNELS].reshape(VIEW_SIZE, VIEW_SIZE)  # a view: writes go to ``out``
            for ox, oy in blocks:
                self._add_square(chan, (ox - x) / self.s, (oy - y) / self.s)

    @staticmethod
    def _add_square(chan: np.ndarray, ux: float, uy: float) -> None:
        """Add one s×s object at offset (ux, uy) cells from the robot to a 5×5 channel."""
        cx, cy = math.floor(ux), math.floor(uy)
        tx, ty = ux - cx, uy - cy
        for dr, wy in ((0, 1.0 - ty), (1, ty)):
            r = cy + 2 + dr
            if not 0 <= r < VIEW_SIZE or wy == 0.0:
                continue
            for dc, wx in ((0, 1.0 - tx), (1, tx)):
                c = cx + 2 + dc
                if 0 <= c < VIEW_SIZE and wx != 0.0:
                    chan[r, c] += wy * wx


def top_down_view(geom: MazeGeometry, xy: tuple[float, float], blocks: np.ndarray | None = None) -> np.ndarray:
    """One-off view (builds a :class:`TopDownView`); returns shape (75,)."""
    return TopDownView(geom).render(float(xy[0]), float(xy[1]), blocks)
