"""One Adam step with the least Python in the way (issue 9).

``torch.optim.Adam(fused=True).step()`` spends about as long in Python (hooks, grouping tensors by device
and dtype, reading ``param.grad``) as its fused kernel needs for our small networks. :func:`adam_step`
keeps the optimiser as the owner of the state — so ``state_dict`` / ``load_state_dict`` and every
checkpoint are unchanged — and, once that state exists, updates it with the same kernel the optimiser
would call, ``torch._fused_adam_``, on gradients passed in directly (no ``.grad`` writes, no
``zero_grad``). The first step of an optimiser, and any optimiser this fast path does not cover
(amsgrad, weight decay, several parameter groups, non-fused, a non-CPU device), go through ``step()``.

``torch._fused_adam_`` is private: torch is pinned (``torch==2.13.0``) and
``tests/test_optim.py`` checks this path against ``Adam.step()`` bit for bit, so an upgrade that
changes the kernel's signature or numerics fails there first.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

__all__ = ["LEAN_ADAM", "adam_step", "grad_step"]

LEAN_ADAM = True
"""Module switch for the fast path (benchmarks and the equivalence test turn it off)."""

_ONE = torch.tensor(1.0)  # the step increment (Adam's CPU step counters are float32 scalars)


def _fast_path_applies(optim: torch.optim.Optimizer, params: Sequence[torch.Tensor]) -> bool:
    if not isinstance(optim, torch.optim.Adam) or len(optim.param_groups) != 1:
        return False
    g = optim.param_groups[0]
    if not g.get("fused") or g["amsgrad"] or g["weight_decay"] or g["maximize"] or g["differentiable"]:
        return False
    if g.get("decoupled_weight_decay") or isinstance(g["lr"], torch.Tensor):
        return False
    return all(p.device.type == "cpu" and p in optim.state and "exp_avg" in optim.state[p] for p in params)


def adam_step(optim: torch.optim.Optimizer, params: Sequence[torch.Tensor], grads: Sequence[torch.Tensor]) -> None:
    """Apply ``grads`` to ``params`` (exactly ``optim``'s parameters, in its order) as ``optim.step()`` would."""
    if not (LEAN_ADAM and _fast_path_applies(optim, params)):
        for p, grad in zip(params, grads, strict=True):
            p.grad = grad
        optim.step()
        return
    g = optim.param_groups[0]
    state = optim.state
    steps = [state[p]["step"] for p in params]
    torch._foreach_add_(steps, [_ONE] * len(steps))  # a tensor list: ≈ 4× faster than the scalar overload here
    beta1, beta2 = g["betas"]
    torch._fused_adam_(
        list(params), list(grads), [state[p]["exp_avg"] for p in params], [state[p]["exp_avg_sq"] for p in params],
        [], steps, amsgrad=False, lr=float(g["lr"]), beta1=float(beta1), beta2=float(beta2), weight_decay=0.0,
        eps=float(g["eps"]), maximize=False, grad_scale=None, found_inf=None,
    )


def grad_step(optim: torch.optim.Optimizer, loss: torch.Tensor, params: Sequence[torch.Tensor] | None = None) -> None:
    """One optimiser step on ∂loss/∂params, computed for ``params`` alone (default: the optimiser's own
    parameters), so nothing else accumulates a gradient and no ``zero_grad`` is needed."""
    params = list(optim.param_groups[0]["params"] if params is None else params)
    adam_step(optim, params, torch.autograd.grad(loss, params))
