"""The one place that builds a run's networks from its config: both SACs (or the flat one), φ, RND and V as
learners, the planner's inference copies of φ, RND and V, and the actor's numpy copies of π_h, π_l and φ.

Input sizes follow one rule (:func:`~lesc_core.agent.networks.goal_input_dim`,
:func:`~lesc_core.agent.networks.subgoal_input_dim`). Torch's global RNG is drawn in the order the callers
build in, so a seed gives the same initial weights as before this module gathered them. The device is
``cfg.device`` for the learners' networks and batches; actors and the planner always infer on the CPU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lesc_core.agent.components import PhiLearner, RNDLearner, ValueLearner
from lesc_core.agent.inference import NumpyGaussianPolicy, NumpyMLP
from lesc_core.agent.nets import PhiNet, RNDNets, ValueNet
from lesc_core.agent.networks import PHI_DIM, goal_input_dim, mlp, subgoal_input_dim
from lesc_core.agent.sac import SAC, SACConfig
from lesc_core.config import RunConfig


def sac_config(cfg: RunConfig, section: Any, clamp: tuple[float | None, float | None]) -> SACConfig:
    """SACConfig of one config section (``cfg.low``, ``cfg.high`` or ``cfg.flat``)."""
    return SACConfig(hidden=tuple(section.hidden), lr=section.lr, batch_size=section.batch_size, gamma=cfg.gamma,
                     polyak=section.polyak, alpha_init=section.alpha_init, auto_entropy=section.auto_entropy,
                     fixed_alpha=section.fixed_alpha, target_clamp=clamp)


def high_box(cfg: RunConfig) -> np.ndarray:
    """π_h's subgoal action bound, ±``high.action_scale`` per φ dimension, shape (2,)."""
    return np.full(PHI_DIM, cfg.high.action_scale, np.float32)


# ------------------------------------------------------------------ learners (trainable, on cfg.device)
def low_sac(cfg: RunConfig, obs_dim: int, act_low: np.ndarray, act_high: np.ndarray) -> SAC:
    """π_l and its critics: input obs ⊕ φ(obs) ⊕ g (D + 4), env action box, targets ≤ 0 (docs/algorithm.md §3.4)."""
    return SAC(subgoal_input_dim(obs_dim), act_low, act_high, sac_config(cfg, cfg.low, (None, 0.0)),
               device=cfg.device)


def high_sac(cfg: RunConfig, obs_dim: int) -> SAC:
    """π_h: input obs ⊕ g (D + 2), the ±action_scale subgoal box, targets in [−T, 0] (docs/algorithm.md §3.3)."""
    box = high_box(cfg)
    return SAC(goal_input_dim(obs_dim), -box, box, sac_config(cfg, cfg.high, (-float(cfg.horizon()), 0.0)),
               device=cfg.device)


def flat_sac(cfg: RunConfig, obs_dim: int, act_low: np.ndarray, act_high: np.ndarray) -> SAC:
    """The flat-sac baseline: obs ⊕ g → env action (docs/algorithm.md §3.13)."""
    return SAC(goal_input_dim(obs_dim), act_low, act_high, sac_config(cfg, cfg.flat, (None, 0.0)), device=cfg.device)


def phi_learner(cfg: RunConfig, obs_dim: int) -> PhiLearner:
    """φ with its triplet loss (Eq. 9) and the config's R30 / R31 terms (docs/algorithm.md §3.5)."""
    p = cfg.phi
    return PhiLearner(obs_dim, c=cfg.task.c, lr=p.lr, hidden=tuple(p.hidden), form=p.form, batch_size=p.batch_size,
                      reg_pool=p.reg_pool, seed=cfg.seed, device=cfg.device, spread=p.spread, xy_floor=p.xy_floor,
                      xy_floor_ratio=p.xy_floor_ratio)


def rnd_learner(cfg: RunConfig, obs_dim: int) -> RNDLearner:
    """RND's target and predictor (Eq. 5), seeded apart from φ (docs/algorithm.md §3.6)."""
    r = cfg.rnd
    return RNDLearner(obs_dim, hidden=tuple(r.hidden), lr=r.lr, batch_size=r.batch_size, seed=cfg.seed + 1,
                      device=cfg.device, input=r.input)


def value_learner(cfg: RunConfig, obs_dim: int) -> ValueLearner:
    """V(s, g) with its target (Eq. 3, docs/algorithm.md §3.7)."""
    v = cfg.value
    return ValueLearner(obs_dim, hidden=tuple(v.hidden), lr=v.lr, batch_size=v.batch_size, polyak=v.polyak,
                        delta=v.delta, gamma=cfg.gamma, device=cfg.device)


# ------------------------------------------------------------------ inference copies (CPU)
def planner_nets(cfg: RunConfig, obs_dim: int) -> tuple[PhiNet, RNDNets, ValueNet]:
    """The planner's φ, RND and V: networks only, no optimiser, target or training state."""
    return (PhiNet(obs_dim, hidden=tuple(cfg.phi.hidden)),
            RNDNets(obs_dim, hidden=tuple(cfg.rnd.hidden), input=cfg.rnd.input),
            ValueNet(obs_dim, hidden=tuple(cfg.value.hidden), delta=cfg.value.delta, gamma=cfg.gamma))


def numpy_phi(cfg: RunConfig, obs_dim: int) -> NumpyMLP:
    """φ in numpy, (N, D) → (N, 2), filled from a weights bundle."""
    return NumpyMLP(mlp([obs_dim, *cfg.phi.hidden, PHI_DIM]).eval())


@dataclass
class ActorNets:
    """What an actor infers with, in numpy: π_h, π_l and φ, or the flat policy alone."""

    hi_pi: NumpyGaussianPolicy | None = None
    lo_pi: NumpyGaussianPolicy | None = None
    phi: NumpyMLP | None = None
    flat_pi: NumpyGaussianPolicy | None = None


def actor_nets(cfg: RunConfig, obs_dim: int, act_low: np.ndarray, act_high: np.ndarray) -> ActorNets:
    """The actor's numpy policies, filled from weights bundles."""
    if cfg.algo == "flat":
        return ActorNets(flat_pi=NumpyGaussianPolicy(goal_input_dim(obs_dim), act_low, act_high, cfg.flat.hidden))
    box = high_box(cfg)
    return ActorNets(hi_pi=NumpyGaussianPolicy(goal_input_dim(obs_dim), -box, box, cfg.high.hidden),
                     lo_pi=NumpyGaussianPolicy(subgoal_input_dim(obs_dim), act_low, act_high, cfg.low.hidden),
                     phi=numpy_phi(cfg, obs_dim))
