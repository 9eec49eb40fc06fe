"""The planner's computation for one exploratory decision (paper Algorithms 1–2, SPEC §3.8–3.9).

Given s_t, φ(g) and a pool of buffer states with cached φ and novelty, :func:`plan_subgoal`

1. draws n pool states and picks n_cov landmarks among them by FPS in φ-space,
2. builds the V tables of the graph s_t → landmarks → g in two batched ``value_fn`` calls (under R22 an edge
   also needs a pool episode that travelled it, :class:`~lesc_core.planning.reach.ReachIndex`),
3. selects l_sel on the shortest path (:func:`~lesc_core.planning.landmarks.select_landmark`),
4. computes α = Eq. 7 from V(s_t, l_sel) (or takes a preset's constant),
5. draws M pool states as candidates within r_g of φ(s_t) and scores them by Eq. 8.

Pure: numpy in, numpy out; the caller owns φ, V, the pool and the transport. Everything is in the
planner's φ; the returned ``action = subgoal - φ(s_t)`` lets an actor with another φ version
apply it relative to its own φ(s_t) (SPEC §3.9).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lesc_core.planning.landmarks import LSelRule, farthest_point_sampling, select_landmark
from lesc_core.planning.measures import balance_coefficient, normalize_unit, prospect, select_subgoal
from lesc_core.planning.reach import ReachIndex

__all__ = ["CandidateSet", "ChosenCandidate", "PathNode", "SubgoalDecision", "plan_subgoal"]

ValueFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""V(s, g): states (B, D), goals (B, 2) and φ(states) (B, 2), passed in because the planner has it cached
(the V network's input is obs ⊕ φ(obs) ⊕ g) -> values (B,), clamped to [-1/(1-γ), 0]."""


@dataclass
class PathNode:
    """One node of the planned path after s_t.

    Attributes
    ----------
    kind : {"landmark", "goal"}
    phi : np.ndarray, shape (2,)
        φ of the node (φ(g) for the goal).
    index : int
        Pool index of the landmark state; -1 for the goal.
    v_from_s : float
        V(s_t, phi).
    """

    kind: Literal["landmark", "goal"]
    phi: np.ndarray
    index: int
    v_from_s: float


@dataclass
class ChosenCandidate:
    """Measures of the selected subgoal (the reply's ``chosen``).

    Attributes
    ----------
    P, N : float
        Raw prospect (Eq. 4) and novelty (Eq. 6).
    P_norm, N_norm : float
        The same, min–max normalised over the candidate set.
    score : float
        (1 - α)·P_norm + α·N_norm (Eq. 8).
    index : int
        Pool index of the chosen state.
    """

    P: float
    N: float
    P_norm: float
    N_norm: float
    score: float
    index: int


@dataclass
class CandidateSet:
    """The whole candidate set C (for the paper's measure figure).

    Attributes
    ----------
    phi : np.ndarray, shape (C, 2)
    P, N : np.ndarray, shape (C,)
        Raw prospect and novelty.
    score : np.ndarray, shape (C,)
        Eq. 8's mixed normalised score.
    index : np.ndarray, shape (C,), int64
        Pool indices.
    """

    phi: np.ndarray
    P: np.ndarray
    N: np.ndarray
    score: np.ndarray
    index: np.ndarray


@dataclass
class SubgoalDecision:
    """Everything one exploratory decision produced (the body of SPEC §5.7's SelectReply).

    Attributes
    ----------
    status : {"ok", "no_candidates"}
    path_found : bool
        A path s_t → g exists in the cut graph.
    l_sel : np.ndarray, shape (2,)
        The selected landmark (φ(g) without a path).
    alpha : float
        Balance coefficient used in Eq. 8.
    v_sel : float
        V(s_t, l_sel).
    path : list[PathNode]
        Nodes after s_t, ending at the goal; empty without a path.
    subgoal, action : np.ndarray, shape (2,), or None
        Absolute subgoal g_t and relative action g_t - φ(s_t); None when status is
        ``no_candidates``.
    chosen : ChosenCandidate or None
    n_candidates, n_landmarks : int
        |C| and |L|.
    landmark_index : np.ndarray, shape (L,), int64
        Pool indices of the FPS landmarks, in pick order.
    timings_ms : dict[str, float]
        ``fps``, ``graph``, ``path``, ``candidates``, ``total``.
    candidates : CandidateSet or None
        Only when requested.
    reach_cut : int
        Edges within τ that the reach check removed (R22 with ``count_reach_cut``; 0 otherwise).
    """

    status: Literal["ok", "no_candidates"]
    path_found: bool
    l_sel: np.ndarray
    alpha: float
    v_sel: float
    path: list[PathNode]
    subgoal: np.ndarray | None
    action: np.ndarray | None
    chosen: ChosenCandidate | None
    n_candidates: int
    n_landmarks: int
    landmark_index: np.ndarray
    timings_ms: dict[str, float] = field(default_factory=dict)
    candidates: CandidateSet | None = None
    reach_cut: int = 0


def _draw(rng: np.random.Generator, pool_size: int, n: int) -> np.ndarray:
    """n uniform pool indices without replacement; the whole pool (shuffled) when it is smaller."""
    if pool_size <= n:
        return rng.permutation(pool_size).astype(np.int64)
    return rng.choice(pool_size, size=n, replace=False).astype(np.int64)


def plan_subgoal(
    rng: np.random.Generator,
    obs: np.ndarray,
    goal_phi: np.ndarray,
    pool_obs: np.ndarray,
    pool_phi: np.ndarray,
    pool_novelty: np.ndarray,
    phi_state: np.ndarray,
    value_fn: ValueFn,
    tau: float,
    *,
    n_draw: int = 1000,
    n_cov: int,
    n_candidates: int = 1000,
    r_g: float = 20.0,
    r_min: float = 0.0,
    alpha_mode: Literal["state", "fixed"] = "state",
    fixed_alpha: float | None = None,
    want_candidates: bool = False,
    l_sel_rule: LSelRule = "nearest",
    reach: ReachIndex | None = None,
    pool_xy: np.ndarray | None = None,
    state_xy: np.ndarray | None = None,
    goal_xy: np.ndarray | None = None,
    reach_candidates: bool = False,
    count_reach_cut: bool = False,
) -> SubgoalDecision:
    """One active subgoal choice: Algorithm 1, then Eqs. 4, 6, 7 and 8 (Algorithm 2, lines 8–14).

    Parameters
    ----------
    rng : np.random.Generator
        Source of the FPS draw, the first FPS pick and the candidate draw.
    obs : np.ndarray, shape (D,)
        s_t.
    goal_phi : np.ndarray, shape (2,)
        φ(g), computed by the caller (SPEC §3.8 step 3).
    pool_obs : np.ndarray, shape (P, D)
        Pool states.
    pool_phi : np.ndarray, shape (P, 2)
        φ of every pool state (current φ version).
    pool_novelty : np.ndarray, shape (P,)
        N of every pool state (Eq. 6, current RND version).
    phi_state : np.ndarray, shape (2,)
        φ(s_t).
    value_fn : callable
        V(states (B, D), goals (B, 2), φ(states) (B, 2)) -> (B,), clamped to [-100, 0]. Called twice, with φ
        from ``phi_state`` and ``pool_phi``, so the planner never recomputes φ of its own landmarks.
    tau : float
        Edge cut on -V and scale of α.
    n_draw : int
        n, pool states drawn for FPS.
    n_cov : int
        Number of landmarks.
    n_candidates : int
        M, candidate draws (independent of the FPS draw).
    r_g : float
        Candidate radius: keep r_min < ‖φ(s) - φ(s_t)‖₂ < r_g.
    r_min : float
        Inner radius (R23; the spec's is 0, which only excludes s_t itself).
    alpha_mode : {"state", "fixed"}
        Eq. 7, or ``fixed_alpha`` (presets fixed-alpha-0.5 / novelty-only / prospect-only).
    fixed_alpha : float, optional
        α in [0, 1]; required with ``alpha_mode="fixed"``.
    want_candidates : bool
        Also return the whole candidate set.
    l_sel_rule : {"nearest", "farthest_reachable"}
        Which path node is l_sel (:data:`~lesc_core.planning.landmarks.LSelRule`; Algorithm 1's is "nearest").
    reach : ReachIndex, optional
        R22: keep an edge only if the pool has travelled it too (s_t's place widened by one cell, as s_t is not
        in the pool); needs ``pool_xy`` (P, 2), ``state_xy`` (2,) and ``goal_xy`` (2,), metres.
    reach_candidates : bool
        R22 for the candidates too: keep only those whose place the pool has reached from s_t's.
    count_reach_cut : bool
        Also evaluate V on the untravelled pairs, to count the edges within τ that R22 cut (``reach_cut``);
        otherwise V is evaluated only where the pool has travelled (the same decision, fewer V rows).

    Returns
    -------
    SubgoalDecision
    """
    t_start = time.perf_counter()
    obs = np.asarray(obs).reshape(-1)
    goal_phi = np.asarray(goal_phi, dtype=np.float64).reshape(2)
    phi_state = np.asarray(phi_state, dtype=np.float64).reshape(2)
    pool_phi = np.asarray(pool_phi, dtype=np.float64)
    pool_novelty = np.asarray(pool_novelty, dtype=np.float64).reshape(-1)
    pool_size = pool_obs.shape[0]
    if pool_phi.shape != (pool_size, 2) or pool_novelty.shape != (pool_size,):
        raise ValueError(
            f"pool shapes disagree: obs {pool_obs.shape}, phi {pool_phi.shape}, novelty {pool_novelty.shape}"
        )
    if alpha_mode == "fixed":
        if fixed_alpha is None or not 0.0 <= fixed_alpha <= 1.0:
            raise ValueError(f"alpha_mode='fixed' needs fixed_alpha in [0, 1], got {fixed_alpha}")
    elif alpha_mode != "state":
        raise ValueError(f"alpha_mode must be 'state' or 'fixed', got {alpha_mode!r}")

    # 1. Draw n states and pick landmarks by FPS in φ-space, first pick uniform.
    draw = _draw(rng, pool_size, n_draw)
    if draw.size:
        first = int(rng.integers(draw.size))
        lm_index = draw[farthest_point_sampling(pool_phi[draw], n_cov, first=first)]
    else:
        lm_index = np.zeros(0, dtype=np.int64)
    n_lm = int(lm_index.size)
    t_fps = time.perf_counter()

    # 2. V tables. Node j < L: landmark lm_index[j]; node L: the goal.
    node_phi = np.concatenate([pool_phi[lm_index], goal_phi[None, :]], axis=0)  # (L+1, 2)
    state_rows = np.repeat(obs[None, :], n_lm + 1, axis=0)
    state_phi_rows = np.repeat(phi_state[None, :], n_lm + 1, axis=0)
    v_from_state = np.asarray(value_fn(state_rows, node_phi, state_phi_rows), dtype=np.float64).reshape(n_lm + 1)
    ok_state, ok_between = np.ones(n_lm + 1, bool), np.ones((n_lm, n_lm + 1), bool)
    pool_xy_arr, state_xy_row = np.zeros((pool_size, 2)), np.zeros((1, 2))
    if reach is not None:  # R22: an edge no episode has travelled is cut, whatever V says
        if pool_xy is None or state_xy is None or goal_xy is None:
            raise ValueError("reach needs pool_xy, state_xy and goal_xy")
        pool_xy_arr, state_xy_row = np.asarray(pool_xy), np.asarray(state_xy).reshape(1, 2)
        node_xy = np.concatenate([pool_xy_arr[lm_index], np.asarray(goal_xy).reshape(1, 2)], axis=0)
        ok_state = reach.reached(state_xy_row, node_xy, src_radius=1)[0]
        ok_between = reach.reached(node_xy[:n_lm], node_xy)
    v_between = np.full((n_lm + 1, n_lm + 1), np.nan)  # the goal row stays unused (sink)
    if n_lm:
        # row i*(L+1)+j: x_i → φ(n_j); under R22 only the travelled pairs need V (the rest are cut anyway),
        # unless the cut is to be counted
        rows = np.arange(n_lm * (n_lm + 1)) if reach is None or count_reach_cut else np.flatnonzero(ok_between)
        src, dst = rows // (n_lm + 1), rows % (n_lm + 1)
        flat = np.full(n_lm * (n_lm + 1), np.nan)
        if rows.size:
            flat[rows] = value_fn(np.asarray(pool_obs[lm_index])[src], node_phi[dst], pool_phi[lm_index][src])
        v_between[:n_lm] = flat.reshape(n_lm, n_lm + 1)
    v_graph_state, v_graph_between, reach_cut = v_from_state, v_between, 0
    if reach is not None:
        v_graph_state = np.where(ok_state, v_from_state, -np.inf)
        v_graph_between = v_between.copy()
        v_graph_between[:n_lm] = np.where(ok_between, v_between[:n_lm], -np.inf)
        if count_reach_cut:
            within = -v_between[:n_lm] <= tau
            within[np.arange(n_lm), np.arange(n_lm)] = False
            reach_cut = int((within & ~ok_between).sum() + ((-v_from_state <= tau) & ~ok_state).sum())
    t_graph = time.perf_counter()

    # 3. Shortest path and l_sel (Algorithm 1).
    choice = select_landmark(v_graph_state, v_graph_between, tau, l_sel_rule)
    l_sel = node_phi[choice.index].copy()
    v_sel = float(v_from_state[choice.index])
    path = [
        PathNode(
            kind="goal" if k == n_lm else "landmark",
            phi=node_phi[k].copy(),
            index=-1 if k == n_lm else int(lm_index[k]),
            v_from_s=float(v_from_state[k]),
        )
        for k in choice.path
    ]
    # 4. α (Eq. 7) or the preset's constant.
    alpha = balance_coefficient(v_sel, tau) if alpha_mode == "state" else float(fixed_alpha)
    t_path = time.perf_counter()

    # 5. Candidates: M fresh pool draws with r_min < ‖φ(s) - φ(s_t)‖ < r_g (r_min = 0: the spec), scored by Eq. 8.
    cand_draw = _draw(rng, pool_size, n_candidates)
    dist = np.linalg.norm(pool_phi[cand_draw] - phi_state[None, :], axis=1)
    cand_index = cand_draw[(dist > r_min) & (dist < r_g)]
    if reach is not None and reach_candidates and cand_index.size:
        cand_index = cand_index[reach.reached(state_xy_row, pool_xy_arr[cand_index], src_radius=1)[0]]
    common = dict(
        path_found=choice.reachable,
        l_sel=l_sel,
        alpha=alpha,
        v_sel=v_sel,
        path=path,
        n_candidates=int(cand_index.size),
        n_landmarks=n_lm,
        landmark_index=lm_index,
        reach_cut=reach_cut,
    )
    if cand_index.size == 0:
        t_end = time.perf_counter()
        return SubgoalDecision(
            status="no_candidates",
            subgoal=None,
            action=None,
            chosen=None,
            timings_ms=_timings(t_start, t_fps, t_graph, t_path, t_end),
            **common,
        )
    cand_phi = pool_phi[cand_index]
    p_raw = prospect(cand_phi, l_sel)
    n_raw = pool_novelty[cand_index]
    k = select_subgoal(p_raw, n_raw, alpha)
    p_norm, n_norm = normalize_unit(p_raw), normalize_unit(n_raw)
    score = (1.0 - alpha) * p_norm + alpha * n_norm
    subgoal = cand_phi[k].copy()
    chosen = ChosenCandidate(
        P=float(p_raw[k]),
        N=float(n_raw[k]),
        P_norm=float(p_norm[k]),
        N_norm=float(n_norm[k]),
        score=float(score[k]),
        index=int(cand_index[k]),
    )
    candidates = (
        CandidateSet(phi=cand_phi, P=p_raw, N=n_raw, score=score, index=cand_index)
        if want_candidates
        else None
    )
    t_end = time.perf_counter()
    return SubgoalDecision(
        status="ok",
        subgoal=subgoal,
        action=subgoal - phi_state,
        chosen=chosen,
        timings_ms=_timings(t_start, t_fps, t_graph, t_path, t_end),
        candidates=candidates,
        **common,
    )


def _timings(t0: float, t_fps: float, t_graph: float, t_path: float, t_end: float) -> dict[str, float]:
    return {
        "fps": 1e3 * (t_fps - t0),
        "graph": 1e3 * (t_graph - t_fps),
        "path": 1e3 * (t_path - t_graph),
        "candidates": 1e3 * (t_end - t_path),
        "total": 1e3 * (t_end - t0),
    }
