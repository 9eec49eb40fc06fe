"""Landmark selection of LESC (paper Algorithm 1, docs/algorithm.md §3.8).

Two pure pieces: farthest point sampling over buffer states in φ-space, and the shortest path on
the value-weighted graph s_t → landmarks → g with the l_sel rule. The planner glues them together
(:func:`lesc_core.planning.planner_core.plan_subgoal`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

__all__ = ["LandmarkChoice", "farthest_point_sampling", "select_landmark"]

FPS_EPS = 1e-6
"""FPS stops once the farthest remaining point is within this distance of the chosen set."""


def farthest_point_sampling(
    points: np.ndarray, k: int, first: int = 0, *, eps: float = FPS_EPS
) -> np.ndarray:
    """Greedy farthest point sampling (Algorithm 1, line 5: X ← FPS(S)).

    Starts at ``first`` and repeatedly adds the point farthest (Euclidean) from its nearest
    chosen point; ties go to the lowest index. Stops after ``k`` points, or earlier when every
    remaining point lies within ``eps`` of the chosen set (duplicates, docs/algorithm.md §4 pitfall 15).

    Parameters
    ----------
    points : np.ndarray, shape (n, d)
        Candidate points (φ of the drawn buffer states).
    k : int
        Number of landmarks wanted (n_cov).
    first : int
        Index of the first pick; the planner draws it uniformly.
    eps : float
        Early-stop distance.

    Returns
    -------
    np.ndarray, shape (m,), int64
        Indices into ``points`` in pick order, m ≤ min(k, n).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2:
        raise ValueError(f"points must be (n, d), got shape {pts.shape}")
    n = pts.shape[0]
    if k <= 0 or n == 0:
        return np.zeros(0, dtype=np.int64)
    if not 0 <= first < n:
        raise ValueError(f"first={first} out of range for {n} points")
    chosen = [int(first)]
    # min_dist[i] = distance from point i to its nearest chosen point
    min_dist = np.linalg.norm(pts - pts[first], axis=1)
    while len(chosen) < k:
        nxt = int(np.argmax(min_dist))  # first maximum -> lowest index on ties
        if min_dist[nxt] <= eps:
            break
        chosen.append(nxt)
        np.minimum(min_dist, np.linalg.norm(pts - pts[nxt], axis=1), out=min_dist)
    return np.asarray(chosen, dtype=np.int64)


@dataclass(frozen=True)
class LandmarkChoice:
    """Result of :func:`select_landmark`.

    Attributes
    ----------
    index : int
        Selected node: 0 … L-1 a landmark, L the goal (also L when no path exists).
    path : tuple[int, ...]
        Nodes of the shortest path after s_t, ending at L; empty when no path exists.
    reachable : bool
        Whether a path from s_t to g exists (the reply's ``path_found``).
    """

    index: int
    path: tuple[int, ...]
    reachable: bool


LSelRule = Literal["nearest", "farthest_reachable"]
"""Which path node becomes l_sel: Algorithm 1's (the node V puts nearest s_t), or the last node on the path
that V still puts within τ of s_t (a frontier one hop of the τ-graph ahead; not in the paper)."""


def select_landmark(v_from_state: np.ndarray, v_between: np.ndarray, tau: float,
                    rule: LSelRule = "nearest") -> LandmarkChoice:
    """Graph construction, shortest path and the l_sel rule (paper Algorithm 1, lines 6–18).

    Nodes 0 … L-1 are the landmarks x_j, node L is the goal g, and s_t is an extra source node.
    Edge weights are w_ij = -V(n_i, φ(n_j)); an edge is kept iff w_ij ≤ τ (lines 8–10). No edges
    enter s_t and none leave g; there are no self loops. Zero weights are real edges. With a
    path K (the nodes after s_t), k_sel = argmin_{k∈K} -V(s_t, φ(k)) (line 17), ties to the
    earlier node on the path; without one, l_sel = g (line 15). ``rule="farthest_reachable"`` instead takes
    the last node K_k on the path with -V(s_t, φ(K_k)) ≤ τ (the nearest one if none is).

    Parameters
    ----------
    v_from_state : np.ndarray, shape (L+1,)
        v_from_state[j] = V(s_t, φ(x_j)); entry L is V(s_t, φ(g)).
    v_between : np.ndarray, shape (L+1, L+1)
        v_between[i, j] = V(x_i, φ(x_j)); the row of the goal (i = L) and the diagonal are
        ignored.
    tau : float
        Clip value τ on the -V scale.
    rule : {"nearest", "farthest_reachable"}
        The l_sel rule (:data:`LSelRule`).

    Returns
    -------
    LandmarkChoice
        ``index`` of the selected node, the ``path`` after s_t and ``reachable``.
    """
    v_s = np.asarray(v_from_state, dtype=np.float64).reshape(-1)
    v_b = np.asarray(v_between, dtype=np.float64)
    n_nodes = v_s.shape[0]  # L + 1
    if n_nodes < 1 or v_b.shape != (n_nodes, n_nodes):
        raise ValueError(f"need v_from_state (L+1,) and v_between (L+1, L+1); got {v_s.shape}, {v_b.shape}")
    goal = n_nodes - 1
    source = n_nodes  # s_t is the extra node L+1

    # Dense weight matrix with inf for "no edge"; V ≤ 0, so w = -V ≥ 0 (clipped for Dijkstra).
    weights = np.full((n_nodes + 1, n_nodes + 1), np.inf)
    w_between = np.maximum(-v_b[:goal, :], 0.0)  # rows: landmarks; the goal row stays inf (sink)
    weights[:goal, :n_nodes] = np.where(w_between <= tau, w_between, np.inf)
    w_source = np.maximum(-v_s, 0.0)
    weights[source, :n_nodes] = np.where(w_source <= tau, w_source, np.inf)
    np.fill_diagonal(weights, np.inf)  # no self loops; column `source` stays inf (nothing enters s_t)

    # null_value=inf keeps w = 0 as a real edge (dense input would drop it, docs/algorithm.md §4 pitfall 14).
    graph = csgraph_from_dense(weights, null_value=np.inf)
    dist, pred = dijkstra(graph, directed=True, indices=source, return_predecessors=True)
    if not np.isfinite(dist[goal]):
        return LandmarkChoice(index=goal, path=(), reachable=False)

    path: list[int] = []
    node = goal
    while node != source:
        path.append(int(node))
        node = int(pred[node])
    path.reverse()
    best = path[int(np.argmax(v_s[path]))]  # first maximum -> earlier node on the path
    if rule == "farthest_reachable":
        within = [k for k in path if -v_s[k] <= tau]
        best = within[-1] if within else best
    elif rule != "nearest":
        raise ValueError(f"rule must be 'nearest' or 'farthest_reachable', got {rule!r}")
    return LandmarkChoice(index=int(best), path=tuple(path), reachable=True)
