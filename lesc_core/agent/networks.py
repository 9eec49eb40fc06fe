"""Small torch building blocks shared by every learner (SAC, φ, RND, V)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

PHI_DIM = 2
"""φ maps an observation to the 2-dim latent subgoal space (docs/algorithm.md §3.5)."""


def goal_input_dim(obs_dim: int) -> int:
    """obs ⊕ g (D + 2): π_h and the flat SAC (docs/algorithm.md §3.3, §3.13)."""
    return obs_dim + 2


def subgoal_input_dim(obs_dim: int) -> int:
    """obs ⊕ φ(obs) ⊕ g in φ-space (D + 2 + 2): π_l and V(s, g) (docs/algorithm.md §3.4, §3.7)."""
    return obs_dim + PHI_DIM + 2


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
