"""Experienced reachability between places of the maze (R22): which edges the stored episodes have travelled.

Algorithm 1 keeps a landmark edge when V says it is short, −V(x_i, φ(x_j)) ≤ τ. V is trained on pairs of one
episode's states (algorithm.md §3.7), so for two places no episode has gone between it can only extrapolate, and on the
Ant Maze U it does so across the inner wall: 97–100 % of the planner's paths ran from the bottom arm straight
into the top arm, an edge V scored at −44 to −50 although the maze makes it ≈ 20 m (``plan_probe``,
before R22). R22 keeps an edge only if, in addition, some stored episode has gone from the first place to the
second within the steps τ stands for: no episode walks through a wall.

A place is a square cell of the maze's xy plane (``plan.reach_cell`` metres; xy is the planner's own record of
each pool state, as RND's input under R8). For one episode, the cell sequence c_0 … c_{T−1} gives the pairs

    E = {(c_t, c_t′) : 0 ≤ t < t′ ≤ t + K},

and the index is the union over the pool. K = ``plan.reach_steps``, by default the steps a cut of τ allows,
k(τ) = ⌊ln(1 − τ(1 − γ)) / ln γ⌋ (from −V(k) = (1 − γ^k)/(1 − γ), algorithm.md §3.7): 98 steps for τ = 63, γ = 0.99.
A cell should be well under the thinnest wall (the Ant U's is 4 m, W's and FourRooms' 2 m), since s_t's
place is widened by one cell.

Pure numpy; :class:`~lesc_core.roles.planner.Planner` keeps one :class:`ReachIndex` of its pool.
"""

from __future__ import annotations

import math
import threading

import numpy as np

__all__ = ["ReachIndex", "cell_codes", "episode_pairs", "steps_for_tau", "steps_for_tau_real"]

_AXIS_BITS = 15  # each cell coordinate in [0, 2^15): ±16,384 cells about the origin
_OFFSET = 1 << (_AXIS_BITS - 1)
_CELL_BITS = 2 * _AXIS_BITS  # a cell code; a pair code is (a << 30) | b, below 2^60


def steps_for_tau_real(tau: float, gamma: float) -> float:
    """The real-valued k with (1 − γ^k)/(1 − γ) = τ: log(1 − τ(1 − γ)) / log γ; ``inf`` at or past the clamp
    1/(1 − γ), where a cut −V ≤ τ allows any length."""
    if not 0.0 < gamma < 1.0 or tau <= 0:
        raise ValueError(f"need 0 < gamma < 1 and tau > 0, got gamma={gamma}, tau={tau}")
    inside = 1.0 - tau * (1.0 - gamma)
    return math.inf if inside <= 0.0 else math.log(inside) / math.log(gamma)


def steps_for_tau(tau: float, gamma: float) -> int:
    """k(τ): the largest step count k with (1 − γ^k)/(1 − γ) ≤ τ, i.e. the steps a cut −V ≤ τ lets an edge span.

    ``tau`` at or past the clamp 1/(1 − γ) allows any length; returned as a large number (10⁹)."""
    k = steps_for_tau_real(tau, gamma)
    return 10**9 if math.isinf(k) else max(1, int(math.floor(k + 1e-9)))


def cell_codes(xy: np.ndarray, cell: float) -> np.ndarray:
    """The cell of each point as one int64, (N, 2) metres → (N,); cell (i, j) = ⌊xy / cell⌋."""
    ij = np.floor(np.asarray(xy, np.float64).reshape(-1, 2) / cell).astype(np.int64) + _OFFSET
    ij = np.clip(ij, 0, (1 << _AXIS_BITS) - 1)
    return (ij[:, 0] << _AXIS_BITS) | ij[:, 1]


def _neighbour_codes(codes: np.ndarray, radius: int) -> np.ndarray:
    """Codes of every cell within ``radius`` cells (Chebyshev) of each code, (N,) → (N, (2r+1)²)."""
    i, j = codes >> _AXIS_BITS, codes & ((1 << _AXIS_BITS) - 1)
    d = np.arange(-radius, radius + 1)
    di, dj = (a.reshape(-1) for a in np.meshgrid(d, d, indexing="ij"))
    ni = np.clip(i[:, None] + di[None, :], 0, (1 << _AXIS_BITS) - 1)
    nj = np.clip(j[:, None] + dj[None, :], 0, (1 << _AXIS_BITS) - 1)
    return (ni << _AXIS_BITS) | nj


def episode_pairs(codes: np.ndarray, steps: int) -> np.ndarray:
    """Sorted unique pair codes (a << 30) | b of one episode's E (module docstring), a ≠ b.

    Runs of one cell are collapsed first: run r covers steps start_r … end_r, and run r′ > r is reached from r
    within ``steps`` iff start_r′ − end_r ≤ steps. Parameters: ``codes`` (T,) from :func:`cell_codes`."""
    codes = np.asarray(codes, np.int64).reshape(-1)
    if codes.size < 2:
        return np.zeros(0, np.int64)
    change = np.flatnonzero(codes[1:] != codes[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [codes.size - 1]])
    run = codes[starts]
    out: list[np.ndarray] = []
    for d in range(1, run.size):
        ok = starts[d:] - ends[:-d] <= steps  # non-decreasing in d for each r: stop at the first empty offset
        if not ok.any():
            break
        a, b = run[:-d][ok], run[d:][ok]
        keep = a != b
        out.append((a[keep] << _CELL_BITS) | b[keep])
    return np.unique(np.concatenate(out)) if out else np.zeros(0, np.int64)


class ReachIndex:
    """The union of :func:`episode_pairs` over a set of episodes, kept up to date as episodes come and go.

    ``add``/``remove`` are cheap (one episode's pairs); the union is rebuilt on the next :meth:`table` call after a
    change. Safe to ``add`` from one thread while another reads ``table``.

    Parameters
    ----------
    cell : float
        Cell side, metres.
    steps : int
        K, the most steps between the two places of a pair.
    """

    def __init__(self, cell: float, steps: int) -> None:
        if cell <= 0 or steps < 1:
            raise ValueError(f"need cell > 0 and steps ≥ 1, got cell={cell}, steps={steps}")
        self.cell, self.steps = float(cell), int(steps)
        self._pairs: dict[str, np.ndarray] = {}
        self._table: np.ndarray | None = None
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._pairs)

    def add(self, key: str, xy: np.ndarray) -> None:
        """Index one episode's xy path, (T, 2) metres, under ``key`` (replacing an episode of that key)."""
        pairs = episode_pairs(cell_codes(xy, self.cell), self.steps)
        with self._lock:
            self._pairs[key] = pairs
            self._table = None

    def remove(self, key: str) -> None:
        with self._lock:
            if self._pairs.pop(key, None) is not None:
                self._table = None

    def table(self) -> np.ndarray:
        """Sorted unique pair codes of every indexed episode (rebuilt here after a change)."""
        with self._lock:
            if self._table is None:
                self._table = (np.unique(np.concatenate(list(self._pairs.values())))
                               if self._pairs else np.zeros(0, np.int64))
            return self._table

    def reached(self, src_xy: np.ndarray, dst_xy: np.ndarray, src_radius: int = 0) -> np.ndarray:
        """Has an episode gone from each source place to each destination, (A, 2), (B, 2) → bool (A, B)?

        A source also counts as its cells within ``src_radius`` cells (a state not in the pool: s_t). A pair in
        one cell is always reached."""
        table = self.table()
        src = _neighbour_codes(cell_codes(src_xy, self.cell), src_radius)  # (A, n)
        dst = cell_codes(dst_xy, self.cell)  # (B,)
        pair = (src[:, :, None] << _CELL_BITS) | dst[None, None, :]  # (A, n, B)
        if table.size:
            pos = np.minimum(np.searchsorted(table, pair), table.size - 1)
            hit = table[pos] == pair
        else:
            hit = np.zeros(pair.shape, bool)
        hit |= src[:, :, None] == dst[None, None, :]
        return hit.any(axis=1)
