"""The networks of φ, RND and V and what they compute, without any training state (issue 9).

The planner holds these (it only infers, from weight bundles); the learners in
:mod:`lesc_core.agent.components` subclass them and add optimisers, targets and losses, so inference is
written once. Every method takes and returns numpy, batched in chunks, with no gradient.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
import torch
from torch import nn

from lesc_core.agent.networks import PHI_DIM, mlp, subgoal_input_dim

__all__ = ["PhiNet", "RNDInput", "RNDNets", "Standardize", "ValueNet", "batched_numpy", "seeded_mlp", "to_tensor"]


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
    """φ: obs → 100 → 100 → 2 (docs/algorithm.md §3.5)."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (100, 100), seed: int = 0,
                 device: str | torch.device = "cpu") -> None:
        self.device = torch.device(device)
        self.net = seeded_mlp([obs_dim, *hidden, PHI_DIM], seed).to(self.device)

    def phi_numpy(self, obs: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """φ(obs): (N, D) → (N, 2) float32."""
        return batched_numpy(self.net, obs, self.device, chunk)


class Standardize(nn.Module):
    """x ↦ clip((x − mean) / std, −clip, clip) with frozen buffers: RND's observation normalisation
    (Burda et al. 2018), here fixed once from the pretraining buffer. Identity until :meth:`fit`."""

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, dim: int, clip: float = 5.0) -> None:
        super().__init__()
        self.clip = clip
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    @torch.no_grad()
    def fit(self, x: np.ndarray) -> None:
        """Set mean and std (floored at 1e-6) from samples x (N, dim)."""
        x64 = np.asarray(x, np.float64)
        self.mean.copy_(torch.as_tensor(x64.mean(0), dtype=torch.float32))
        self.std.copy_(torch.as_tensor(np.maximum(x64.std(0), 1e-6), dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.std).clamp(-self.clip, self.clip)


RNDInput = Literal["obs", "obs_norm", "xy"]


class RNDNets:
    """Random network distillation's fixed target f̄ and predictor f̂, x → 128 → 128 → 128 (docs/algorithm.md §3.6).

    ``input`` says what x is (revision R8): ``"obs"``, the raw observation (D); ``"obs_norm"``, the
    observation standardised per dimension by a :class:`Standardize` first layer of both networks, fitted
    once on the pretraining buffer (:meth:`fit_input`), so its statistics travel in every bundle and
    checkpoint; or ``"xy"``, the achieved goal (2). Callers pass obs and xy; :meth:`features` picks."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (128, 128, 128), seed: int = 0,
                 device: str | torch.device = "cpu", input: RNDInput = "obs") -> None:
        if input not in ("obs", "obs_norm", "xy"):
            raise ValueError(f"RND input must be 'obs', 'obs_norm' or 'xy', got {input!r}")
        self.device = torch.device(device)
        self.input = input
        self.in_dim = 2 if input == "xy" else obs_dim
        self.target = self._net(hidden, seed).to(self.device).requires_grad_(False)
        self.predictor = self._net(hidden, seed + 1).to(self.device)

    def _net(self, hidden: Sequence[int], seed: int) -> nn.Sequential:
        net = seeded_mlp([self.in_dim, *hidden], seed)
        return nn.Sequential(Standardize(self.in_dim), *net) if self.input == "obs_norm" else net

    @property
    def field(self) -> Literal["obs", "xy"]:
        """The stored per-state array RND reads: ``"xy"`` for ``input="xy"``, else ``"obs"``."""
        return "xy" if self.input == "xy" else "obs"

    def features(self, obs: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """RND's input for states with observations obs (N, D) and achieved goals xy (N, 2)."""
        return xy if self.field == "xy" else obs

    def fit_input(self, obs: np.ndarray) -> bool:
        """``obs_norm``: fix both networks' standardisation from observations (N, D); True if it did."""
        if self.input != "obs_norm":
            return False
        for net in (self.target, self.predictor):
            first = net[0]
            assert isinstance(first, Standardize)
            first.fit(obs)
        return True

    @torch.no_grad()
    def errors(self, obs: np.ndarray, chunk: int = 8192) -> np.ndarray:
        """e(s) = ‖f̄(s) − f̂(s)‖₂ for inputs (N, in_dim) → (N,) float32."""
        out = []
        for i in range(0, len(obs), chunk):
            x = to_tensor(obs[i : i + chunk], self.device)
            out.append(torch.linalg.vector_norm(self.target(x) - self.predictor(x), dim=1).cpu().numpy())
        return np.concatenate(out) if out else np.zeros(0, np.float32)


class ValueNet:
    """V(s, g) on obs ⊕ φ(obs) ⊕ g → 256 → 256 → 1, every output clamped to [−1/(1−γ), 0] (docs/algorithm.md §3.7)."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (256, 256), delta: float = 1.0, gamma: float = 0.99,
                 seed: int = 0, device: str | torch.device = "cpu") -> None:
        self.device = torch.device(device)
        self.delta, self.gamma = delta, gamma
        self.v_min = -1.0 / (1.0 - gamma)
        self.net = seeded_mlp([subgoal_input_dim(obs_dim), *hidden, 1], seed).to(self.device)

    @torch.no_grad()
    def value(self, obs: np.ndarray, phi: np.ndarray, goal: np.ndarray, chunk: int = 8192) -> np.ndarray:
        """V(s, g) for obs (B, D), φ(obs) (B, 2), goal (B, 2) in φ-space → (B,) float32 in [−1/(1−γ), 0]."""
        x = np.concatenate([obs, phi, goal], axis=1).astype(np.float32)
        return batched_numpy(self.net, x, self.device, chunk)[:, 0].clip(self.v_min, 0.0)

    def value_fn_for(self, phi_fn: Callable[[np.ndarray], np.ndarray]
                     ) -> Callable[..., np.ndarray]:
        """A planner-facing V: ``fn(obs (B, D), goal (B, 2), phi=None) -> (B,)`` with φ(obs) from ``phi_fn``
        unless the caller already has it (``phi`` (B, 2): the planner's landmarks, whose φ is cached)."""

        def fn(obs: np.ndarray, goal: np.ndarray, phi: np.ndarray | None = None) -> np.ndarray:
            obs = np.asarray(obs, np.float32)
            phi = phi_fn(obs) if phi is None else np.asarray(phi, np.float32)
            return self.value(obs, phi, np.asarray(goal, np.float32))

        return fn
