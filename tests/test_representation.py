"""Triplet loss (Eq. 9, HESS and paper forms) and the stability regulariser."""

import math

import pytest
import torch

from lesc_core.agent.representation import stability_regulariser, triplet_loss, xy_floor_grad, xy_floor_loss


def test_hess_form_zero_case():
    phi_t = torch.tensor([[0.0, 0.0], [1.0, -2.0]])
    # ‖Δ‖ = √2 exactly and farther
    phi_c = phi_t + torch.tensor([[1.0, 1.0], [3.0, 0.0]])
    assert triplet_loss(phi_t, phi_t.clone(), phi_c).item() == pytest.approx(0.0, abs=1e-7)


def test_hess_form_hand_computed():
    phi_t = torch.tensor([[0.0, 0.0]])
    phi_next = torch.tensor([[1.0, 0.0]])  # ½‖Δ‖² = mean(1, 0) = 0.5
    phi_c = torch.tensor([[1.0, 0.0]])  # push = max(0, 1 - 0.5) = 0.5
    assert triplet_loss(phi_t, phi_next, phi_c).item() == pytest.approx(1.0)
    assert triplet_loss(phi_t, phi_next, phi_c, margin=2.0).item() == pytest.approx(2.0)


def test_paper_form_hand_computed():
    phi_t = torch.zeros(2, 2)
    phi_next = torch.tensor([[3.0, 4.0], [0.0, 0.0]])
    phi_c = torch.tensor([[1.0, 0.0], [2.0, 0.0]])
    per = triplet_loss(phi_t, phi_next, phi_c, form="paper", reduction="none")
    torch.testing.assert_close(per, torch.tensor([5.0 + math.sqrt(2.0) - 1.0, 0.0]))
    assert triplet_loss(phi_t, phi_next, phi_c, form="paper").item() == pytest.approx(per.mean().item())
    assert triplet_loss(phi_t, phi_next, phi_c, form="paper", zeta=1.0, reduction="none")[0].item() == (
        pytest.approx(5.0)
    )


def test_reduction_none_shape_and_mean():
    g = torch.Generator().manual_seed(0)
    a, b, c = (torch.randn(7, 2, generator=g) for _ in range(3))
    per = triplet_loss(a, b, c, reduction="none")
    assert per.shape == (7,)
    assert triplet_loss(a, b, c).item() == pytest.approx(per.mean().item())


def test_gradient_direction():
    phi_t = torch.zeros(1, 2)
    phi_next = torch.tensor([[0.5, 0.0]], requires_grad=True)
    phi_c = torch.tensor([[0.5, 0.0]], requires_grad=True)  # inside the margin
    for form in ("hess", "paper"):
        phi_next.grad = phi_c.grad = None
        triplet_loss(phi_t, phi_next, phi_c, form=form).backward()
        # descending the loss pulls φ(s_{t+1}) towards φ(s_t) and pushes φ(s_{t+c}) away
        assert phi_next.grad[0, 0] > 0 and phi_c.grad[0, 0] < 0


def test_bad_arguments():
    x = torch.zeros(1, 2)
    with pytest.raises(ValueError):
        triplet_loss(x, x, x, form="lesson")
    with pytest.raises(ValueError):
        triplet_loss(x, x, x, reduction="sum")


def test_stability_regulariser():
    new = torch.tensor([[1.0, 1.0], [0.0, 2.0]], requires_grad=True)
    old = torch.tensor([[0.0, 1.0], [0.0, 0.0]], requires_grad=True)
    loss = stability_regulariser(new, old)
    assert loss.item() == pytest.approx((0.5 + 2.0) / 2)
    loss.backward()
    assert old.grad is None and new.grad is not None
    assert stability_regulariser(new, new).item() == 0.0


def _u_maze(n: int = 64) -> torch.Tensor:
    """xy of states along a U: up the left arm, across the top, down the right arm (arms 4 apart)."""
    s = torch.linspace(0, 3, n)
    left = torch.stack([torch.zeros(n), s * 3], 1)
    top = torch.stack([s * 4 / 3, torch.full((n,), 9.0)], 1)
    right = torch.stack([torch.full((n,), 4.0), 9 - s * 3], 1)
    return torch.cat([left, top, right])


def test_xy_floor_pays_for_a_fold_not_for_a_stretch():
    xy = _u_maze()
    n = xy.shape[0] // 3
    along = torch.arange(xy.shape[0], dtype=torch.float32) * (9.0 / n)  # distance along the corridor
    stretched = torch.stack([along, torch.zeros_like(along)], 1) * 3.0  # φ ∝ distance along the maze
    folded = stretched.clone()
    folded[2 * n :] = stretched[:n].flip(0)  # the right arm laid on the left one
    i = torch.randperm(xy.shape[0], generator=torch.Generator().manual_seed(0))
    pair = (i, i.roll(1))
    for phi in (stretched, xy * 2.0):  # the corridor's own order, and φ = xy scaled
        assert xy_floor_loss(phi[pair[0]], phi[pair[1]], xy[pair[0]], xy[pair[1]]) == 0.0
    fold = xy_floor_loss(folded[pair[0]], folded[pair[1]], xy[pair[0]], xy[pair[1]])
    assert fold > 0.01
    # scale-free: the same φ ten times larger pays the same
    big = xy_floor_loss(10 * folded[pair[0]], 10 * folded[pair[1]], xy[pair[0]], xy[pair[1]])
    assert big.item() == pytest.approx(fold.item(), rel=1e-5)


def test_xy_floor_gradient_matches_autograd():
    torch.manual_seed(3)
    a, b = torch.randn(40, 2), torch.randn(40, 2)
    xy_a, xy_b = torch.randn(40, 2) * 3, torch.randn(40, 2) * 3
    xy_b[0] = xy_a[0]  # a pair at one place: it never pays
    pa, pb = a.clone().requires_grad_(True), b.clone().requires_grad_(True)
    want = xy_floor_loss(pa, pb, xy_a, xy_b, ratio=0.8)
    ga, gb = torch.autograd.grad(want, [pa, pb])
    loss, got = xy_floor_grad(a, b, xy_a, xy_b, ratio=0.8)
    assert loss.item() == pytest.approx(want.item())
    assert want.item() > 0
    torch.testing.assert_close(got, torch.cat([ga, gb]), rtol=1e-5, atol=1e-7)
