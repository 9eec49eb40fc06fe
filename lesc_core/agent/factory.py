"""One place that builds the trainable SACs of a run from its config (issue 9): shapes, seeds and the
device (``cfg.device``: the learner's networks and batches; actors always infer on the CPU in numpy)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lesc_core.agent.sac import SAC, SACConfig
from lesc_core.config import RunConfig


def sac_config(cfg: RunConfig, section: Any, clamp: tuple[float | None, float | None]) -> SACConfig:
    """SACConfig of one config section (``cfg.low``, ``cfg.high`` or ``cfg.flat``)."""
    return SACConfig(hidden=tuple(section.hidden), lr=section.lr, batch_size=section.batch_size, gamma=cfg.gamma,
                     polyak=section.polyak, alpha_init=section.alpha_init, auto_entropy=section.auto_entropy,
                     fixed_alpha=section.fixed_alpha, target_clamp=clamp)


def low_sac(cfg: RunConfig, obs_dim: int, act_low: np.ndarray, act_high: np.ndarray) -> SAC:
    """π_l and its critics: input obs ⊕ φ(obs) ⊕ g (D + 4), env action box, targets ≤ 0 (docs/algorithm.md §3.4)."""
    return SAC(obs_dim + 4, act_low, act_high, sac_config(cfg, cfg.low, (None, 0.0)), device=cfg.device)


def high_sac(cfg: RunConfig, obs_dim: int) -> SAC:
    """π_h: input obs ⊕ g (D + 2), the ±action_scale subgoal box, targets in [−T, 0] (docs/algorithm.md §3.3)."""
    box = np.full(2, cfg.high.action_scale, np.float32)
    return SAC(obs_dim + 2, -box, box, sac_config(cfg, cfg.high, (-float(cfg.horizon()), 0.0)), device=cfg.device)


def flat_sac(cfg: RunConfig, obs_dim: int, act_low: np.ndarray, act_high: np.ndarray) -> SAC:
    """The flat-sac baseline: obs ⊕ g → env action (docs/algorithm.md §3.13)."""
    return SAC(obs_dim + 2, act_low, act_high, sac_config(cfg, cfg.flat, (None, 0.0)), device=cfg.device)
