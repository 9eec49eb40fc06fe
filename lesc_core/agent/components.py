"""The three auxiliary learners: representation φ (docs/algorithm.md §3.5), RND novelty (§3.6) and the goal-conditioned
value V (§3.7). (Past 400 lines: three small classes that share their persistence and batching helpers.)

Each learner owns its torch networks and Adam optimiser, trains from an :class:`EpisodeReplay`, and exports a
flat ``{"<module>.<key>": tensor}`` dict (optimiser state included, safetensors-compatible, algorithm.md §5.6/§5.15).
Network initialisation is seeded without touching the global torch RNG.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
import torch
from torch import nn

from lesc_core.agent import grads
from lesc_core.agent.nets import PhiNet, RNDInput, RNDNets, ValueNet
from lesc_core.agent.nets import batched_numpy as _batched_numpy
from lesc_core.agent.nets import to_tensor as _to_tensor
from lesc_core.agent.networks import polyak_update
from lesc_core.agent.optim import adam_step
from lesc_core.agent.replay import EpisodeReplay
from lesc_core.agent.representation import (
    stability_regulariser,
    triplet_loss,
    triplet_loss_grad,
    xy_floor_grad,
    xy_floor_loss,
)
from lesc_core.planning.measures import discounted_novelty

__all__ = ["PhiLearner", "RNDLearner", "ValueLearner"]

Tensors = dict[str, torch.Tensor]


# ---------------------------------------------------------------------------------------------- helpers
def _module_tensors(prefix: str, module: nn.Module) -> Tensors:
    return {f"{prefix}.{k}": v.detach().clone().contiguous() for k, v in module.state_dict().items()}


def _optim_tensors(prefix: str, opt: torch.optim.Optimizer) -> Tensors:
    """Adam state as ``<prefix>.<param index>.<step|exp_avg|exp_avg_sq>`` tensors (hyper-parameters come
    from the constructor, not the checkpoint)."""
    out: Tensors = {}
    for idx, st in opt.state_dict()["state"].items():
        for k, v in st.items():
            out[f"{prefix}.{idx}.{k}"] = torch.as_tensor(v).detach().clone().contiguous()
    return out


def _load_module(prefix: str, module: nn.Module, sd: Tensors) -> None:
    keys = module.state_dict().keys()
    module.load_state_dict({k: sd[f"{prefix}.{k}"] for k in keys})


def _load_optim(prefix: str, opt: torch.optim.Optimizer, sd: Tensors) -> None:
    """Restore the Adam state written by :func:`_optim_tensors`; a dict without it leaves ``opt`` as is."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, v in sd.items():
        if key.startswith(prefix + "."):
            idx, name = key[len(prefix) + 1 :].split(".", 1)
            state.setdefault(int(idx), {})[name] = v.clone()
    if state:
        full = opt.state_dict()
        opt.load_state_dict({"state": state, "param_groups": full["param_groups"]})


# ---------------------------------------------------------------------------------------------- φ
class PhiLearner(PhiNet):
    """Subgoal representation φ: obs → 100 → 100 → 2 trained in prioritised rounds (algorithm.md §3.5, paper Eq. 9).

    A round is ``begin_round`` → ``train_steps`` (any number of slices) → ``end_round``. Anchors are
    (slot, t) with t ∈ [0, T − c]; each keeps its last triplet loss (initially 1). At round start the
    anchors are sorted by loss (ties broken at random); every step draws ``batch_size`` anchors from the
    highest-loss ``anchor_frac`` and ``reg_batch_size`` regulariser states from the lowest-loss ``reg_frac``
    (``reg_pool="hess_code"``: the highest-loss ``reg_frac``) and minimises
    L = L_tri + λ·mean_b ½‖φ(s_b) − φ_old(s_b)‖², φ_old frozen at round start (no regulariser in round 0).

    ``spread`` > 0 adds w·mean_b max(0, margin − ½‖φ(s_t) − φ(s'_b)‖²) with s'_b a state drawn uniformly from
    the whole buffer (HESS form; ζ − ‖Δ‖ in the paper form): Eq. 9's push for pairs that no trajectory
    relates. Eq. 9 only pushes apart states of one episode, so nothing keeps two arms of a maze that no
    stored episode joins (the random-start pretraining patches of round 0) from landing on one another; this
    term does, and is zero for every pair already a margin apart. Not in the paper (R30).

    ``xy_floor`` > 0 adds w·:func:`~lesc_core.agent.representation.xy_floor_loss` on the same pairs (φ(s_t), φ(s'_b)):
    a pair closer in φ than ``xy_floor_ratio`` times the batch's typical φ-units per metre of xy distance pays.
    It keeps a maze's arms apart at φ's own scale, where ``spread`` only does so up to the margin. Not in the
    paper (R31).
    """

    def __init__(
        self,
        obs_dim: int,
        c: int,
        lr: float = 1e-4,
        hidden: Sequence[int] = (100, 100),
        form: Literal["hess", "paper"] = "hess",
        margin: float | None = None,
        batch_size: int = 100,
        reg_batch_size: int = 100,
        anchor_frac: float = 0.5,
        reg_frac: float = 0.7,
        reg_pool: Literal["lowest", "hess_code"] = "lowest",
        seed: int = 0,
        device: str | torch.device = "cpu",
        analytic_grads: bool = True,
        spread: float = 0.0,
        xy_floor: float = 0.0,
        xy_floor_ratio: float = 0.5,
    ):
        if spread < 0 or xy_floor < 0:
            raise ValueError(f"spread and xy_floor must be >= 0, got {spread}, {xy_floor}")
        if not 0 < xy_floor_ratio <= 1:
            raise ValueError(f"xy_floor_ratio must be in (0, 1], got {xy_floor_ratio}")
        self.xy_floor, self.xy_floor_ratio = float(xy_floor), float(xy_floor_ratio)
        self.obs_dim, self.c, self.form, self.analytic_grads = obs_dim, int(c), form, analytic_grads
        self.spread = float(spread)
        self.margin = margin if margin is not None else (1.0 if form == "hess" else math.sqrt(2.0))
        self.batch_size, self.reg_batch_size = batch_size, reg_batch_size
        self.anchor_frac, self.reg_frac, self.reg_pool = anchor_frac, reg_frac, reg_pool
        super().__init__(obs_dim, hidden, seed, device)
        # the φ everything outside the round sees (bundles, the replay's cache): ``net`` changes during a
        # round, which runs in slices between other updates; ``commit()`` copies it here
        self.committed = copy.deepcopy(self.net).requires_grad_(False)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr, fused=True)  # one kernel per group (issue 9)
        self._params = list(self.net.parameters())
        self._layers = grads.split_mlp(self.net)[1]
        self.phi_old: nn.Module | None = None
        self.rng = np.random.default_rng(seed + 17)
        self.prio = np.ones((0, 0), np.float32)  # (n_slots, T − c + 1) last triplet loss per anchor
        self.prio_seq = np.zeros(0, np.int64)  # insert_seq each slot's priorities belong to
        self.round_index = 0  # completed rounds
        self.in_round = False
        self.round_steps = 0
        self.lam = 0.0
        self._anchors: tuple[np.ndarray, np.ndarray] | None = None
        self._reg: tuple[np.ndarray, np.ndarray] | None = None

    def _loss_terms(self, phi_t: torch.Tensor, phi_1: torch.Tensor, phi_c: torch.Tensor) -> torch.Tensor:
        if self.form == "hess":
            return triplet_loss(phi_t, phi_1, phi_c, margin=self.margin, form="hess", reduction="none")
        return triplet_loss(phi_t, phi_1, phi_c, form="paper", reduction="none", zeta=self.margin)

    def _sync_priorities(self, replay: EpisodeReplay) -> None:
        """(Re)allocate priorities for the buffer's shape; slots refilled since last sync restart at 1."""
        shape = (replay.n_slots, replay.T - self.c + 1)
        if self.prio.shape != shape:
            self.prio = np.ones(shape, np.float32)
            self.prio_seq = np.full(replay.n_slots, -1, np.int64)
        stale = replay.insert_seq != self.prio_seq
        self.prio[stale] = 1.0
        self.prio_seq = replay.insert_seq.copy()

    def begin_round(self, replay: EpisodeReplay, lam: float) -> None:
        """Freeze φ_old (none in round 0), snapshot and sort the anchor priorities, fix λ for the round."""
        if replay.n_episodes == 0:
            raise ValueError("φ round needs at least one stored episode")
        self._sync_priorities(replay)
        slots = replay.all_slots()
        n_t = self.prio.shape[1]
        loss = self.prio[slots].reshape(-1)
        perm = self.rng.permutation(loss.size)
        order = perm[np.argsort(-loss[perm], kind="stable")]  # highest loss first, random ties
        n_top = max(1, math.ceil(self.anchor_frac * loss.size))
        n_reg = max(1, math.ceil(self.reg_frac * loss.size))
        top = order[:n_top]
        reg = order[:n_reg] if self.reg_pool == "hess_code" else order[-n_reg:]
        self._anchors = (slots[top // n_t], top % n_t)
        self._reg = (slots[reg // n_t], reg % n_t)
        if self.round_index > 0:
            self.phi_old = copy.deepcopy(self.net).requires_grad_(False)
        else:
            self.phi_old = None
        self.lam = float(lam)
        self.in_round, self.round_steps = True, 0

    def train_steps(self, n: int, replay: EpisodeReplay, rng: np.random.Generator) -> dict[str, float]:
        """Run ``n`` gradient steps of the current round; per-anchor losses are written back to the
        priorities (used for sorting at the next round start). Returns mean metrics over the ``n`` steps."""
        if not self.in_round or self._anchors is None or self._reg is None:
            raise RuntimeError("call begin_round before train_steps")
        a_s, a_t = self._anchors
        r_s, r_t = self._reg
        c, B, R = self.c, self.batch_size, self.reg_batch_size
        use_reg = self.phi_old is not None and self.lam > 0.0
        n_reg = R if use_reg else 0
        slots = replay.all_slots() if self.spread > 0 or self.xy_floor > 0 else None
        xy_pair: tuple[torch.Tensor, torch.Tensor] | None = None
        tot = np.zeros(5)
        for _ in range(n):
            i = rng.integers(0, a_s.size, B)
            s, t = a_s[i], a_t[i]
            parts = [replay.obs[s, t], replay.obs[s, t + 1], replay.obs[s, t + c]]
            if use_reg:
                j = rng.integers(0, r_s.size, R)
                parts.append(replay.obs[r_s[j], r_t[j]])
            if slots is not None:  # the spread and floor terms' partners: any stored state
                ps, pt = slots[rng.integers(0, slots.size, B)], rng.integers(0, replay.T + 1, B)
                parts.append(replay.obs[ps, pt])
                if self.xy_floor > 0:
                    xy_pair = (_to_tensor(replay.xy[s, t], self.device), _to_tensor(replay.xy[ps, pt], self.device))
            x = _to_tensor(np.concatenate(parts), self.device)
            if self.analytic_grads:
                loss, l_tri, l_reg, l_spread, l_floor, per = self._analytic_step(x, use_reg, xy_pair)
            else:
                out = self.net(x)
                per = self._loss_terms(out[:B], out[B : 2 * B], out[2 * B : 3 * B])
                l_tri = per.mean()
                loss = l_tri
                l_reg = l_spread = l_floor = torch.zeros(())
                if use_reg:
                    assert self.phi_old is not None
                    with torch.no_grad():
                        old = self.phi_old(x[3 * B : 3 * B + R])
                    l_reg = stability_regulariser(out[3 * B : 3 * B + R], old)
                    loss = l_tri + self.lam * l_reg
                if self.spread > 0:
                    l_spread = self._spread_terms(out[:B], out[3 * B + n_reg :]).mean()
                    loss = loss + self.spread * l_spread
                if xy_pair is not None:
                    l_floor = xy_floor_loss(out[:B], out[3 * B + n_reg :], *xy_pair, ratio=self.xy_floor_ratio)
                    loss = loss + self.xy_floor * l_floor
                adam_step(self.opt, self._params, torch.autograd.grad(loss, self._params))
            keep = replay.insert_seq[s] == self.prio_seq[s]  # skip slots overwritten mid-round
            self.prio[s[keep], t[keep]] = per.detach().cpu().numpy()[keep]
            tot += (loss.item(), l_tri.item(), l_reg.item(), l_spread.item(), l_floor.item())
        self.round_steps += n
        tot /= max(n, 1)
        out = {
            "phi_loss": float(tot[0]),
            "phi_triplet": float(tot[1]),
            "phi_reg": float(tot[2]),
            "phi_round_steps": float(self.round_steps),
        }
        if self.spread > 0:
            out["phi_spread"] = float(tot[3])
        if self.xy_floor > 0:
            out["phi_xy_floor"] = float(tot[4])
        return out

    def _spread_terms(self, phi_a: torch.Tensor, phi_b: torch.Tensor) -> torch.Tensor:
        """Per-pair hinge of the spread term (B,): Eq. 9's push, for (φ(s_t), φ(s'_b))."""
        if self.form == "hess":
            return torch.relu(self.margin - (phi_a - phi_b).pow(2).mean(dim=-1))
        return torch.relu(self.margin - torch.linalg.vector_norm(phi_a - phi_b, dim=-1))

    @torch.no_grad()
    def _analytic_step(
        self, x: torch.Tensor, use_reg: bool, xy_pair: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> tuple[torch.Tensor, ...]:
        """`train_steps`' step with the hand-derived gradient (`lesc_core.agent.grads`, issue 9): Eq. 9 by
        :func:`triplet_loss_grad`, the regulariser λ·mean ½‖φ − φ_old‖² by 2λ(φ − φ_old)/(kR), the spread
        term by the push half of :func:`triplet_loss_grad` on (φ(s_t), φ(s'_b)), the xy floor by
        :func:`xy_floor_grad` on the same pairs (``xy_pair``: their xy).
        Returns (loss, triplet loss, regulariser, spread term, xy floor, per-triplet losses (B,))."""
        B = self.batch_size
        R = self.reg_batch_size if use_reg else 0
        acts = grads.mlp_forward(self._layers, x)
        out = acts[-1]
        kw = {"margin": self.margin} if self.form == "hess" else {"zeta": self.margin}
        per, d_tri = triplet_loss_grad(out[:B], out[B : 2 * B], out[2 * B : 3 * B], form=self.form, **kw)
        l_tri, l_reg, l_spread, l_floor = per.mean(), torch.zeros(()), torch.zeros(()), torch.zeros(())
        d_out = torch.cat([d_tri, torch.zeros_like(out[3 * B :])])
        if use_reg:
            assert self.phi_old is not None
            diff = out[3 * B : 3 * B + R] - self.phi_old(x[3 * B : 3 * B + R])
            l_reg = diff.pow(2).mean()
            d_out[3 * B : 3 * B + R] = diff * (2.0 * self.lam / diff.numel())
        if self.spread > 0:  # the push of Eq. 9 with φ(s'_b) in the place of φ(s_{t+c}); its pull term is 0
            anchor, partner = out[:B], out[3 * B + R :]
            push, d_push = triplet_loss_grad(anchor, anchor, partner, form=self.form, **kw)
            l_spread = push.mean()
            d_out[:B] += self.spread * d_push[:B]
            d_out[3 * B + R :] += self.spread * d_push[2 * B :]
        if xy_pair is not None:
            l_floor, d_floor = xy_floor_grad(out[:B], out[3 * B + R :], *xy_pair, ratio=self.xy_floor_ratio)
            d_out[:B] += self.xy_floor * d_floor[:B]
            d_out[3 * B + R :] += self.xy_floor * d_floor[B:]
        adam_step(self.opt, self._params, grads.mlp_backward(self._layers, acts[:-1], d_out))
        loss = l_tri + self.lam * l_reg + self.spread * l_spread + self.xy_floor * l_floor
        return loss, l_tri, l_reg, l_spread, l_floor, per

    def end_round(self) -> dict[str, float]:
        """Close the round (the caller then runs the V catch-up and commits via ``replay.set_phi``)."""
        if not self.in_round:
            raise RuntimeError("no φ round in progress")
        filled = self.prio_seq >= 0
        metrics = {
            "phi_round": float(self.round_index),
            "phi_round_steps": float(self.round_steps),
            "phi_prio_mean": float(self.prio[filled].mean()) if filled.any() else 1.0,
        }
        self.round_index += 1
        self.in_round, self._anchors, self._reg = False, None, None
        return metrics

    @torch.no_grad()
    def align_to(self, obs: np.ndarray, phi_old: np.ndarray) -> dict[str, float]:
        """Rigidly align the new φ to the previous one at a commit (an option, not in the paper).

        The triplet loss (Eq. 9) depends on φ only through distances, so φ ↦ (φ − μ_new)·R + μ_old with an
        orthogonal R is an equally good representation. R and the shift are the orthogonal Procrustes fit
        of φ_new(obs) onto ``phi_old`` (scipy), folded into the last linear layer, so a commit moves the
        subgoal space only by its non-rigid change. ``obs`` (N, D), ``phi_old`` (N, 2). Returns the RMS
        distance ‖φ_new − φ_old‖ before and after."""
        from scipy.linalg import orthogonal_procrustes

        new = self.phi_numpy(obs).astype(np.float64)
        old = np.asarray(phi_old, np.float64)
        mu_new, mu_old = new.mean(0), old.mean(0)
        R, _ = orthogonal_procrustes(new - mu_new, old - mu_old)
        last = self.net[-1]
        assert isinstance(last, nn.Linear)
        Rt = torch.as_tensor(R, dtype=last.weight.dtype, device=last.weight.device)
        shift = torch.as_tensor(mu_old - mu_new @ R, dtype=last.bias.dtype, device=last.bias.device)
        last.weight.copy_(Rt.T @ last.weight)  # y' = y·R + shift with y = x·Wᵀ + b
        last.bias.copy_(last.bias @ Rt + shift)
        after = self.phi_numpy(obs).astype(np.float64)
        return {"phi_align_rms_before": float(np.sqrt(((new - old) ** 2).sum(1).mean())),
                "phi_align_rms_after": float(np.sqrt(((after - old) ** 2).sum(1).mean()))}

    @torch.no_grad()
    def triplet_eval(self, replay: EpisodeReplay, batch: int, rng: np.random.Generator) -> dict[str, float]:
        """Diagnostics on ``batch`` uniform anchors: mean triplet loss, mean ‖Δφ‖ over 1 and c steps."""
        s, t = replay.sample_triplet_indices(batch, self.c, rng)
        p = [torch.as_tensor(self.phi_numpy(o)) for o in replay.triplet_obs(s, t, self.c)]
        return {
            "phi_triplet": float(self._loss_terms(*p).mean()),
            "phi_dist_1": float((p[0] - p[1]).norm(dim=1).mean()),
            "phi_dist_c": float((p[0] - p[2]).norm(dim=1).mean()),
        }

    @torch.no_grad()
    def commit(self) -> None:
        """Make the trained network the committed φ (end of a round, after any alignment)."""
        self.committed.load_state_dict(self.net.state_dict())

    def committed_numpy(self, obs: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """φ(obs) of the committed φ: (N, D) → (N, 2). Pass it to ``EpisodeReplay.set_phi``."""
        return _batched_numpy(self.committed, obs, self.device, chunk)

    def weights_state_dict(self) -> Tensors:
        """Network tensors only, ``phi.<key>`` (the φ entry of both bundles, docs/algorithm.md §5.6)."""
        return _module_tensors("phi", self.net)

    def state_dict(self) -> Tensors:
        """``phi.*``, ``phi_committed.*``, ``phi_opt.*``, ``phi_old.*`` (if frozen), ``phi_prio.values/seq``,
        ``phi_meta.round``.
        The in-round anchor pools are not saved: after a restore, start a new round."""
        sd = {**_module_tensors("phi", self.net), **_optim_tensors("phi_opt", self.opt),
              **_module_tensors("phi_committed", self.committed)}
        if self.phi_old is not None:
            sd.update(_module_tensors("phi_old", self.phi_old))
        sd["phi_prio.values"] = torch.from_numpy(self.prio.copy())
        sd["phi_prio.seq"] = torch.from_numpy(self.prio_seq.copy())
        sd["phi_meta.round"] = torch.tensor(self.round_index, dtype=torch.int64)
        return sd

    def load_state_dict(self, sd: Tensors) -> None:
        """Inverse of :meth:`state_dict`; a ``weights_state_dict`` (bundle) restores the network only."""
        _load_module("phi", self.net, sd)
        _load_optim("phi_opt", self.opt, sd)
        # checkpoints from before the committed copy existed were taken with net = the committed φ
        _load_module("phi_committed" if any(k.startswith("phi_committed.") for k in sd) else "phi",
                     self.committed, sd)
        if any(k.startswith("phi_old.") for k in sd):
            self.phi_old = copy.deepcopy(self.net).requires_grad_(False)
            _load_module("phi_old", self.phi_old, sd)
        if "phi_prio.values" in sd:
            self.prio = sd["phi_prio.values"].numpy().astype(np.float32).copy()
            self.prio_seq = sd["phi_prio.seq"].numpy().astype(np.int64).copy()
        if "phi_meta.round" in sd:
            self.round_index = int(sd["phi_meta.round"])
        self.in_round = False


# ---------------------------------------------------------------------------------------------- RND
class RNDLearner(RNDNets):
    """Random network distillation (docs/algorithm.md §3.6, paper Eq. 5/6): fixed random target f̄ and trained
    predictor f̂, both x → 128 → 128 → 128 (ReLU, linear output, PyTorch default init, seeded); x is the
    observation or, with ``input="xy"`` (R8), the achieved goal.

    ``hidden`` lists the widths after the input; the last one is the output. Loss = MSE (paper text; Eq. 5
    prints a norm); error e(s) = ‖f̄(s) − f̂(s)‖₂ (the norm)."""

    def __init__(
        self,
        obs_dim: int,
        hidden: Sequence[int] = (128, 128, 128),
        lr: float = 1e-3,
        batch_size: int = 128,
        seed: int = 0,
        device: str | torch.device = "cpu",
        input: RNDInput = "obs",
        analytic_grads: bool = True,
    ):
        super().__init__(obs_dim, hidden, seed, device, input)
        self.batch_size, self.analytic_grads = batch_size, analytic_grads
        self.opt = torch.optim.Adam(self.predictor.parameters(), lr=lr, fused=True)
        self._params = list(self.predictor.parameters())
        self._pre, self._layers = grads.split_mlp(self.predictor)  # once: the modules stay the same objects
        self.updates = 0

    def update(self, obs: np.ndarray) -> dict[str, float]:
        """One Adam step on MSE(f̂(obs), f̄(obs)) (Eq. 5) for a batch obs (B, D), with the hand-derived
        gradient of `lesc_core.agent.grads` (``analytic_grads``, the default) or through autograd."""
        x = _to_tensor(obs, self.device)
        with torch.no_grad():
            y = self.target(x)
            if self.analytic_grads:
                loss, _, g = grads.mse_grads(self._layers, self._pre(x), y)
        if not self.analytic_grads:
            loss = torch.nn.functional.mse_loss(self.predictor(x), y)
            g = torch.autograd.grad(loss, self._params)
        value = loss.item()
        if not math.isfinite(value):  # never step on a non-finite loss (issue 10); the caller counts it
            return {"rnd_loss": value, "skipped_nonfinite": 1.0}
        adam_step(self.opt, self._params, g)
        self.updates += 1
        return {"rnd_loss": value}

    def step(self, replay: EpisodeReplay, rng: np.random.Generator, stats: bool = True) -> dict[str, float]:
        """One update on ``batch_size`` states uniform over B (all kinds); the component interface of
        :class:`lesc_core.roles.learner_core.LearnerCore` (``stats`` is accepted for uniformity)."""
        return self.update(replay.sample_states(self.batch_size, rng, field=self.field))

    def episode_novelty(self, replay: EpisodeReplay, slots: np.ndarray, c: int, gamma: float,
                        normalized: bool = False) -> np.ndarray:
        """Eq. 6 along each stored episode: N(s_i) = Σ_j γ^j e(s_{i+jc}), never past s_T (or, with
        ``normalized``, the discounted mean N̄ of revision R1).

        slots (n,) → (n, T+1) float64 (row k belongs to ``slots[k]``; use ``replay.pool_slots()`` for the
        planner pool)."""
        slots = np.asarray(slots)
        x = getattr(replay, self.field)[slots]
        e = self.errors(x.reshape(-1, self.in_dim)).reshape(slots.size, replay.T + 1)
        return (np.stack([discounted_novelty(row, c, gamma, normalized) for row in e]) if slots.size
                else e.astype(float))

    def weights_state_dict(self) -> Tensors:
        """``rnd_predictor.*`` and ``rnd_target.*`` (planner bundle, docs/algorithm.md §5.6)."""
        return {
            **_module_tensors("rnd_predictor", self.predictor),
            **_module_tensors("rnd_target", self.target),
        }

    def state_dict(self) -> Tensors:
        return {**self.weights_state_dict(), **_optim_tensors("rnd_opt", self.opt)}

    def load_state_dict(self, sd: Tensors) -> None:
        _load_module("rnd_predictor", self.predictor, sd)
        _load_module("rnd_target", self.target, sd)
        _load_optim("rnd_opt", self.opt, sd)


# ---------------------------------------------------------------------------------------------- V
class ValueLearner(ValueNet):
    """Goal-conditioned value V(s, g) on obs ⊕ φ(obs) ⊕ g → 256 → 256 → 1 (docs/algorithm.md §3.7, paper Eq. 3).

    Reward R(s′, g) = 0 if ‖φ(s′) − g‖₂ < δ else −1; reaching is terminal; TD(0) target
    y = R + γ(1 − reached)V′(s′, g) clamped to [−1/(1−γ), 0], V′ a polyak target network; MSE loss. So −V is a
    discounted step count, V(k) = −(1 − γ^k)/(1 − γ). Every output of V is clamped to the same range."""

    def __init__(
        self,
        obs_dim: int,
        hidden: Sequence[int] = (256, 256),
        lr: float = 3e-4,
        batch_size: int = 256,
        polyak: float = 0.005,
        delta: float = 1.0,
        gamma: float = 0.99,
        future_prob: float = 0.8,
        window: int = 200,
        seed: int = 0,
        device: str | torch.device = "cpu",
        analytic_grads: bool = True,
    ):
        super().__init__(obs_dim, hidden, delta, gamma, seed, device)
        self.batch_size, self.polyak, self.analytic_grads = batch_size, polyak, analytic_grads
        self.future_prob, self.window = future_prob, window
        self.target = copy.deepcopy(self.net).requires_grad_(False)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr, fused=True)  # one kernel per group (issue 9)
        self._params = list(self.net.parameters())
        self._layers = grads.split_mlp(self.net)[1]
        self.updates = 0

    def _v(self, net: nn.Module, obs: torch.Tensor, phi: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return net(torch.cat([obs, phi, goal], dim=1)).squeeze(1)

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One TD(0) step on a ``sample_value`` batch (keys obs, phi, next_obs, next_phi, goal)."""
        obs, phi, nobs, nphi, goal = (
            _to_tensor(batch[k], self.device) for k in ("obs", "phi", "next_obs", "next_phi", "goal")
        )
        with torch.no_grad():
            reached = (torch.linalg.vector_norm(nphi - goal, dim=1) < self.delta).float()
            v_next = self._v(self.target, nobs, nphi, goal).clamp(self.v_min, 0.0)
            y = ((reached - 1.0) + self.gamma * (1.0 - reached) * v_next).clamp(self.v_min, 0.0)
            if self.analytic_grads:  # the hand-derived gradient of `lesc_core.agent.grads`
                loss, v, g = grads.mse_grads(self._layers, torch.cat([obs, phi, goal], 1), y[:, None])
                v = v.squeeze(1)
        if not self.analytic_grads:
            v = self._v(self.net, obs, phi, goal)
            loss = torch.nn.functional.mse_loss(v, y)
            g = torch.autograd.grad(loss, self._params)
        value = loss.item()
        if not math.isfinite(value):  # never step on a non-finite loss (issue 10); the caller counts it
            return {"v_loss": value, "skipped_nonfinite": 1.0}
        adam_step(self.opt, self._params, g)
        polyak_update(self.target, self.net, self.polyak)
        self.updates += 1
        return {"v_loss": value, "v_mean": v.mean().item(), "v_reached": reached.mean().item()}

    def step(self, replay: EpisodeReplay, rng: np.random.Generator, stats: bool = True) -> dict[str, float]:
        """One update on ``batch_size`` transitions from ``replay.sample_value`` (current φ cache); the
        component interface (``stats`` is accepted for uniformity)."""
        return self.update(replay.sample_value(self.batch_size, rng, self.future_prob, self.window))

    def weights_state_dict(self) -> Tensors:
        """``v.*`` (planner bundle, docs/algorithm.md §5.6)."""
        return _module_tensors("v", self.net)

    def state_dict(self) -> Tensors:
        return {
            **_module_tensors("v", self.net),
            **_module_tensors("v_target", self.target),
            **_optim_tensors("v_opt", self.opt),
        }

    def load_state_dict(self, sd: Tensors) -> None:
        """Inverse of :meth:`state_dict`; from a bundle (no ``v_target.*``) the target copies the network."""
        _load_module("v", self.net, sd)
        if any(k.startswith("v_target.") for k in sd):
            _load_module("v_target", self.target, sd)
        else:
            self.target.load_state_dict(self.net.state_dict())
        _load_optim("v_opt", self.opt, sd)
