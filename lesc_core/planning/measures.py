"""Subgoal measures of LESC: prospect, discounted novelty, the balance coefficient and Eq. 8.

Everything here is pure numpy and lives in the learned 2-D goal space φ (docs/algorithm.md §3.6, §3.9).
Signs follow the paper: both measures are *maximised* (prospect is a negative distance,
novelty a positive RND error), and they are min–max normalised over the candidate set before
they are mixed (docs/algorithm.md §4, pitfall 5).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "balance_coefficient",
    "discounted_novelty",
    "normalize_unit",
    "pool_novelty_from_errors",
    "prospect",
    "select_subgoal",
]


def balance_coefficient(v_state_to_landmark: float, tau: float) -> float:
    """State-specific balance coefficient α (paper Eq. 7).

    .. math::
        α = -V(s_t, l_{sel}) / τ   if V(s_t, l_{sel}) ≥ -τ,   else 1

    Parameters
    ----------
    v_state_to_landmark : float
        V(s_t, l_sel), on the clamped [-1/(1-γ), 0] scale.
    tau : float
        The clip value τ (> 0), the same one that cuts graph edges.

    Returns
    -------
    float
        α in [0, 1]. A positive V (outside the clamp range) gives 0; V < -τ gives 1.
    """
    if not tau > 0:
        raise ValueError(f"tau must be positive, got {tau}")
    v = float(v_state_to_landmark)
    if np.isnan(v):
        raise ValueError("V(s_t, l_sel) is NaN")
    alpha = -v / tau if v >= -tau else 1.0
    return float(min(max(alpha, 0.0), 1.0))


def prospect(candidates: np.ndarray, landmark: np.ndarray) -> np.ndarray:
    """Prospect of candidate subgoals (paper Eq. 4): P(g_t) = -‖g_t - l_sel‖₂.

    Parameters
    ----------
    candidates : np.ndarray, shape (M, 2)
        Candidate subgoals φ(s) in goal space.
    landmark : np.ndarray, shape (2,)
        The selected landmark l_sel.

    Returns
    -------
    np.ndarray, shape (M,)
        Non-positive prospects; the closest candidate has the largest value.
    """
    candidates = np.asarray(candidates, dtype=np.float64)
    landmark = np.asarray(landmark, dtype=np.float64)
    return -np.linalg.norm(candidates - landmark[None, :], axis=1)


def discounted_novelty(errors: np.ndarray, c: int, gamma: float, normalized: bool = False) -> np.ndarray:
    """Discounted future novelty of every state of one stored episode (paper Eq. 6).

    .. math::
        N(s_i) = \\sum_{j=0}^{J_i} γ^j ‖f̄(s_{i+jc}) - f̂(s_{i+jc})‖₂,   J_i = ⌊(T_e - 1 - i)/c⌋

    An episode of T env steps stores T_e = T + 1 observations s_0 … s_T, so the sum runs over
    i + j·c < T_e and never past s_T (docs/algorithm.md §3.6, pitfall 6). Computed with the backwards
    recursion N_i = e_i + γ·N_{i+c} (N_i = e_i when i + c ≥ T_e), one block of c states at a
    time.

    With ``normalized=True`` it returns the discounted *mean* of the same terms (docs/algorithm.md revision R1),

    .. math::
        N̄(s_i) = N(s_i) / \\sum_{j=0}^{J_i} γ^j,

    which removes the sum's dependence on how many terms a state has left: the plain sum is largest
    near the episode start (Spearman with the step index −0.90 on the Ant), so argmax N steered the
    agent back toward its start.

    Parameters
    ----------
    errors : np.ndarray, shape (T_e,)
        RND errors e(s_i) = ‖f̄(s_i) - f̂(s_i)‖₂ along the episode.
    c : int
        Low-level policy length (the stride of the sum), ≥ 1.
    gamma : float
        Discount γ.
    normalized : bool
        Divide each sum by its own Σ_j γ^j (R1, the default of ``novelty.form = "mean"``).

    Returns
    -------
    np.ndarray, shape (T_e,)
        N(s_i) (or N̄(s_i)) for every i. Late states have fewer terms; that is the formula.
    """
    if c < 1:
        raise ValueError(f"c must be >= 1, got {c}")
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    t_e = e.shape[0]
    if t_e == 0:
        return e.copy()
    n_blocks = -(-t_e // c)  # ceil
    padded = np.zeros(n_blocks * c, dtype=np.float64)
    padded[:t_e] = e
    blocks = padded.reshape(n_blocks, c)  # row b holds states b*c … b*c + c - 1
    out = np.empty_like(blocks)
    out[-1] = blocks[-1]
    for b in range(n_blocks - 2, -1, -1):
        out[b] = blocks[b] + gamma * out[b + 1]
    # Padding entries are zeros, so they add nothing to the sums of real states.
    total = out.reshape(-1)[:t_e]
    if not normalized:
        return total
    n_terms = (t_e - 1 - np.arange(t_e)) // c + 1  # J_i + 1
    weight = (1.0 - gamma ** n_terms) / (1.0 - gamma) if gamma != 1.0 else n_terms.astype(np.float64)
    return total / weight


def pool_novelty_from_errors(errors_per_episode: Sequence[np.ndarray], c: int, gamma: float,
                             normalized: bool = False) -> np.ndarray:
    """Eq. 6 for a pool of episodes, concatenated in episode order.

    Parameters
    ----------
    errors_per_episode : sequence of np.ndarray, each shape (T_e,)
        RND errors of every stored observation, one array per episode.
    c, gamma, normalized : see :func:`discounted_novelty`.

    Returns
    -------
    np.ndarray, shape (sum of T_e,)
        N of every pool state; each episode's sums stay inside that episode.
    """
    parts = [discounted_novelty(e, c, gamma, normalized) for e in errors_per_episode]
    if not parts:
        return np.zeros(0, dtype=np.float64)
    return np.concatenate(parts)


def normalize_unit(x: np.ndarray) -> np.ndarray:
    """Min–max normalisation over the candidate set: x̃ = (x - min x) / (max x - min x).

    Parameters
    ----------
    x : np.ndarray, shape (M,)

    Returns
    -------
    np.ndarray, shape (M,)
        Values in [0, 1]; a constant (or empty) vector maps to zeros (docs/algorithm.md §3.9).
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.size == 0:
        return x.copy()
    lo, hi = float(x.min()), float(x.max())
    if not hi > lo:
        return np.zeros_like(x)
    return np.clip((x - lo) / (hi - lo), 0.0, 1.0)


def select_subgoal(prospect: np.ndarray, novelty: np.ndarray, alpha: float) -> int:
    """Active subgoal selection (paper Eq. 8).

    .. math::
        g_t = \\arg\\max_{φ(s) ∈ C} (1 - α) P̃(φ(s)) + α Ñ(s)

    Parameters
    ----------
    prospect : np.ndarray, shape (M,)
        Raw prospects P of the candidates (Eq. 4).
    novelty : np.ndarray, shape (M,)
        Raw novelties N of the candidates (Eq. 6).
    alpha : float
        Balance coefficient α in [0, 1] (Eq. 7 or a preset's constant).

    Returns
    -------
    int
        Index into the candidate arrays; ties go to the lowest index.
    """
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
    p_norm = normalize_unit(prospect)
    n_norm = normalize_unit(novelty)
    if p_norm.shape != n_norm.shape:
        raise ValueError(f"prospect {p_norm.shape} and novelty {n_norm.shape} differ in shape")
    if p_norm.size == 0:
        raise ValueError("select_subgoal needs at least one candidate")
    score = (1.0 - alpha) * p_norm + alpha * n_norm
    return int(np.argmax(score))  # np.argmax returns the first maximum
