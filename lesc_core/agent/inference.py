"""Batch-1 inference in numpy for the actor processes (issue 9).

One observation through a 2×256 MLP is ≈ 0.1 MFLOP; torch spends ~7× that in per-call overhead
(dispatch, autograd bookkeeping, tensor wrapping). These mirrors hold numpy copies of a torch module's
weights, refreshed by ``sync()`` after each weights bundle, and compute the same function
(checked against torch to 1e-5 in tests/test_inference.py).
"""

from __future__ import annotations

import numpy as np
from torch import nn

from lesc_core.agent.sac import LOG_STD_MAX, LOG_STD_MIN, SquashedGaussianActor

__all__ = ["NumpyGaussianPolicy", "NumpyMLP"]


class NumpyMLP:
    """A numpy mirror of an ``mlp()`` (Linear / ReLU / … / Linear) network: (D,) or (B, D) → (…, out)."""

    def __init__(self, module: nn.Sequential) -> None:
        self.module = module
        for i, m in enumerate(module):
            want = nn.Linear if i % 2 == 0 else nn.ReLU
            if not isinstance(m, want):
                raise TypeError(f"layer {i} is {type(m).__name__}, expected {want.__name__} (an mlp() network)")
        self.layers: list[tuple[np.ndarray, np.ndarray]] = []
        self.sync()

    def sync(self) -> None:
        """Copy the module's current weights (call after loading new ones into it)."""
        self.layers = [(m.weight.detach().cpu().numpy().T.copy(), m.bias.detach().cpu().numpy().copy())
                       for m in self.module if isinstance(m, nn.Linear)]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        h = np.asarray(x, dtype=np.float32)
        last = len(self.layers) - 1
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < last:
                np.maximum(h, 0.0, out=h)
        return h


class NumpyGaussianPolicy:
    """The actor's policy: a :class:`SquashedGaussianActor` (``.net``, where weights are loaded) and its
    numpy mirror, which ``act`` uses. Exploration noise comes from a numpy Generator."""

    def __init__(self, in_dim: int, low: np.ndarray, high: np.ndarray, hidden: tuple[int, ...]) -> None:
        self.net = SquashedGaussianActor(in_dim, low, high, hidden).requires_grad_(False).eval()
        self.mlp = NumpyMLP(self.net.net)
        self.A = self.net.act_dim
        self.centre = self.net.centre.numpy().astype(np.float32)
        self.half = self.net.half.numpy().astype(np.float32)

    def sync(self) -> None:
        self.mlp.sync()
        self.centre = self.net.centre.numpy().astype(np.float32)
        self.half = self.net.half.numpy().astype(np.float32)

    def act(self, x: np.ndarray, deterministic: bool, rng: np.random.Generator | None = None,
            eps: np.ndarray | None = None) -> np.ndarray:
        """(in_dim,) → (A,) float32 in env units: centre + half·tanh(μ) when ``deterministic``, else
        centre + half·tanh(μ + σ·ε) with ε ~ N(0, I) from ``rng`` (or the given ``eps``)."""
        out = self.mlp(x)
        mean = out[: self.A]
        if deterministic:
            u = np.tanh(mean)
        else:
            if eps is None:
                eps = (rng or np.random.default_rng()).standard_normal(self.A, dtype=np.float32)
            log_std = np.clip(out[self.A :], LOG_STD_MIN, LOG_STD_MAX)
            u = np.tanh(mean + np.exp(log_std) * eps)
        return (self.centre + self.half * u).astype(np.float32)
