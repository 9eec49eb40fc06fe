"""Episode replay buffer B with the φ cache (docs/algorithm.md §3.2) and every sampler the learners need.
(Past 400 lines: the samplers index the same slot arrays and φ cache as the buffer that owns them.)

Whole episodes live in preallocated float32 arrays keyed by an episode *slot*; slots are reused FIFO by
episode (with ``keep_pretrain``, FIFO among the training episodes only: the random-start pretraining
episodes stay for the whole run, R20). φ is never stored by the actors: the buffer keeps a cache φ(obs)
for every stored state, computed on insert with the current φ and recomputed in full at each φ commit
(``set_phi``). Every sampler reads φ from that cache, so nothing downstream can see a stale φ
(docs/algorithm.md §3.4, pitfall 3).

Shapes: T = horizon (env steps per episode), D = obs_dim, A = act_dim, S = number of slots.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = ["HL_SOURCES", "KINDS", "Episode", "EpisodeReplay"]

KINDS: tuple[str, ...] = ("pretrain", "train")
"""Episode kinds, stored as their index (docs/algorithm.md §3.1)."""
HL_SOURCES: tuple[str, ...] = ("policy", "random", "explore", "fallback", "none")
"""Meaning of ``hl_source`` codes 0 … 4 (docs/algorithm.md §3.10)."""

PhiFn = Callable[[np.ndarray], np.ndarray]
"""Maps observations (N, D) float32 to φ (N, 2)."""


def low_level_input(obs: np.ndarray, phi: np.ndarray, subgoal: np.ndarray, relative_goal: bool,
                    egocentric: bool = False) -> np.ndarray:
    """The low-level policy's input x_l (docs/algorithm.md §3.4): obs ⊕ φ(obs) ⊕ g, with g the absolute subgoal, or
    obs ⊕ φ(obs) ⊕ (g − φ(obs)) when ``relative_goal`` (the HIRO-style offset, translation-invariant in φ).
    ``egocentric`` (R21, with ``relative_goal``) also sets the robot's xy (obs[..., :2], in every maze here)
    and φ(obs) to zero, so that nothing in x_l says where the robot is: the same offset from the same pose
    asks for the same walk anywhere in the maze. Zeroed, not removed, so the input keeps its size.
    Shapes (..., D), (..., 2), (..., 2) → (..., D + 4) float32."""
    goal_part = subgoal - phi if relative_goal else subgoal
    x = np.concatenate([obs, phi, goal_part], axis=-1).astype(np.float32)
    if egocentric:
        d = obs.shape[-1]
        x[..., :2] = 0.0
        x[..., d:d + 2] = 0.0
    return x


@dataclass
class Episode:
    """One complete episode as an actor sends it (numpy arrays).

    obs (T+1, D) f32, xy (T+1, 2), action (T, A), reward (T,) env reward, success (T,) bool (state after
    the step), hl_action (T, 2) relative subgoal action in force, hl_t0 (T,) int32 first step of that
    segment, hl_source (T,) u8 (0 policy, 1 random, 2 explore, 3 fallback, 4 none), goal (2,) final goal.
    """

    obs: np.ndarray
    xy: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    success: np.ndarray
    hl_action: np.ndarray
    hl_t0: np.ndarray
    hl_source: np.ndarray
    kind: str = "train"
    goal: np.ndarray | None = None
    actor: str = ""
    weights_version: int = 0


_STEP_FIELDS = ("action", "reward", "success", "hl_action", "hl_t0", "hl_source")
_STATE_FIELDS = ("obs", "xy")
_SLOT_FIELDS = ("goal", "kind", "weights_version", "insert_seq", "actor")


class EpisodeReplay:
    """FIFO-by-episode replay buffer with a φ cache (docs/algorithm.md §3.2).

    Parameters
    ----------
    capacity_transitions : int
        Total env transitions held; ``n_slots = capacity_transitions // horizon`` episodes (10⁶ → 2000 at
        T = 500).
    horizon : int
        T, env steps per episode; every stored episode has exactly T steps and T+1 states.
    obs_dim, act_dim : int
        D and A.
    seed : int
        Seed of the buffer's own generator (used when a sampler is called without ``rng``).
    keep_pretrain : bool
        R20: once the buffer is full, a new episode replaces the oldest *training* episode, so the
        pretraining episodes (and their states in the planner pool, :meth:`pool_slots`) are never evicted.
        False is plain FIFO (docs/algorithm.md §3.2), under which they are all gone once the buffer has turned over.
    """

    def __init__(self, capacity_transitions: int, horizon: int, obs_dim: int, act_dim: int, seed: int = 0,
                 keep_pretrain: bool = False):
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.T, self.obs_dim, self.act_dim = int(horizon), int(obs_dim), int(act_dim)
        self.n_slots = max(1, int(capacity_transitions) // self.T)
        S, T = self.n_slots, self.T
        self.obs = np.zeros((S, T + 1, obs_dim), np.float32)
        self.xy = np.zeros((S, T + 1, 2), np.float32)
        self.phi = np.zeros((S, T + 1, 2), np.float32)
        self.action = np.zeros((S, T, act_dim), np.float32)
        self.reward = np.zeros((S, T), np.float32)
        self.success = np.zeros((S, T), np.bool_)
        self.hl_action = np.zeros((S, T, 2), np.float32)
        self.hl_t0 = np.zeros((S, T), np.int32)
        self.hl_source = np.full((S, T), 4, np.uint8)
        self.goal = np.zeros((S, 2), np.float32)
        self.kind = np.zeros(S, np.uint8)
        self.weights_version = np.zeros(S, np.int64)
        self.insert_seq = np.full(S, -1, np.int64)  # −1 = empty slot
        self.actor = np.zeros(S, dtype="<U64")
        self.insert_count = 0
        self.keep_pretrain = bool(keep_pretrain)
        self.rng = np.random.default_rng(seed)
        self._phi_fn: PhiFn | None = None
        self._refresh_slot_lists()

    # ------------------------------------------------------------------ insertion and bookkeeping
    def add(self, ep: Episode) -> int:
        """Store ``ep`` in the oldest slot (FIFO by episode; the oldest training slot with ``keep_pretrain``),
        fill its φ cache; returns the slot."""
        T = self.T
        if ep.obs.shape != (T + 1, self.obs_dim) or np.shape(ep.action) != (T, self.act_dim):
            raise ValueError(
                f"episode obs {ep.obs.shape} / action {np.shape(ep.action)} do not match "
                f"({T + 1}, {self.obs_dim}) / ({T}, {self.act_dim})"
            )
        if ep.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {ep.kind!r}")
        slot = self._next_slot()
        for name in _STATE_FIELDS + _STEP_FIELDS:
            getattr(self, name)[slot] = getattr(ep, name)
        self.goal[slot] = np.zeros(2) if ep.goal is None else ep.goal
        self.kind[slot] = KINDS.index(ep.kind)
        self.weights_version[slot] = ep.weights_version
        self.actor[slot] = ep.actor
        self.insert_seq[slot] = self.insert_count
        self.insert_count += 1
        self.phi[slot] = 0.0 if self._phi_fn is None else self._apply_phi(self.obs[slot])
        self._refresh_slot_lists()
        return slot

    def _next_slot(self) -> int:
        """The first empty slot while there is one, else the oldest episode's (the oldest training episode's
        with ``keep_pretrain``, unless only pretraining episodes are stored). Samplers index episodes through
        the insertion-ordered slot lists, so which slot an episode occupies carries no meaning."""
        if self._all.size < self.n_slots:
            return int(np.flatnonzero(self.insert_seq < 0)[0])
        return int(self._train[0] if self.keep_pretrain and self._train.size else self._all[0])

    def _refresh_slot_lists(self) -> None:
        filled = np.flatnonzero(self.insert_seq >= 0)
        self._all = filled[np.argsort(self.insert_seq[filled], kind="stable")]  # oldest first
        self._train = self._all[self.kind[self._all] == KINDS.index("train")]
        self._pretrain = self._all[self.kind[self._all] == KINDS.index("pretrain")]

    def __len__(self) -> int:
        """Stored transitions (T per episode)."""
        return self.n_episodes * self.T

    @property
    def n_episodes(self) -> int:
        return int(self._all.size)

    def all_slots(self) -> np.ndarray:
        """Filled slots, oldest insert first, shape (n,) int."""
        return self._all.copy()

    def train_slots(self) -> np.ndarray:
        """Filled ``kind=train`` slots, oldest insert first."""
        return self._train.copy()

    @property
    def n_train_episodes(self) -> int:
        return int(self._train.size)

    def n_high_transitions(self, c: int) -> int:
        """High-level transitions available: ⌈T/c⌉ segments per training episode."""
        return self.n_train_episodes * (-(-self.T // c))

    def episode(self, slot: int) -> Episode:
        """The stored episode of ``slot`` as an :class:`Episode` (copies)."""
        return Episode(
            **{k: getattr(self, k)[slot].copy() for k in _STATE_FIELDS + _STEP_FIELDS},
            kind=KINDS[int(self.kind[slot])],
            goal=self.goal[slot].copy(),
            actor=str(self.actor[slot]),
            weights_version=int(self.weights_version[slot]),
        )

    # ------------------------------------------------------------------ φ cache
    def _apply_phi(self, obs: np.ndarray, chunk: int = 4096) -> np.ndarray:
        assert self._phi_fn is not None
        out = np.empty((obs.shape[0], 2), np.float32)
        for i in range(0, obs.shape[0], chunk):
            out[i : i + chunk] = self._phi_fn(obs[i : i + chunk])
        return out

    def set_phi(self, fn: PhiFn, chunk: int = 4096) -> None:
        """Install the committed φ and recompute the cache of every stored state (docs/algorithm.md §3.2, §3.5).

        ``fn`` maps (N, D) float32 → (N, 2); it is called on chunks of ``chunk`` states."""
        self._phi_fn = fn
        slots = self._all
        if slots.size == 0:
            return
        flat = self.obs[slots].reshape(-1, self.obs_dim)
        self.phi[slots] = self._apply_phi(flat, chunk).reshape(slots.size, self.T + 1, 2)

    # ------------------------------------------------------------------ samplers
    def _pick(self, slots: np.ndarray, batch: int, rng: np.random.Generator | None, what: str) -> np.ndarray:
        if slots.size == 0:
            raise ValueError(f"no {what} episodes in the replay buffer")
        return slots[(rng or self.rng).integers(0, slots.size, batch)]

    def subgoal(self, slot: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The absolute subgoal in force at (slot, t), rebuilt from the CURRENT cache:
        g_t = φ(s_{hl_t0}) + hl_action (docs/algorithm.md §3.4). Shape (B, 2)."""
        return self.phi[slot, self.hl_t0[slot, t]] + self.hl_action[slot, t]

    def sample_low(self, batch: int, rng: np.random.Generator | None = None, relative_goal: bool = False,
                   relabel: float = 0.0, c: int = 1, pretrain_share: float = 0.0,
                   egocentric: bool = False) -> dict[str, np.ndarray]:
        """Low-level SAC batch from ``kind=train`` episodes (docs/algorithm.md §3.4).

        Keys: ``obs`` (B, D+4) = :func:`low_level_input` (obs_t, φ(obs_t), g_t); ``action`` (B, A); ``reward`` (B,) =
        −‖φ(s_{t+1}) − g_t‖₂; ``next_obs`` (B, D+4) = obs_{t+1} ⊕ φ(obs_{t+1}) ⊕ g_t (same subgoal across a
        segment end); ``mask`` (B,) = 1; plus ``subgoal`` (B, 2) = g_t.

        ``relabel`` > 0 (R18; HESS and docs/algorithm.md: 0) replaces g_t, for that share of the batch, by a subgoal the
        agent did reach: φ(s_k) with k uniform in [t + 1, t0 + c], t0 the segment's first step (capped at T), so
        the low level also learns from the directions it moved in rather than only the ones it was sent.
        ``pretrain_share`` > 0 (R19; algorithm.md: 0) draws that share of the batch from the random-start, random-action
        pretraining episodes instead, always relabelled so (their segments: t0 = ⌊t/c⌋·c): the only data from
        the parts of the maze no training episode has reached yet. ``egocentric``: see :func:`low_level_input`."""
        rng = rng or self.rng
        n_pre = int(rng.binomial(batch, pretrain_share)) if pretrain_share > 0 and self._pretrain.size else 0
        s = self._pick(self._train, batch - n_pre, rng, "train")
        if n_pre:
            s = np.concatenate([s, self._pick(self._pretrain, n_pre, rng, "pretrain")])
        t = rng.integers(0, self.T, batch)
        g = self.subgoal(s, t)
        if relabel > 0 or n_pre:
            t0 = self.hl_t0[s, t].astype(np.int64)
            t0[batch - n_pre:] = t[batch - n_pre:] // c * c
            end = np.minimum(t0 + c, self.T)  # ≥ t + 1: t lies inside its segment
            k = t + 1 + (rng.random(batch) * (end - t)).astype(np.int64)
            pick = rng.random(batch) < relabel
            pick[batch - n_pre:] = True
            g = np.where(pick[:, None], self.phi[s, k], g).astype(np.float32)
        phi_next = self.phi[s, t + 1]
        return {
            "obs": low_level_input(self.obs[s, t], self.phi[s, t], g, relative_goal, egocentric),
            "action": self.action[s, t],
            "reward": -np.linalg.norm(phi_next - g, axis=1).astype(np.float32),
            "next_obs": low_level_input(self.obs[s, t + 1], phi_next, g, relative_goal, egocentric),
            "mask": np.ones(batch, np.float32),
            "subgoal": g,
        }

    def sample_high(
        self, batch: int, c: int, rng: np.random.Generator | None = None, relabel: float = 0.0,
        success_radius: float = 1.5,
    ) -> dict[str, np.ndarray]:
        """High-level SAC batch: one transition per c-step segment of ``kind=train`` episodes (docs/algorithm.md §3.3).

        For t0 ∈ {0, c, 2c, …}: ``obs`` (B, D+2) = obs_t0 ⊕ goal; ``action`` (B, 2) = hl_action[t0];
        ``reward`` (B,) = Σ_{k=t0}^{min(t0+c, T)−1} r_k; ``next_obs`` = obs_{min(t0+c, T)} ⊕ goal (the last
        segment ends at s_T, a time-limit cut); ``mask`` (B,) = 0 if any step of the segment succeeds.

        ``relabel`` > 0 (R25; HESS and algorithm.md: 0) replaces the goal, for that share of the batch, by the xy the
        episode reached at a step t′ uniform in [t0 + 1, T] (hindsight, HER's "future"), and recomputes the
        reward and mask as the environment would for that goal: r′_k = −1 while ‖xy_{k+1} − g′‖ ≥
        ``success_radius`` else 0, plus the step's fall penalty (r_k + 1 − success_k)."""
        rng = rng or self.rng
        n_seg = -(-self.T // c)
        s = self._pick(self._train, batch, rng, "train")
        t0 = rng.integers(0, n_seg, batch) * c
        t1 = np.minimum(t0 + c, self.T)
        k = t0[:, None] + np.arange(c)[None, :]
        valid = k < t1[:, None]
        kc = np.minimum(k, self.T - 1)
        ret = np.where(valid, self.reward[s[:, None], kc], 0.0).sum(axis=1)
        succ = np.where(valid, self.success[s[:, None], kc], False).any(axis=1)
        goal = self.goal[s]
        if relabel > 0:
            pick = rng.random(batch) < relabel
            t_goal = t0 + 1 + (rng.random(batch) * (self.T - t0)).astype(np.int64)  # uniform in [t0 + 1, T]
            new_goal = self.xy[s, t_goal]
            hit = np.linalg.norm(self.xy[s[:, None], kc + 1] - new_goal[:, None, :], axis=2) < success_radius
            fall = self.reward[s[:, None], kc] + 1.0 - self.success[s[:, None], kc]
            new_ret = np.where(valid, fall - 1.0 + hit, 0.0).sum(axis=1)
            goal = np.where(pick[:, None], new_goal, goal)
            ret = np.where(pick, new_ret, ret)
            succ = np.where(pick, (hit & valid).any(axis=1), succ)
        return {
            "obs": np.concatenate([self.obs[s, t0], goal], axis=1),
            "action": self.hl_action[s, t0],
            "reward": ret.astype(np.float32),
            "next_obs": np.concatenate([self.obs[s, t1], goal], axis=1),
            "mask": (~succ).astype(np.float32),
        }

    def sample_flat(self, batch: int, rng: np.random.Generator | None = None) -> dict[str, np.ndarray]:
        """Flat-SAC batch (preset ``flat-sac``, docs/algorithm.md §3.13) from ``kind=train`` episodes: ``obs`` = obs_t ⊕
        goal, ``action``, env ``reward``, ``next_obs`` = obs_{t+1} ⊕ goal, ``mask`` = 1 (episodes run on
        after success; the horizon is a time-limit cut)."""
        rng = rng or self.rng
        s = self._pick(self._train, batch, rng, "train")
        t = rng.integers(0, self.T, batch)
        goal = self.goal[s]
        return {
            "obs": np.concatenate([self.obs[s, t], goal], axis=1),
            "action": self.action[s, t],
            "reward": self.reward[s, t].copy(),
            "next_obs": np.concatenate([self.obs[s, t + 1], goal], axis=1),
            "mask": np.ones(batch, np.float32),
        }

    def sample_triplet_indices(
        self, batch: int, c: int, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Uniform φ anchors (slot, t), t ∈ [0, T − c], over all kinds (docs/algorithm.md §3.5). Two (B,) int arrays."""
        rng = rng or self.rng
        return self._pick(self._all, batch, rng, "stored"), rng.integers(0, self.T - c + 1, batch)

    def triplet_obs(
        self, slot: np.ndarray, t: np.ndarray, c: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(obs_t, obs_{t+1}, obs_{t+c}), each (B, D), for anchors (slot, t)."""
        return self.obs[slot, t], self.obs[slot, t + 1], self.obs[slot, t + c]

    def sample_states(self, batch: int, rng: np.random.Generator | None = None,
                      field: Literal["obs", "xy"] = "obs") -> np.ndarray:
        """Observations (B, D), or with ``field="xy"`` achieved goals (B, 2), uniform over every stored
        state s_0 … s_T of every kind (RND, docs/algorithm.md §3.6)."""
        rng = rng or self.rng
        s = self._pick(self._all, batch, rng, "stored")
        return getattr(self, field)[s, rng.integers(0, self.T + 1, batch)]

    def sample_value(
        self,
        batch: int,
        rng: np.random.Generator | None = None,
        future_prob: float = 0.8,
        window: int = 200,
    ) -> dict[str, np.ndarray]:
        """V batch (algorithm.md §3.7): transitions uniform over B (all kinds); with probability ``future_prob`` the
        goal is φ(s_{t+k}) of the same episode, k ~ U{1 … min(window, T − t)}, else φ of a uniform buffer
        state; φ from the current cache.

        Keys: ``obs`` (B, D), ``phi`` (B, 2), ``next_obs`` (B, D), ``next_phi`` (B, 2), ``goal`` (B, 2),
        ``future`` (B,) bool (which goals are hindsight futures)."""
        rng = rng or self.rng
        s = self._pick(self._all, batch, rng, "stored")
        t = rng.integers(0, self.T, batch)
        span = np.minimum(window, self.T - t)
        k = 1 + np.floor(rng.random(batch) * span).astype(np.int64)
        future = rng.random(batch) < future_prob
        rs = self._pick(self._all, batch, rng, "stored")
        rt = rng.integers(0, self.T + 1, batch)
        goal = np.where(future[:, None], self.phi[s, t + k], self.phi[rs, rt])
        return {
            "obs": self.obs[s, t],
            "phi": self.phi[s, t],
            "next_obs": self.obs[s, t + 1],
            "next_phi": self.phi[s, t + 1],
            "goal": goal.astype(np.float32),
            "future": future,
        }

    # ------------------------------------------------------------------ planner pool
    def pool_slots(self, max_episodes: int = 400) -> np.ndarray:
        """Slots of the most recent ``max_episodes`` episodes (all kinds), oldest first; with ``keep_pretrain``
        every pretraining episode first (up to ``max_episodes``), then the most recent training ones."""
        if max_episodes <= 0:
            return self._all[:0].copy()
        if not self.keep_pretrain:
            return self._all[-max_episodes:].copy()
        pre = self._pretrain[-max_episodes:]
        room = max_episodes - pre.size
        keep = np.concatenate([pre, self._train[-room:] if room > 0 else self._train[:0]])
        return keep[np.argsort(self.insert_seq[keep], kind="stable")]

    def pool_arrays(self, max_episodes: int = 400) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The planner pool (docs/algorithm.md §5.8, §3.14): every state of the most recent ``max_episodes`` episodes.

        Returns obs (P, D), xy (P, 2), φ (P, 2) with P = n·(T+1); state i belongs to episode
        ``pool_slots()[i // (T+1)]`` at step ``i % (T+1)`` (see :meth:`pool_index`)."""
        s = self.pool_slots(max_episodes)
        return (
            self.obs[s].reshape(-1, self.obs_dim),
            self.xy[s].reshape(-1, 2),
            self.phi[s].reshape(-1, 2),
        )

    def pool_index(self, max_episodes: int = 400) -> tuple[np.ndarray, np.ndarray]:
        """(slot, t) of every pool state, each (P,), in :meth:`pool_arrays` order."""
        s = self.pool_slots(max_episodes)
        return np.repeat(s, self.T + 1), np.tile(np.arange(self.T + 1), s.size)

    # ------------------------------------------------------------------ export / import (no pickle)
    def state_dict(self) -> dict[str, np.ndarray]:
        """Plain numpy arrays of the filled slots (oldest first) for ``np.savez`` without pickle."""
        s = self._all
        out = {k: getattr(self, k)[s] for k in _STATE_FIELDS + _STEP_FIELDS + _SLOT_FIELDS + ("phi",)}
        out["meta"] = np.array([self.n_slots * self.T, self.T, self.obs_dim, self.act_dim, self.insert_count])
        return out

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        """Restore from :meth:`state_dict` (or an ``np.load`` of it). Shapes must match; if fewer slots
        exist here, the newest episodes are kept. Insertion order and ``insert_count`` are preserved; the
        episodes fill the first slots, oldest first (see :meth:`_next_slot`)."""
        _, T, D, A, count = (int(x) for x in d["meta"])
        if (T, D, A) != (self.T, self.obs_dim, self.act_dim):
            want = (self.T, self.obs_dim, self.act_dim)
            raise ValueError(f"buffer shape (T, D, A) = {(T, D, A)} does not match {want}")
        seq = np.asarray(d["insert_seq"])[-self.n_slots :]
        self.insert_seq[:] = -1
        n = seq.size
        slots = np.arange(n)
        self._phi_fn = None  # call set_phi with the restored φ before adding new episodes
        for k in _STATE_FIELDS + _STEP_FIELDS + _SLOT_FIELDS + ("phi",):
            getattr(self, k)[slots] = np.asarray(d[k])[len(d[k]) - n :]
        self.insert_count = count
        self._refresh_slot_lists()

    def save_npz(self, path: str) -> None:
        """Write :meth:`state_dict` to a compressed ``.npz`` (``--save-buffer``, docs/algorithm.md §5.15)."""
        np.savez_compressed(path, **self.state_dict())

    def load_npz(self, path: str) -> None:
        with np.load(path, allow_pickle=False) as f:
            self.load_state_dict({k: f[k] for k in f.files})
