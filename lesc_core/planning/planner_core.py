"""The planner's computation for one exploratory decision (paper Algorithms 1–2, algorithm.md §3.8–3.9).

Given s_t and φ(g) (a :class:`PlanQuery`), a pool of buffer states with cached φ and novelty (a :class:`PlanPool`)
and the tuning knobs (:class:`PlanSettings`, from the run configuration), :func:`plan_subgoal`

1. draws n pool states and picks n_cov landmarks among them by FPS in φ-space (:func:`draw_landmarks`),
2. builds the V tables of the graph s_t → landmarks → g in two batched ``value_fn`` calls (under R22 an edge
   also needs a pool episode that travelled it, :class:`~lesc_core.planning.reach.ReachIndex`;
   :func:`value_graph`),
3. selects l_sel on the shortest path (:func:`~lesc_core.planning.landmarks.select_landmark`),
4. computes α = Eq. 7 from V(s_t, l_sel) (or takes a preset's constant; :func:`alpha_for`),
5. draws M pool states as candidates within r_g of φ(s_t) (:func:`draw_candidates`), measures them by Eqs. 4
   and 6 (:func:`candidate_measures`) and scores them by Eq. 8 (:func:`score_candidates`).

Pure: numpy in, numpy out; the caller owns φ, V, the pool and the transport. Everything is in the
planner's φ; the returned ``action = subgoal - φ(s_t)`` lets an actor with another φ version
apply it relative to its own φ(s_t) (algorithm.md §3.9).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lesc_core.planning.decision import (
    CandidateSet,
    ChosenCandidate,
    PathNode,
    PlanPool,
    PlanQuery,
    PlanSettings,
    SubgoalDecision,
    ValueFn,
)
from lesc_core.planning.landmarks import farthest_point_sampling, select_landmark
from lesc_core.planning.measures import balance_coefficient, normalize_unit, prospect, select_subgoal

__all__ = ["alpha_for", "draw_candidates", "draw_landmarks", "plan_subgoal", "value_graph"]


@dataclass
class _Graph:
    """The V tables of the graph s_t → landmarks → g (node j < L: landmark j; node L: the goal)."""

    node_phi: np.ndarray  # (L+1, 2)
    v_from_state: np.ndarray  # (L+1,): V(s_t, n_j)
    v_graph_state: np.ndarray  # (L+1,): the same, -inf where R22 cut the edge
    v_graph_between: np.ndarray  # (L+1, L+1): V(x_i, n_j), -inf where R22 cut it; the goal row unused (sink)
    reach_cut: int  # edges within τ that R22 cut (counted only when asked)


def plan_subgoal(
    rng: np.random.Generator,
    query: PlanQuery,
    pool: PlanPool,
    settings: PlanSettings,
    value_fn: ValueFn,
) -> SubgoalDecision:
    """One active subgoal choice: Algorithm 1, then Eqs. 4, 6, 7 and 8 (Algorithm 2, lines 8–14).

    Parameters
    ----------
    rng : np.random.Generator
        Source of the FPS draw, the first FPS pick and the candidate draw, in that order.
    query : PlanQuery
        s_t, φ(s_t), φ(g) (and their places under R22), and what to return besides the decision.
    pool : PlanPool
        Pool states with their φ and N (and places and reach index under R22).
    settings : PlanSettings
        τ, n, n_cov, M, r_g, r_min, the α mode and the l_sel rule.
    value_fn : callable
        V(states (B, D), goals (B, 2), φ(states) (B, 2)) -> (B,), clamped to [-100, 0]. Called twice, with φ
        from ``query.phi`` and ``pool.phi``, so the planner never recomputes φ of its own landmarks.

    Returns
    -------
    SubgoalDecision
    """
    t_start = time.perf_counter()
    lm_index = draw_landmarks(rng, pool.phi, settings.n_draw, settings.n_cov)  # 1. Algorithm 1 to line 5
    t_fps = time.perf_counter()
    graph = value_graph(query, pool, lm_index, value_fn, settings.tau)  # 2. the V tables (lines 6–12)
    t_graph = time.perf_counter()
    choice = select_landmark(graph.v_graph_state, graph.v_graph_between, settings.tau, settings.l_sel_rule)
    l_sel = graph.node_phi[choice.index].copy()  # 3. l_sel on the shortest path (lines 15 and 17)
    v_sel = float(graph.v_from_state[choice.index])
    path = path_nodes(choice.path, graph, lm_index)
    alpha = alpha_for(v_sel, settings)  # 4. Eq. 7, or the preset's constant
    t_path = time.perf_counter()
    cand_index = draw_candidates(rng, query, pool, settings)  # 5. C, then Eqs. 4, 6 and 8
    status, subgoal, chosen, candidates = "no_candidates", None, None, None
    if cand_index.size:
        cand_phi, p_raw, n_raw = candidate_measures(cand_index, pool, l_sel)
        k, chosen, candidates = score_candidates(cand_index, cand_phi, p_raw, n_raw, alpha, query.want_candidates)
        status, subgoal = "ok", cand_phi[k].copy()
    t_end = time.perf_counter()
    return SubgoalDecision(
        status=status,
        path_found=choice.reachable,
        l_sel=l_sel,
        alpha=alpha,
        v_sel=v_sel,
        path=path,
        subgoal=subgoal,
        action=None if subgoal is None else subgoal - query.phi,
        chosen=chosen,
        n_candidates=int(cand_index.size),
        n_landmarks=int(lm_index.size),
        landmark_index=lm_index,
        timings_ms=_timings(t_start, t_fps, t_graph, t_path, t_end),
        candidates=candidates,
        reach_cut=graph.reach_cut,
    )


def _draw(rng: np.random.Generator, pool_size: int, n: int) -> np.ndarray:
    """n uniform pool indices without replacement; the whole pool (shuffled) when it is smaller."""
    if pool_size <= n:
        return rng.permutation(pool_size).astype(np.int64)
    return rng.choice(pool_size, size=n, replace=False).astype(np.int64)


def draw_landmarks(rng: np.random.Generator, pool_phi: np.ndarray, n_draw: int, n_cov: int) -> np.ndarray:
    """Algorithm 1's landmarks (to line 5, X ← FPS(S)): draw n pool states, then FPS in φ-space, first pick
    uniform.

    Parameters
    ----------
    rng : np.random.Generator
        Draws the n states, then the first FPS pick.
    pool_phi : np.ndarray, shape (P, 2)
    n_draw, n_cov : int
        n and the number of landmarks wanted.

    Returns
    -------
    np.ndarray, shape (L,), int64
        Pool indices of the landmarks in pick order, L ≤ n_cov (none for an empty pool).
    """
    draw = _draw(rng, pool_phi.shape[0], n_draw)
    if not draw.size:
        return np.zeros(0, dtype=np.int64)
    first = int(rng.integers(draw.size))
    return draw[farthest_point_sampling(pool_phi[draw], n_cov, first=first)]


def value_graph(query: PlanQuery, pool: PlanPool, lm_index: np.ndarray, value_fn: ValueFn, tau: float) -> _Graph:
    """The edge weights of Algorithm 1's graph s_t → landmarks → g (lines 6–12; w = -V, cut at τ by
    :func:`~lesc_core.planning.landmarks.select_landmark`): V(s_t, ·) on every node and V(x_i, ·) from every
    landmark x_i, in two batched ``value_fn`` calls; under R22 (``pool.reach``) an edge the pool never travelled is
    cut (-inf), and V is evaluated only on the travelled pairs unless ``query.count_reach_cut``.

    Returns
    -------
    _Graph
    """
    n_lm = int(lm_index.size)
    node_phi = np.concatenate([pool.phi[lm_index], query.goal_phi[None, :]], axis=0)  # (L+1, 2)
    state_rows = np.repeat(query.obs[None, :], n_lm + 1, axis=0)
    state_phi_rows = np.repeat(query.phi[None, :], n_lm + 1, axis=0)
    v_from_state = np.asarray(value_fn(state_rows, node_phi, state_phi_rows), dtype=np.float64).reshape(n_lm + 1)
    ok_state, ok_between = np.ones(n_lm + 1, bool), np.ones((n_lm, n_lm + 1), bool)
    if pool.reach is not None:  # R22: an edge no episode has travelled is cut, whatever V says
        ok_state, ok_between = _travelled(query, pool, lm_index)
    v_between = np.full((n_lm + 1, n_lm + 1), np.nan)  # the goal row stays unused (sink)
    if n_lm:
        # row i*(L+1)+j: x_i → φ(n_j); under R22 only the travelled pairs need V (the rest are cut anyway),
        # unless the cut is to be counted
        every = pool.reach is None or query.count_reach_cut
        rows = np.arange(n_lm * (n_lm + 1)) if every else np.flatnonzero(ok_between)
        src, dst = rows // (n_lm + 1), rows % (n_lm + 1)
        flat = np.full(n_lm * (n_lm + 1), np.nan)
        if rows.size:
            flat[rows] = value_fn(np.asarray(pool.obs[lm_index])[src], node_phi[dst], pool.phi[lm_index][src])
        v_between[:n_lm] = flat.reshape(n_lm, n_lm + 1)
    if pool.reach is None:
        return _Graph(node_phi, v_from_state, v_from_state, v_between, 0)
    v_graph_between = v_between.copy()
    v_graph_between[:n_lm] = np.where(ok_between, v_between[:n_lm], -np.inf)
    reach_cut = 0
    if query.count_reach_cut:
        within = -v_between[:n_lm] <= tau
        within[np.arange(n_lm), np.arange(n_lm)] = False
        reach_cut = int((within & ~ok_between).sum() + ((-v_from_state <= tau) & ~ok_state).sum())
    return _Graph(node_phi, v_from_state, np.where(ok_state, v_from_state, -np.inf), v_graph_between, reach_cut)


def _travelled(query: PlanQuery, pool: PlanPool, lm_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R22's edge masks: s_t → node (L+1,) and landmark → node (L, L+1), True where a pool episode went."""
    if pool.reach is None or pool.xy is None or query.xy is None or query.goal_xy is None:
        raise ValueError("reach needs the places: pool.xy, query.xy and query.goal_xy")
    node_xy = np.concatenate([pool.xy[lm_index], query.goal_xy.reshape(1, 2)], axis=0)
    ok_state = pool.reach.reached(query.xy.reshape(1, 2), node_xy, src_radius=1)[0]
    ok_between = pool.reach.reached(node_xy[: lm_index.size], node_xy)
    return ok_state, ok_between


def path_nodes(nodes: tuple[int, ...], graph: _Graph, lm_index: np.ndarray) -> list[PathNode]:
    """The nodes of Algorithm 1's shortest path after s_t (graph node numbers, ending at the goal) as
    :class:`PathNode`."""
    n_lm = int(lm_index.size)
    return [
        PathNode(
            kind="goal" if k == n_lm else "landmark",
            phi=graph.node_phi[k].copy(),
            index=-1 if k == n_lm else int(lm_index[k]),
            v_from_s=float(graph.v_from_state[k]),
        )
        for k in nodes
    ]


def alpha_for(v_sel: float, settings: PlanSettings) -> float:
    """The balance coefficient α: Eq. 7 from V(s_t, l_sel) under ``alpha_mode="state"``, else the preset's
    ``fixed_alpha``."""
    if settings.alpha_mode == "state":
        return balance_coefficient(v_sel, settings.tau)
    return float(settings.fixed_alpha)  # type: ignore[arg-type]  # PlanSettings checked it is set


def draw_candidates(rng: np.random.Generator, query: PlanQuery, pool: PlanPool, settings: PlanSettings) -> np.ndarray:
    """The candidate set C of Eq. 8: M fresh pool draws with r_min < ‖φ(s) - φ(s_t)‖ < r_g (r_min = 0: the spec);
    under R22 with ``reach_candidates`` only the places the pool reached from s_t's.

    Returns
    -------
    np.ndarray, shape (C,), int64
        Pool indices of the candidates, in draw order.
    """
    cand_draw = _draw(rng, pool.size, settings.n_candidates)
    dist = np.linalg.norm(pool.phi[cand_draw] - query.phi[None, :], axis=1)
    cand_index = cand_draw[(dist > settings.r_min) & (dist < settings.r_g)]
    if pool.reach is not None and settings.reach_candidates and cand_index.size:
        assert pool.xy is not None and query.xy is not None  # checked by the graph's reach masks
        cand_index = cand_index[pool.reach.reached(query.xy.reshape(1, 2), pool.xy[cand_index], src_radius=1)[0]]
    return cand_index


def candidate_measures(
    cand_index: np.ndarray, pool: PlanPool, l_sel: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """φ of the candidates, their prospect P = -‖φ(s) - l_sel‖₂ (Eq. 4) and their novelty N (Eq. 6, the pool's
    cached value).

    Returns
    -------
    cand_phi : np.ndarray, shape (C, 2)
    p_raw, n_raw : np.ndarray, shape (C,)
    """
    cand_phi = pool.phi[cand_index]
    return cand_phi, prospect(cand_phi, l_sel), pool.novelty[cand_index]


def score_candidates(
    cand_index: np.ndarray,
    cand_phi: np.ndarray,
    p_raw: np.ndarray,
    n_raw: np.ndarray,
    alpha: float,
    want_candidates: bool,
) -> tuple[int, ChosenCandidate, CandidateSet | None]:
    """Eq. 8: g_t = argmax over C of (1 - α)·P̃ + α·Ñ, with P̃ and Ñ min–max normalised over C.

    Returns
    -------
    k : int
        The chosen candidate's position in C.
    chosen : ChosenCandidate
        Its measures.
    candidates : CandidateSet or None
        The whole set with its scores, when ``want_candidates``.
    """
    k = select_subgoal(p_raw, n_raw, alpha)
    p_norm, n_norm = normalize_unit(p_raw), normalize_unit(n_raw)
    score = (1.0 - alpha) * p_norm + alpha * n_norm
    chosen = ChosenCandidate(
        P=float(p_raw[k]),
        N=float(n_raw[k]),
        P_norm=float(p_norm[k]),
        N_norm=float(n_norm[k]),
        score=float(score[k]),
        index=int(cand_index[k]),
    )
    candidates = (
        CandidateSet(phi=cand_phi, P=p_raw, N=n_raw, score=score, index=cand_index) if want_candidates else None
    )
    return k, chosen, candidates


def _timings(t0: float, t_fps: float, t_graph: float, t_path: float, t_end: float) -> dict[str, float]:
    return {
        "fps": 1e3 * (t_fps - t0),
        "graph": 1e3 * (t_graph - t_fps),
        "path": 1e3 * (t_path - t_graph),
        "candidates": 1e3 * (t_end - t_path),
        "total": 1e3 * (t_end - t0),
    }
