"""The networks of φ, RND and V and what they compute, without any training state (issue 9).

The planner holds these (it only infers, from weight bundles); the learners in
:mod:`lesc_core.components` subclass them and add optimisers, targets and losses, so inference is
written once. Every method takes and returns numpy, batched in chunks, with no gradient.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
import torch
from torch import nn

from lesc_core.networks import mlp

__all__ = ["PhiNet", "RNDNets", "ValueNet", "batched_numpy", "seeded_mlp", "to_tensor"]


def seeded_mlp(sizes: Sequence[int], seed: int) -> nn.Sequential:
    """``mlp(sizes)`` with PyTorch default init drawn from ``seed`` (global RNG left untouched)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return mlp(list(sizes))


def to_tensor(x: np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float32), device=device)


@torch.no_grad()
def batched_numpy(net: nn.Module, x: np.ndarray, device: torch.device, chunk: int = 4096) -> np.ndarray:
    """Run ``net`` on (N, ·) numpy in chunks; returns (N, out) float32 numpy."""
    outs = [net(to_tensor(x[i : i + chunk], device)).cpu().numpy() for i in range(0, len(x), chunk)]
    return np.concatenate(outs) if outs else np.zeros((0, net[-1].out_features), np.float32)


class PhiNet:
    """φ: obs → 100 → 100 → 2 (SPEC §3.5)."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (100, 100), seed: int = 0,
                 device: str | torch.device = "cpu") -> None:
        self.device = torch.device(device)
        self.net = seeded_mlp([obs_dim, *hidden, 2], seed).to(self.device)

    def phi_numpy(self, obs: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """φ(obs): (N, D) → (N, 2) float32."""
        return batched_numpy(self.net, obs, self.device, chunk)


class RNDNets:
    """Random network distillation's fixed target f̄ and predictor f̂, x → 128 → 128 → 128 (SPEC §3.6).

    ``input`` says what x is: ``"obs"``, the full observation (D), or ``"xy"``, the achieved goal (2) —
    revision R8 on the Ant tasks, where the observation's joint terms drown the position. Callers pass
    both and :meth:`features` picks."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (128, 128, 128), seed: int = 0,
                 device: str | torch.device = "cpu", input: Literal["obs", "xy"] = "obs") -> None:
        if input not in ("obs", "xy"):
            raise ValueError(f"RND input must be 'obs' or 'xy', got {input!r}")
        self.device = torch.device(device)
        self.input = input
        self.in_dim = obs_dim if input == "obs" else 2
        self.target = seeded_mlp([self.in_dim, *hidden], seed).to(self.device).requires_grad_(False)
        self.predictor = seeded_mlp([self.in_dim, *hidden], seed + 1).to(self.device)

    def features(self, obs: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """RND's input for states with observations obs (N, D) and achieved goals xy (N, 2)."""
        return obs if self.input == "obs" else xy

    @torch.no_grad()
    def errors(self, obs: np.ndarray, chunk: int = 8192) -> np.ndarray:
        """e(s) = ‖f̄(s) − f̂(s)‖₂ for obs (N, D) → (N,) float32."""
        out = []
        for i in range(0, len(obs), chunk):
            x = to_tensor(obs[i : i + chunk], self.device)
            out.append(torch.linalg.vector_norm(self.target(x) - self.predictor(x), dim=1).cpu().numpy())
        return np.concatenate(out) if out else np.zeros(0, np.float32)


class ValueNet:
    """V(s, g) on obs ⊕ φ(obs) ⊕ g → 256 → 256 → 1, every output clamped to [−1/(1−γ), 0] (SPEC §3.7)."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (256, 256), delta: float = 1.0, gamma: float = 0.99,
                 seed: int = 0, device: str | torch.device = "cpu") -> None:
        self.device = torch.device(device)
        self.delta, self.gamma = delta, gamma
        self.v_min = -1.0 / (1.0 - gamma)
        self.net = seeded_mlp([obs_dim + 4, *hidden, 1], seed).to(self.device)

    @torch.no_grad()
    def value(self, obs: np.ndarray, phi: np.ndarray, goal: np.ndarray, chunk: int = 8192) -> np.ndarray:
        """V(s, g) for obs (B, D), φ(obs) (B, 2), goal (B, 2) in φ-space → (B,) float32 in [−1/(1−γ), 0]."""
        x = np.concatenate([obs, phi, goal], axis=1).astype(np.float32)
        return batched_numpy(self.net, x, self.device, chunk)[:, 0].clip(self.v_min, 0.0)

    def value_fn_for(self, phi_fn: Callable[[np.ndarray], np.ndarray]
                     ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """A planner-facing V: ``fn(obs (B, D), goal (B, 2)) -> (B,)`` with φ(obs) from ``phi_fn``."""

        def fn(obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
            obs = np.asarray(obs, np.float32)
            return self.value(obs, phi_fn(obs), np.asarray(goal, np.float32))

        return fn
