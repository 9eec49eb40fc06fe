"""Losses of the subgoal representation φ (paper Eq. 9, docs/algorithm.md §3.5).

Pure torch functions on batches of 2-D embeddings; the φ network and its training rounds live in
the learner.
"""

from __future__ import annotations

import math
from typing import Literal

import torch

__all__ = ["stability_regulariser", "triplet_loss", "triplet_loss_grad", "xy_floor_grad", "xy_floor_loss"]


def _half_sq(diff: torch.Tensor) -> torch.Tensor:
    """HESS's ½‖Δ‖²: the mean over the embedding dimensions of Δ², shape (B, k) -> (B,)."""
    return diff.pow(2).mean(dim=-1)


def _reduce(per_sample: torch.Tensor, reduction: Literal["mean", "none"]) -> torch.Tensor:
    if reduction == "mean":
        return per_sample.mean()
    if reduction == "none":
        return per_sample
    raise ValueError(f"reduction must be 'mean' or 'none', got {reduction!r}")


def triplet_loss(
    phi_t: torch.Tensor,
    phi_next: torch.Tensor,
    phi_c: torch.Tensor,
    margin: float = 1.0,
    form: Literal["hess", "paper"] = "hess",
    reduction: Literal["mean", "none"] = "mean",
    *,
    zeta: float = math.sqrt(2.0),
) -> torch.Tensor:
    """Slowness triplet loss of φ (paper Eq. 9).

    Paper form (``form="paper"``, margin ζ, default √2):

    .. math::
        L_φ = E[‖φ(s_t) - φ(s_{t+1})‖₂ + max(0, ζ - ‖φ(s_t) - φ(s_{t+c})‖₂)]

    HESS form (``form="hess"``, the default, docs/algorithm.md §3.5), with ½‖Δ‖² the mean over the two
    dimensions of Δ²:

    .. math::
        L_tri = mean_b [½‖φ(s_t) - φ(s_{t+1})‖² + max(0, margin - ½‖φ(s_t) - φ(s_{t+c})‖²)]

    With margin 1 the HESS form pushes c-step-apart states to ‖Δφ‖ ≥ √2.

    Parameters
    ----------
    phi_t, phi_next, phi_c : torch.Tensor, shape (B, 2)
        φ(s_t), φ(s_{t+1}), φ(s_{t+c}).
    margin : float
        Margin of the HESS form (on ½‖Δ‖²).
    form : {"hess", "paper"}
    reduction : {"mean", "none"}
        ``"none"`` returns the per-triplet losses (for prioritised sampling).
    zeta : float
        Margin ζ of the paper form (on the plain norm).

    Returns
    -------
    torch.Tensor
        Scalar, or shape (B,) with ``reduction="none"``.
    """
    if form == "hess":
        pull = _half_sq(phi_t - phi_next)
        push = torch.relu(margin - _half_sq(phi_t - phi_c))
    elif form == "paper":
        pull = torch.linalg.vector_norm(phi_t - phi_next, dim=-1)
        push = torch.relu(zeta - torch.linalg.vector_norm(phi_t - phi_c, dim=-1))
    else:
        raise ValueError(f"form must be 'hess' or 'paper', got {form!r}")
    return _reduce(pull + push, reduction)


def _unit(diff: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(‖Δ‖₂ (B,), Δ/‖Δ‖₂ (B, k)) with 0 where Δ = 0, as autograd differentiates the norm there."""
    norm = torch.linalg.vector_norm(diff, dim=-1)
    return norm, diff / norm.clamp_min(torch.finfo(diff.dtype).tiny)[:, None] * (norm > 0)[:, None]


def triplet_loss_grad(
    phi_t: torch.Tensor, phi_next: torch.Tensor, phi_c: torch.Tensor, margin: float = 1.0,
    form: Literal["hess", "paper"] = "hess", *, zeta: float = math.sqrt(2.0),
) -> tuple[torch.Tensor, torch.Tensor]:
    """The per-triplet losses of :func:`triplet_loss` (B,) and the gradient of their mean with respect to
    (φ(s_t), φ(s_{t+1}), φ(s_{t+c})), stacked as (3B, k) — written out for the analytic φ step (issue 9).

    HESS form, with Δ₁ = φ_t − φ_{t+1}, Δ_c = φ_t − φ_{t+c} and a = [margin − ½‖Δ_c‖² > 0]:
    ∂/∂φ_t = (2Δ₁ − a·2Δ_c)/(kB), ∂/∂φ_{t+1} = −2Δ₁/(kB), ∂/∂φ_{t+c} = a·2Δ_c/(kB).
    Paper form: the same with ∂‖Δ‖/∂Δ = Δ/‖Δ‖ in place of 2Δ/k and a = [ζ − ‖Δ_c‖ > 0]."""
    d1, dc = phi_t - phi_next, phi_t - phi_c
    batch, k = d1.shape
    if form == "hess":
        slack = margin - _half_sq(dc)
        per = _half_sq(d1) + slack.clamp_min(0.0)
        g1, gc = d1 * (2.0 / k), dc * ((slack > 0) * (2.0 / k))[:, None]
    elif form == "paper":
        n1, u1 = _unit(d1)
        nc, uc = _unit(dc)
        slack = zeta - nc
        per = n1 + slack.clamp_min(0.0)
        g1, gc = u1, uc * (slack > 0)[:, None]
    else:
        raise ValueError(f"form must be 'hess' or 'paper', got {form!r}")
    return per, torch.cat([g1 - gc, -g1, gc]) * (1.0 / batch)


def stability_regulariser(
    phi_new: torch.Tensor, phi_old: torch.Tensor, reduction: Literal["mean", "none"] = "mean"
) -> torch.Tensor:
    """HESS's stability regulariser (not in the paper; docs/algorithm.md §3.5): mean_b ½‖φ(s_b) - φ_old(s_b)‖².

    ½‖Δ‖² is the mean over the embedding dimensions of Δ²; ``phi_old`` (φ frozen at round
    start) gets no gradient.

    Parameters
    ----------
    phi_new : torch.Tensor, shape (B, 2)
        Current φ(s_b).
    phi_old : torch.Tensor, shape (B, 2)
        φ_old(s_b).
    reduction : {"mean", "none"}

    Returns
    -------
    torch.Tensor
        Scalar, or shape (B,) with ``reduction="none"``.
    """
    return _reduce(_half_sq(phi_new - phi_old.detach()), reduction)


def _floor_parts(
    phi_a: torch.Tensor, phi_b: torch.Tensor, xy_a: torch.Tensor, xy_b: torch.Tensor, ratio: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(Δφ, ‖Δφ‖, the hinge's slack ρ·κ̂·d_xy − ‖Δφ‖, the normaliser κ̂·mean d_xy) of :func:`xy_floor_loss`."""
    dphi = phi_a - phi_b
    n_phi = torch.linalg.vector_norm(dphi, dim=-1)
    d_xy = torch.linalg.vector_norm(xy_a - xy_b, dim=-1)
    apart = d_xy > 1e-6
    if not bool(apart.any()):
        zero = torch.zeros_like(n_phi)
        return dphi, n_phi, zero - 1.0, torch.ones(())
    kappa = (n_phi.detach()[apart] / d_xy[apart]).median()  # φ-units per metre of a typical pair
    scale = (kappa * d_xy.mean()).clamp_min(1e-12)
    return dphi, n_phi, ratio * kappa * d_xy - n_phi, scale


def xy_floor_loss(
    phi_a: torch.Tensor, phi_b: torch.Tensor, xy_a: torch.Tensor, xy_b: torch.Tensor, ratio: float = 0.5
) -> torch.Tensor:
    """The xy floor (not in the paper; R31): φ may not bring together states the goal space holds
    apart.

    Along the maze, two states are at least their straight-line distance d_xy apart, so a φ that orders states
    by the steps between them keeps ‖Δφ‖ ≥ κ·d_xy, with κ its φ-units per metre. With κ̂ the median of
    ‖Δφ‖/d_xy over the batch's pairs (held constant),

        L = mean_b max(0, ρ·κ̂·d_xy,b − ‖φ(a_b) − φ(b_b)‖) / (κ̂ · mean_b d_xy,b),

    which is zero unless a pair lies closer in φ than ρ times the typical ratio, and does not change when φ is
    scaled. A φ that lays one arm of a maze on another (states metres apart in xy, together in φ) pays it; a
    φ that stretches the maze along its corridors does not.

    Parameters
    ----------
    phi_a, phi_b : torch.Tensor, shape (B, k)
        φ of the two states of each pair.
    xy_a, xy_b : torch.Tensor, shape (B, 2)
        Their achieved goals (xy).
    ratio : float
        ρ, the fraction of the typical ratio below which a pair pays.

    Returns
    -------
    torch.Tensor
        Scalar.
    """
    _, _, slack, scale = _floor_parts(phi_a, phi_b, xy_a, xy_b, ratio)
    return slack.clamp_min(0.0).mean() / scale


def xy_floor_grad(
    phi_a: torch.Tensor, phi_b: torch.Tensor, xy_a: torch.Tensor, xy_b: torch.Tensor, ratio: float = 0.5
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`xy_floor_loss` and its gradient with respect to (φ(a), φ(b)), stacked as (2B, k): for each
    pair with positive slack, ∂/∂φ(a) = −(Δφ/‖Δφ‖)/(B·κ̂·mean d_xy) and ∂/∂φ(b) its negative (κ̂ constant)."""
    dphi, n_phi, slack, scale = _floor_parts(phi_a, phi_b, xy_a, xy_b, ratio)
    active = (slack > 0) & (n_phi > 0)
    unit = dphi / n_phi.clamp_min(1e-12)[:, None] * active[:, None]
    g = unit * (-1.0 / (phi_a.shape[0] * scale))
    return slack.clamp_min(0.0).mean() / scale, torch.cat([g, -g])
