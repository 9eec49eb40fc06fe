"""What one exploratory decision takes and gives (the types of :func:`~lesc_core.planning.planner_core.plan_subgoal`).

Inputs: :class:`PlanSettings` (one run's tuning knobs), :class:`PlanQuery` (s_t and φ(g)), :class:`PlanPool` (the
buffer states with their φ and novelty caches) and a :data:`ValueFn`. Output: a :class:`SubgoalDecision` with its
:class:`PathNode` path, :class:`ChosenCandidate` and, on request, the whole :class:`CandidateSet`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from lesc_core.planning.landmarks import LSelRule
from lesc_core.planning.reach import ReachIndex

if TYPE_CHECKING:
    from lesc_core.config import RunConfig

__all__ = [
    "CandidateSet",
    "ChosenCandidate",
    "PathNode",
    "PlanPool",
    "PlanQuery",
    "PlanSettings",
    "SubgoalDecision",
    "ValueFn",
]

ValueFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""V(s, g): states (B, D), goals (B, 2) and φ(states) (B, 2), passed in because the planner has it cached
(the V network's input is obs ⊕ φ(obs) ⊕ g) -> values (B,), clamped to [-1/(1-γ), 0]."""


@dataclass(frozen=True)
class PlanSettings:
    """The tuning knobs of an exploratory decision (one run's settings; :meth:`from_config`).

    Attributes
    ----------
    tau : float
        Edge cut on -V and scale of α (Algorithm 1, Eq. 7).
    n_cov : int
        Number of landmarks.
    n_draw : int
        n, pool states drawn for FPS.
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
    l_sel_rule : {"nearest", "farthest_reachable"}
        Which path node is l_sel (:data:`~lesc_core.planning.landmarks.LSelRule`; Algorithm 1's is "nearest").
    reach_candidates : bool
        R22 for the candidates too (with a pool that has a reach index): keep only those whose place the pool has
        reached from s_t's.
    """

    tau: float
    n_cov: int
    n_draw: int = 1000
    n_candidates: int = 1000
    r_g: float = 20.0
    r_min: float = 0.0
    alpha_mode: Literal["state", "fixed"] = "state"
    fixed_alpha: float | None = None
    l_sel_rule: LSelRule = "nearest"
    reach_candidates: bool = False

    def __post_init__(self) -> None:
        if self.alpha_mode == "fixed":
            if self.fixed_alpha is None or not 0.0 <= self.fixed_alpha <= 1.0:
                raise ValueError(f"alpha_mode='fixed' needs fixed_alpha in [0, 1], got {self.fixed_alpha}")
        elif self.alpha_mode != "state":
            raise ValueError(f"alpha_mode must be 'state' or 'fixed', got {self.alpha_mode!r}")

    @classmethod
    def from_config(cls, cfg: RunConfig) -> PlanSettings:
        """The settings of ``cfg``: ``plan.*``, ``task.n_cov / r_g / r_min`` and ``explore.alpha_mode /
        fixed_alpha`` (the latter only under ``alpha_mode = fixed``)."""
        fixed = cfg.explore.alpha_mode == "fixed"
        return cls(
            tau=cfg.plan.tau,
            n_cov=cfg.task.n_cov,
            n_draw=cfg.plan.n_draw,
            n_candidates=cfg.plan.n_candidates,
            r_g=cfg.task.r_g,
            r_min=cfg.task.r_min,
            alpha_mode=cfg.explore.alpha_mode,
            fixed_alpha=cfg.explore.fixed_alpha if fixed else None,
            l_sel_rule=cfg.plan.l_sel,
            reach_candidates=cfg.plan.reach_candidates,
        )


@dataclass(frozen=True)
class PlanQuery:
    """What one decision is about: s_t and g, in the planner's φ.

    Attributes
    ----------
    obs : np.ndarray, shape (D,)
        s_t.
    phi : np.ndarray, shape (2,), float64
        φ(s_t).
    goal_phi : np.ndarray, shape (2,), float64
        φ(g), computed by the caller (algorithm.md §3.8 step 3).
    xy, goal_xy : np.ndarray, shape (2,), optional
        The places of s_t and g, metres; needed when the pool has a reach index (R22).
    want_candidates : bool
        Also return the whole candidate set.
    count_reach_cut : bool
        Also evaluate V on the untravelled pairs, to count the edges within τ that R22 cut (``reach_cut``);
        otherwise V is evaluated only where the pool has travelled (the same decision, fewer V rows).
    """

    obs: np.ndarray
    phi: np.ndarray
    goal_phi: np.ndarray
    xy: np.ndarray | None = None
    goal_xy: np.ndarray | None = None
    want_candidates: bool = False
    count_reach_cut: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "obs", np.asarray(self.obs).reshape(-1))
        object.__setattr__(self, "phi", np.asarray(self.phi, dtype=np.float64).reshape(2))
        object.__setattr__(self, "goal_phi", np.asarray(self.goal_phi, dtype=np.float64).reshape(2))
        if self.xy is not None:
            object.__setattr__(self, "xy", np.asarray(self.xy).reshape(2))
        if self.goal_xy is not None:
            object.__setattr__(self, "goal_xy", np.asarray(self.goal_xy).reshape(2))


@dataclass(frozen=True)
class PlanPool:
    """The pool the planner draws landmarks and candidates from, with its caches.

    Attributes
    ----------
    obs : np.ndarray, shape (P, D)
        Pool states.
    phi : np.ndarray, shape (P, 2), float64
        φ of every pool state (current φ version).
    novelty : np.ndarray, shape (P,), float64
        N of every pool state (Eq. 6, current RND version).
    xy : np.ndarray, shape (P, 2), optional
        Places of the pool states, metres; needed with ``reach``.
    reach : ReachIndex, optional
        R22: keep an edge only if the pool has travelled it too (s_t's place widened by one cell, as s_t is not
        in the pool).
    """

    obs: np.ndarray
    phi: np.ndarray
    novelty: np.ndarray
    xy: np.ndarray | None = None
    reach: ReachIndex | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "obs", np.asarray(self.obs))
        object.__setattr__(self, "phi", np.asarray(self.phi, dtype=np.float64))
        object.__setattr__(self, "novelty", np.asarray(self.novelty, dtype=np.float64).reshape(-1))
        if self.xy is not None:
            object.__setattr__(self, "xy", np.asarray(self.xy))
        if self.phi.shape != (self.size, 2) or self.novelty.shape != (self.size,):
            raise ValueError(
                f"pool shapes disagree: obs {self.obs.shape}, phi {self.phi.shape}, novelty {self.novelty.shape}"
            )

    @property
    def size(self) -> int:
        """P, the number of pool states."""
        return int(self.obs.shape[0])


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
    """Everything one exploratory decision produced (the body of algorithm.md §5.7's SelectReply).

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
