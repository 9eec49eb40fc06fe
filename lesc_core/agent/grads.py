"""Hand-derived gradients for ReLU MLPs and the SAC losses (issue 9): the learners' steps without autograd.

At our shapes (batch 128, 2×256 hidden) autograd's bookkeeping costs about a sixth of an update on a CPU
core: the graph nodes, the saved tensors, one gradient for every tensor that needs one. The chain rule
of the SAC losses (and of V's and RND's MSE) is short enough to write out, so these functions compute
exactly the gradients ``torch.autograd.grad`` would (``tests/test_grads.py`` checks them against it, and
whole updates against the autograd ones) with only the matmuls and the elementwise terms they consist of.

Notation. An MLP layer k computes ``z_k = h_{k−1} W_kᵀ + b_k`` (actor, ``nn.Linear`` layout, W (out, in))
or ``z_k = h_{k−1} W_k + b_k`` per critic (`TwinQ`, W (n, in, out)); ``h_k = relu(z_k)`` except on the
output layer. Backward, with ``d_k = ∂L/∂z_k``:

    ∂L/∂W_k = d_kᵀ h_{k−1}  (actor)   or  h_{k−1}ᵀ d_k  (critics)        ∂L/∂b_k = Σ_batch d_k
    d_{k−1} = (d_k W_k) ⊙ [h_{k−1} > 0]  (actor)   or  (d_k W_kᵀ) ⊙ [h_{k−1} > 0]  (critics)

Eq. 1 (critic loss ½ Σ_i mean_b (Q_i − y)²): ∂L/∂Q_ib = (Q_ib − y_b) / B.

Eq. 2 (policy loss mean_b(α·log π(u_b|s_b) − min_i Q_i(s_b, u_b))), with x = μ + σ·ε, u = tanh x,
log π(u|s) = Σ_j [−½ε_j² − log σ_j − ½ log 2π − log(1 − u_j²)] and ε held fixed (reparameterised):

    ∂ log π / ∂x = 2u        ∂ log π / ∂ log σ (direct) = −1        ∂x/∂μ = 1        ∂x/∂ log σ = σ·ε
    ∂L/∂x       = (α·2u − ∂Q_{i*}/∂u ⊙ (1 − u²)) / B          (i* = the critic that is the minimum)
    ∂L/∂μ       = ∂L/∂x                ∂L/∂ log σ = (∂L/∂x ⊙ σ·ε − α/B) ⊙ [log σ inside its clamp]

Only the minimum critic of each sample carries ∂Q/∂u, so its backward runs on that critic's rows alone
(half the matmul work of differentiating both). Every function is pure: tensors in, tensors out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

_relu_grad = torch.ops.aten.threshold_backward  # g ⊙ [h > 0], one kernel (what autograd's ReLU uses)
_LOG2 = math.log(2.0)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)

Layers = Sequence[tuple[torch.Tensor, torch.Tensor]]


def split_mlp(net: nn.Sequential) -> tuple[nn.Sequential, list[tuple[torch.Tensor, torch.Tensor]]]:
    """A network as (its parameter-free input modules, its ``nn.Linear`` layers with ReLU between), e.g.
    RND's ``Standardize`` + MLP; raises ValueError for any other layout (use autograd for those)."""
    mods = list(net)
    first = next((i for i, m in enumerate(mods) if isinstance(m, nn.Linear)), len(mods))
    pre, body = nn.Sequential(*mods[:first]), mods[first:]
    pattern = all(isinstance(m, nn.Linear if i % 2 == 0 else nn.ReLU) for i, m in enumerate(body))
    if not body or len(body) % 2 == 0 or not pattern or any(True for _ in pre.parameters()):
        raise ValueError(f"not a frozen-input ReLU MLP: {net}")
    return pre, [(m.weight, m.bias) for m in body[::2]]


def mse_grads(layers: Layers, x: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor,
                                                                                 list[torch.Tensor]]:
    """mean((f(x) − target)²) over every element, for the MLP f = ``layers``: (loss, f(x), parameter
    gradients). ∂L/∂f(x) = 2(f(x) − target) / numel."""
    acts = mlp_forward(layers, x)
    err = acts[-1] - target
    loss = err.pow(2).mean()
    return loss, acts[-1], mlp_backward(layers, acts[:-1], err.mul_(2.0 / err.numel()))


def mlp_forward(layers: Layers, x: torch.Tensor) -> list[torch.Tensor]:
    """``nn.Linear`` layers (W (out, in), b (out,)) with ReLU between: returns [x, h_1, …, output]."""
    acts = [x]
    for k, (w, b) in enumerate(layers):
        z = torch.addmm(b, acts[-1], w.t())
        acts.append(z.relu_() if k < len(layers) - 1 else z)
    return acts


def mlp_backward(layers: Layers, acts: Sequence[torch.Tensor], d_out: torch.Tensor) -> list[torch.Tensor]:
    """Parameter gradients [∂W_1, ∂b_1, …] of a loss with ∂L/∂output = ``d_out`` (B, out)."""
    grads: list[torch.Tensor] = []
    d = d_out
    for k in range(len(layers) - 1, -1, -1):
        w = layers[k][0]
        grads += [d.sum(0), d.t().mm(acts[k])]  # reversed below: (∂W_k, ∂b_k)
        if k > 0:
            d = _relu_grad(d.mm(w), acts[k], 0)
    return grads[::-1]


def twin_forward(weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor],
                 x: torch.Tensor) -> list[torch.Tensor]:
    """`TwinQ` on x (B, in): returns [x, h_1 (n, B, H), …, Q (n, B, 1)]."""
    acts = [x]
    h = x.expand(weights[0].shape[0], *x.shape)
    last = len(weights) - 1
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        if w.shape[2] == 1:  # a single output: (1, H)·hᵀ is ≈ 4× faster than the N = 1 baddbmm h·w
            h = torch.baddbmm(b, w.transpose(1, 2), h.transpose(1, 2)).transpose(1, 2)
        else:
            h = torch.baddbmm(b, h, w)
        if k < last:
            h = h.relu_()
        acts.append(h)
    return acts


def twin_param_grads(weights: Sequence[torch.Tensor], acts: Sequence[torch.Tensor],
                     d_q: torch.Tensor) -> list[torch.Tensor]:
    """[∂W_1, …, ∂W_L, ∂b_1, …, ∂b_L] (`TwinQ.parameters()` order) for ∂L/∂Q = ``d_q`` (n, B, 1)."""
    gw: list[torch.Tensor] = [torch.empty(0)] * len(weights)
    gb: list[torch.Tensor] = [torch.empty(0)] * len(weights)
    d = d_q
    for k in range(len(weights) - 1, -1, -1):
        gb[k] = d.sum(1, keepdim=True)
        if k == 0:  # the input x (B, in) is shared by the critics
            gw[k] = torch.matmul(acts[0].t(), d)
        elif d.shape[2] == 1:  # a single output: dᵀh and d·wᵀ as one row / a broadcast product (N = 1 bmm is slow)
            gw[k] = torch.bmm(d.transpose(1, 2), acts[k]).transpose(1, 2)
            d = _relu_grad(d * weights[k].transpose(1, 2), acts[k], 0)
        else:
            gw[k] = torch.bmm(acts[k].transpose(1, 2), d)
            d = _relu_grad(torch.bmm(d, weights[k].transpose(1, 2)), acts[k], 0)
    return gw + gb


def twin_min_input_grad(weights: Sequence[torch.Tensor], acts: Sequence[torch.Tensor], which: torch.Tensor,
                        cols: slice) -> torch.Tensor:
    """∂ Q_{which_b}(x_b) / ∂x_b[cols] for each sample b (B, |cols|): the gradient of min_i Q_i at the
    critic ``which`` (B,) that attains it. Each critic's backward runs on its own rows only."""
    batch = acts[0].shape[0]
    first = weights[0][:, cols, :]  # (n, |cols|, H)
    out = acts[0].new_zeros(batch, first.shape[1])
    for i in range(weights[0].shape[0]):
        rows = (which == i).nonzero().squeeze(1)
        if rows.numel() == 0:
            continue
        d = weights[-1][i].t().expand(rows.numel(), -1)  # ∂Q/∂h_{L−1} (|rows|, H)
        for k in range(len(weights) - 1, 0, -1):
            d = _relu_grad(d, acts[k][i].index_select(0, rows), 0)
            d = d.mm(first[i].t()) if k == 1 else d.mm(weights[k - 1][i].t())
        out.index_copy_(0, rows, d)
    return out


def squashed_sample(out: torch.Tensor, eps: torch.Tensor, log_std_min: float, log_std_max: float
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """From the actor's raw output (B, 2A) and noise ε (B, A): u = tanh(μ + σε), log π(u) (B,), σ and the
    clamp mask of log σ — what `SquashedGaussianActor.sample` computes, plus what the backward needs."""
    act_dim = out.shape[1] // 2
    mean, raw = out[:, :act_dim], out[:, act_dim:]
    log_std = raw.clamp(log_std_min, log_std_max)
    std = log_std.exp()
    x = mean + std * eps
    u = torch.tanh(x)
    log_gauss = -0.5 * eps.pow(2) - log_std - _HALF_LOG_2PI
    log_jac = 2.0 * (_LOG2 - x - F.softplus(-2.0 * x))
    inside = (raw >= log_std_min) & (raw <= log_std_max)
    return u, (log_gauss - log_jac).sum(-1), std, inside


def policy_output_grad(u: torch.Tensor, std: torch.Tensor, eps: torch.Tensor, inside: torch.Tensor,
                       dq_du: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """∂L_π/∂(μ, raw log σ) (B, 2A) of Eq. 2 from ∂ min Q/∂u (B, A) — see the module docstring."""
    batch = u.shape[0]
    d_x = (u * (2.0 / batch)) * alpha - dq_du * (1.0 - u * u) * (1.0 / batch)
    d_log_std = (d_x * std * eps - alpha / batch) * inside
    return torch.cat([d_x, d_log_std], 1)
