"""Soft Actor-Critic (docs/algorithm.md §3.3, §3.4, §3.13 `flat-sac`), one implementation for every level.
(Past 400 lines: the update is written twice, with hand-derived gradients and through autograd, so that
each checks the other.)

Paper Eq. 1 (soft value loss) and Eq. 2 (policy loss), written the standard way (docs/algorithm.md §4 pitfall 29):

    y      = r + γ·m·(min_i Q′_i(s′, a′) − α·log π(a′|s′)),   a′ ~ π(·|s′),   y ← clamp(y, *target_clamp)
    L_Q    = E[½ Σ_i (Q_i(s, a) − y)²]                                             (Eq. 1)
    L_π    = E[α·log π(ã|s) − min_i Q_i(s, ã)],   ã ~ π(·|s)  (reparameterised)     (Eq. 2, ×α)
    L_α    = −E[log α · (log π(ã|s) + H̄)]                                     (auto entropy only)

Conventions.
* Actions in the replay and returned by `act` are in env units, inside per-dimension bounds
  [low, high] (possibly asymmetric, pitfall 24). The actor samples u = tanh(x), x ~ N(μ, σ), and maps
  a = centre + half·u with centre = (high + low)/2, half = (high − low)/2.
* The critics see the *normalised* action u = (a − centre)/half ∈ [−1, 1], so ±20 (high level) and
  [−1, 1]×[−0.25, 0.25] (Point) give equally scaled critic inputs.
* `SquashedGaussianActor.log_prob_env` is the density of a in env units (tanh and affine Jacobians).
  By default the losses use the log-density of u instead (the env density plus Σ log half, a constant
  per action space), so "target entropy −|A|" means the same for ±1 and ±16 boxes and the fixed
  α_h = 0.2 bonus does not grow with the ±20 box. `SACConfig.entropy_in_env_units=True` switches to
  the env density (CleanRL's convention).
* None of HESS's DDPG-style low-level tricks (pitfall 17: noise mixing, grad clipping, delayed targets).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from lesc_core.agent import grads as G
from lesc_core.agent.networks import mlp
from lesc_core.agent.optim import adam_step, grad_step

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
_LOG2 = math.log(2.0)
Batch = Mapping[str, torch.Tensor | np.ndarray]


@dataclass
class SACConfig:
    """Hyper-parameters (docs/algorithm.md §3.14). Defaults are the low level; the high level uses
    ``auto_entropy=False, fixed_alpha=0.2, target_clamp=(-T, 0)``."""

    hidden: tuple[int, ...] = (256, 256)
    lr: float = 3e-4
    batch_size: int = 128
    gamma: float = 0.99
    polyak: float = 0.005
    alpha_init: float = 1.0
    auto_entropy: bool = True
    target_entropy: float | None = None  # None → −act_dim
    fixed_alpha: float = 0.2  # used when auto_entropy is False
    target_clamp: tuple[float | None, float | None] = (None, None)
    entropy_in_env_units: bool = False  # False: log π of the normalised action (see module doc)
    analytic_grads: bool = True  # False: the same step through autograd (lesc_core/agent/grads.py, issue 9)


class SquashedGaussianActor(nn.Module):
    """obs → hidden → (μ, log σ ∈ [−20, 2]) → tanh → affine map onto [low, high] per dimension.
    The bounds are buffers, so the module's state dict alone rebuilds it (see `Policy`)."""

    low: torch.Tensor
    high: torch.Tensor

    def __init__(self, obs_dim: int, low: np.ndarray, high: np.ndarray, hidden: tuple[int, ...]) -> None:
        super().__init__()
        low_t = torch.as_tensor(np.asarray(low, dtype=np.float32))
        high_t = torch.as_tensor(np.asarray(high, dtype=np.float32))
        if low_t.ndim != 1 or low_t.shape != high_t.shape or not bool((high_t > low_t).all()):
            raise ValueError(f"bad action bounds low={low}, high={high}")
        self.act_dim = int(low_t.shape[0])
        self.net = mlp([obs_dim, *hidden, 2 * self.act_dim])
        self.register_buffer("low", low_t)
        self.register_buffer("high", high_t)

    @property
    def centre(self) -> torch.Tensor:
        return (self.high + self.low) * 0.5

    @property
    def half(self) -> torch.Tensor:
        return (self.high - self.low) * 0.5

    def dist_params(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def to_env(self, u: torch.Tensor) -> torch.Tensor:
        """Normalised action u ∈ [−1, 1] → env units."""
        return self.centre + self.half * u

    def to_unit(self, a: torch.Tensor) -> torch.Tensor:
        """Env-unit action → normalised u ∈ [−1, 1] (the critic's input)."""
        return (a - self.centre) / self.half

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised draw. Returns (u ∈ (−1, 1), log-density of u), shapes (B, A), (B,)."""
        mean, log_std = self.dist_params(obs)
        std = log_std.exp()
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        x = mean + std * eps
        u = torch.tanh(x)
        # log N(x; μ, σ) with (x − μ)/σ = eps, minus log|du/dx| = log(1 − tanh²x) written stably.
        log_gauss = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)
        log_jac = 2.0 * (_LOG2 - x - F.softplus(-2.0 * x))
        return u, (log_gauss - log_jac).sum(-1)

    def log_prob_env(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """log π(a|s) of an env-unit action (change of variables through tanh and the affine map)."""
        mean, log_std = self.dist_params(obs)
        u = self.to_unit(action).clamp(-1.0 + 1e-6, 1.0 - 1e-6)
        x = torch.atanh(u)
        log_gauss = -0.5 * ((x - mean) / log_std.exp()).pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)
        log_jac = 2.0 * (_LOG2 - x - F.softplus(-2.0 * x))
        return (log_gauss - log_jac).sum(-1) - self.half.log().sum()

    def layers(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """(W (out, in), b) of each ``nn.Linear`` of the network, input first (for `lesc_core.agent.grads`)."""
        return [(m.weight, m.bias) for m in self.net if isinstance(m, nn.Linear)]

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """Evaluation action centre + half·tanh(μ) in env units (e.g. 20·tanh(μ), docs/algorithm.md §3.3)."""
        return self.to_env(torch.tanh(self.dist_params(obs)[0]))


class TwinQ(nn.Module):
    """Two Q networks (s, u) → ℝ evaluated as one batched ensemble: each layer is a single
    ``baddbmm`` over a (2, in, out) weight, so both critics cost one kernel per layer."""

    def __init__(self, in_dim: int, hidden: tuple[int, ...], n: int = 2) -> None:
        super().__init__()
        sizes = [in_dim, *hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default init, per critic
            self.weights.append(nn.Parameter(torch.empty(n, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n, 1, fan_out).uniform_(-bound, bound)))

    def layers(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """The weights (n, in, out) and biases (n, 1, out) of each layer, input first."""
        return list(self.weights), list(self.biases)

    def forward(self, obs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Returns Q of shape (2, B)."""
        x = torch.cat([obs, u], dim=-1)
        h = x.expand(len(self.weights[0]), *x.shape)  # (2, B, in), a view
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = h.relu()
        return h.squeeze(-1)


def _as_tensor(x: torch.Tensor | np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float32, device=device)


def _flatten_optim(prefix: str, opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    out: dict[str, torch.Tensor] = {}
    for idx, state in sorted(opt.state_dict()["state"].items()):
        for key, value in sorted(state.items()):
            out[f"{prefix}.state.{idx}.{key}"] = torch.as_tensor(value).detach().clone()
    return out


def _unflatten_optim(prefix: str, opt: torch.optim.Optimizer, flat: Mapping[str, torch.Tensor]) -> None:
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in flat.items():
        if name.startswith(prefix + ".state."):
            idx, key = name[len(prefix) + 7 :].split(".", 1)
            state.setdefault(int(idx), {})[key] = value.clone()
    opt.load_state_dict({"state": state, "param_groups": opt.state_dict()["param_groups"]})


class SAC:
    """Twin-critic SAC with a tanh-squashed Gaussian actor (docs/algorithm.md §3.3 high level, §3.4 low level,
    §3.13 flat-sac). All randomness (exploration in `act`, a′ and ã in `update`) comes from one
    seeded `torch.Generator` whose state is part of `state_dict`, so a resume is exact."""

    def __init__(
        self,
        obs_dim: int,
        act_low: np.ndarray,
        act_high: np.ndarray,
        config: SACConfig | None = None,
        device: str | torch.device = "cpu",
        seed: int = 0,
    ) -> None:
        self.config = cfg = config or SACConfig()
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        # Initialise from `seed` without touching the caller's global torch RNG.
        with torch.random.fork_rng(devices=[self.device] if self.device.type == "cuda" else []):
            torch.manual_seed(seed)
            self.actor = SquashedGaussianActor(obs_dim, act_low, act_high, cfg.hidden).to(self.device)
            self.critic = TwinQ(obs_dim + self.actor.act_dim, cfg.hidden).to(self.device)
        self.obs_dim, self.act_dim = obs_dim, self.actor.act_dim
        self.critic_target = copy.deepcopy(self.critic)
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.tensor(
            math.log(cfg.alpha_init if cfg.auto_entropy else cfg.fixed_alpha),
            device=self.device,
            requires_grad=cfg.auto_entropy,
        )
        self.target_entropy = float(-self.act_dim if cfg.target_entropy is None else cfg.target_entropy)
        # fused Adam: one kernel per parameter group instead of ~10 foreach ops (≈ 15 % of an update)
        self.actor_optim = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr, fused=True)
        self.critic_optim = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr, fused=True)
        self.alpha_optim = torch.optim.Adam([self.log_alpha], lr=cfg.lr, fused=True) if cfg.auto_entropy else None
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        self.updates = 0
        self.skipped_nonfinite = 0  # updates refused because a loss was NaN/inf
        # log π(u) + this = log π in the units the losses use (0, or −Σ log half for env units).
        self._logp_shift = -float(self.actor.half.log().sum()) if cfg.entropy_in_env_units else 0.0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.exp())

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Env-unit action(s) float32 for obs of shape (D,) or (B, D)."""
        return _act(self.actor, obs, deterministic, self.generator, self.device)

    @torch.no_grad()
    def soft_target(self, reward: torch.Tensor, next_obs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Eq. 1 target y = r + γ·m·(min_i Q′_i(s′, a′) − α·log π(a′|s′)), a′ ~ π(·|s′), clamped to
        `target_clamp` (high level [−T, 0], low level ≤ 0). Consumes the generator (draws a′)."""
        next_u, next_logp = self.actor.sample(next_obs, self.generator)
        next_q = self.critic_target(next_obs, next_u).min(0).values
        return self._target(reward, mask, next_q, next_logp, self.log_alpha.detach().exp())

    def update(self, batch: Batch, stats: bool = True) -> dict[str, float]:
        """One gradient step on the critics (Eq. 1), then the actor (Eq. 2, against the updated
        critics) and α, then a polyak step of Q′. ``batch``: obs (B, D), action (B, A) in env units,
        reward (B,), next_obs (B, D), mask (B,) (1 = bootstrap); extra keys are ignored. Returns
        q_loss, pi_loss, alpha (used this step), entropy (−mean log π, loss units), q_mean, or {} with
        ``stats=False`` (no device-to-host copy).

        The lean form of the step (issue 9): each loss is differentiated with ``torch.autograd.grad``
        with respect to its own parameters only, so there is no ``zero_grad``, no ``requires_grad``
        toggling of the critic for the policy loss, and no critic-weight gradients are computed in the
        policy pass; the optimisers are fused Adam; Q′ moves by one ``_foreach_lerp_``. By default
        (``analytic_grads``) the gradients are not taken by autograd at all but written out
        (`lesc_core.agent.grads`), the same numbers at ≈ 1.2× the speed; the random draws are the same."""
        dev = self.device
        obs, action = _as_tensor(batch["obs"], dev), _as_tensor(batch["action"], dev)
        reward, mask = _as_tensor(batch["reward"], dev).view(-1), _as_tensor(batch["mask"], dev).view(-1)
        next_obs = _as_tensor(batch["next_obs"], dev)
        step = self._update_analytic if self.config.analytic_grads else self._update_autograd
        out = step(obs, action, reward, next_obs, mask)
        if out is None:
            self.skipped_nonfinite += 1
            return {"skipped_nonfinite": 1.0}
        self.updates += 1
        if not stats:
            return {}
        return dict(zip(("q_loss", "pi_loss", "alpha", "entropy", "q_mean"), torch.stack(out).tolist(), strict=True))

    def _target(self, reward: torch.Tensor, mask: torch.Tensor, next_q: torch.Tensor, next_logp: torch.Tensor,
                alpha: torch.Tensor) -> torch.Tensor:
        """Eq. 1's y from min_i Q′_i(s′, a′) and log π(a′|s′), clamped to `target_clamp`."""
        cfg = self.config
        y = reward + cfg.gamma * mask * (next_q - alpha * (next_logp + self._logp_shift))
        lo, hi = cfg.target_clamp
        return y if lo is None and hi is None else y.clamp(min=lo, max=hi)

    @torch.no_grad()
    def _update_analytic(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor, next_obs: torch.Tensor,
                         mask: torch.Tensor) -> list[torch.Tensor] | None:
        """The step of `_update_autograd` with the gradients of `lesc_core.agent.grads`. The actor is not
        changed by the critic step, so it runs once on [s′; s] for a′ and ã (ε drawn in the same order)."""
        cfg, n = self.config, obs.shape[0]
        alpha = self.log_alpha.exp()
        layers = self.actor.layers()
        acts = G.mlp_forward(layers, torch.cat([next_obs, obs]))
        next_u, next_logp, _, _ = G.squashed_sample(acts[-1][:n], self._noise(n), LOG_STD_MIN, LOG_STD_MAX)
        target_w, target_b = self.critic_target.layers()
        next_q = G.twin_forward(target_w, target_b, torch.cat([next_obs, next_u], 1))[-1].squeeze(-1).min(0).values
        y = self._target(reward, mask, next_q, next_logp, alpha)

        weights, biases = self.critic.layers()
        q_acts = G.twin_forward(weights, biases, torch.cat([obs, self.actor.to_unit(action)], 1))
        q = q_acts[-1].squeeze(-1)  # (2, B)
        err = q - y
        q_loss = 0.5 * err.pow(2).mean(1).sum()
        if not bool(torch.isfinite(q_loss)):  # never step on a non-finite loss (issue 10)
            return None
        adam_step(self.critic_optim, self._critic_params,
                  G.twin_param_grads(weights, q_acts, err.mul_(1.0 / n).unsqueeze(-1)))

        u, logp, std, inside = G.squashed_sample(acts[-1][n:], eps := self._noise(n), LOG_STD_MIN, LOG_STD_MAX)
        logp = logp + self._logp_shift
        pi_acts = G.twin_forward(weights, biases, torch.cat([obs, u], 1))
        q_min = pi_acts[-1].squeeze(-1).min(0)
        pi_loss = (alpha * logp - q_min.values).mean()
        if not bool(torch.isfinite(pi_loss)):
            return None
        dq_du = G.twin_min_input_grad(weights, pi_acts, q_min.indices, slice(self.obs_dim, None))
        d_out = G.policy_output_grad(u, std, eps, inside, dq_du, alpha)
        adam_step(self.actor_optim, self._actor_params, G.mlp_backward(layers, [a[n:] for a in acts[:-1]], d_out))
        if self.alpha_optim is not None:  # ∂/∂log α of −mean(log α · (log π + H̄))
            adam_step(self.alpha_optim, [self.log_alpha], [-(logp + self.target_entropy).mean()])
        torch._foreach_lerp_(self._target_params, self._critic_params, cfg.polyak)  # θ′ ← θ′ + τ(θ − θ′)
        return [q_loss, pi_loss, alpha, -logp.mean(), q.mean()]

    def _noise(self, n: int) -> torch.Tensor:
        return torch.randn((n, self.act_dim), generator=self.generator, device=self.device)

    def _update_autograd(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor, next_obs: torch.Tensor,
                         mask: torch.Tensor) -> list[torch.Tensor] | None:
        """Eq. 1 and Eq. 2 differentiated by ``torch.autograd.grad``, each loss for its own parameters."""
        cfg = self.config
        alpha = self.log_alpha.detach().exp()
        y = self.soft_target(reward, next_obs, mask)
        q = self.critic(obs, self.actor.to_unit(action))  # (2, B)
        q_loss = 0.5 * (q - y).pow(2).mean(1).sum()
        if not bool(torch.isfinite(q_loss)):  # never step on a non-finite loss (issue 10)
            return None
        _step(self.critic_optim, self._critic_params, q_loss)

        # Eq. 2 policy loss α·log π(ã|s) − min Q(s, ã); only the actor's parameters get gradients.
        u, logp = self.actor.sample(obs, self.generator)
        logp = logp + self._logp_shift
        pi_loss = (alpha * logp - self.critic(obs, u).min(0).values).mean()
        if not bool(torch.isfinite(pi_loss)):
            return None
        _step(self.actor_optim, self._actor_params, pi_loss)

        if self.alpha_optim is not None:
            alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
            _step(self.alpha_optim, [self.log_alpha], alpha_loss)

        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.polyak)  # θ′ ← θ′ + τ(θ − θ′)
        return [q_loss.detach(), pi_loss.detach(), alpha, -logp.detach().mean(), q.detach().mean()]

    # ---- persistence -------------------------------------------------------------------------------
    def actor_state_dict(self) -> dict[str, torch.Tensor]:
        """Actor weights and bounds (keys ``net.<i>.weight``, ``low``, ``high``, no prefix) — what
        actor processes need; rebuild with `Policy`. Prefix it per bundle (e.g. ``lo_actor.``)."""
        return {k: v.detach().clone() for k, v in self.actor.state_dict().items()}

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Everything needed for an exact resume, as a flat tensor dict (safetensors-compatible):
        ``actor.*``, ``critic.*``, ``critic_target.*``, ``log_alpha``, ``actor_optim.state.<i>.<k>``,
        ``critic_optim.*``, ``alpha_optim.*``, ``rng_state`` (uint8), ``updates`` (int64)."""
        out: dict[str, torch.Tensor] = {}
        for name in ("actor", "critic", "critic_target"):
            module: nn.Module = getattr(self, name)
            out.update({f"{name}.{k}": v.detach().clone() for k, v in module.state_dict().items()})
        out["log_alpha"] = self.log_alpha.detach().clone()
        out.update(_flatten_optim("actor_optim", self.actor_optim))
        out.update(_flatten_optim("critic_optim", self.critic_optim))
        if self.alpha_optim is not None:
            out.update(_flatten_optim("alpha_optim", self.alpha_optim))
        out["rng_state"] = self.generator.get_state().clone()
        out["updates"] = torch.tensor(self.updates, dtype=torch.int64)
        return out

    def load_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        """Restore :meth:`state_dict`. The actor's action bounds stay the ones this SAC was built with: they are
        configuration (π_h's ``high.action_scale``), so a run resumed with another box gets that box, not the
        checkpoint's."""
        for name in ("actor", "critic", "critic_target"):
            module: nn.Module = getattr(self, name)
            sub = {k[len(name) + 1 :]: v for k, v in state.items() if k.startswith(name + ".")}
            if name == "actor":
                sub.update(low=self.actor.low, high=self.actor.high)
            module.load_state_dict(sub)
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        _unflatten_optim("actor_optim", self.actor_optim, state)
        _unflatten_optim("critic_optim", self.critic_optim, state)
        if self.alpha_optim is not None:
            _unflatten_optim("alpha_optim", self.alpha_optim, state)
        self.generator.set_state(state["rng_state"].to(torch.uint8).cpu())
        self.updates = int(state["updates"])


def _step(optim: torch.optim.Optimizer, params: list[torch.Tensor], loss: torch.Tensor) -> None:
    """One optimiser step on ∂loss/∂params, computed for ``params`` alone (nothing else accumulates)."""
    grad_step(optim, loss, params)


def _act(
    actor: SquashedGaussianActor,
    obs: np.ndarray,
    deterministic: bool,
    generator: torch.Generator | None,
    device: torch.device,
) -> np.ndarray:
    x = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=device)
    single = x.ndim == 1
    x = x.unsqueeze(0) if single else x
    a = actor.deterministic(x) if deterministic else actor.to_env(actor.sample(x, generator)[0])
    out = a.cpu().numpy().astype(np.float32, copy=False)
    return out[0] if single else out


class Policy:
    """Inference-only actor for actor/evaluator processes, rebuilt from `SAC.actor_state_dict()`
    (obs_dim, hidden sizes and bounds are read from the tensors' shapes and the ``low``/``high``
    buffers). ``prefix`` strips a bundle prefix such as ``"lo_actor."``; `load` swaps weights in place."""

    def __init__(self, state: Mapping[str, torch.Tensor], prefix: str = "", seed: int = 0) -> None:
        sd = _strip(state, prefix)
        layers = sorted({int(k.split(".")[1]) for k in sd if k.startswith("net.") and k.endswith(".weight")})
        shapes = [tuple(sd[f"net.{i}.weight"].shape) for i in layers]  # (out, in)
        hidden = tuple(s[0] for s in shapes[:-1])
        low, high = sd["low"].numpy(), sd["high"].numpy()
        self.actor = SquashedGaussianActor(shapes[0][1], low, high, hidden)
        self.actor.load_state_dict(sd)
        self.actor.requires_grad_(False).eval()
        self.generator = torch.Generator().manual_seed(seed)
        self.obs_dim, self.act_dim = shapes[0][1], self.actor.act_dim

    def load(self, state: Mapping[str, torch.Tensor], prefix: str = "") -> None:
        self.actor.load_state_dict(_strip(state, prefix))

    @torch.inference_mode()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        return _act(self.actor, obs, deterministic, self.generator, torch.device("cpu"))


def _strip(state: Mapping[str, Any], prefix: str) -> dict[str, torch.Tensor]:
    if not prefix:
        return dict(state)
    return {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
