"""Small torch building blocks shared by every learner (SAC, φ, RND, V)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def mlp(sizes: Sequence[int], activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """A fully connected network ``sizes[0] -> ... -> sizes[-1]`` with ``activation`` between
    layers and a linear output. ``mlp([29, 100, 100, 2])`` is the φ network of docs/algorithm.md §3.5."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


def polyak_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """θ′ ← (1 − τ)·θ′ + τ·θ, in place, without autograd: one ``torch._foreach_lerp_`` over all
    parameters (a private torch API, pinned with torch 2.13.0 and checked in tests/test_sac.py)."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)
