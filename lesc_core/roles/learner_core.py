"""The learner's algorithm, with no transport (issue 9): replay B, every network, the phases, p, the
update-to-data ratios, φ commits and checkpoints. (Past 400 lines on purpose: phases, ratios, the rate
limit, φ commits and the checkpoint state all read and move the same counters; one class keeps that
invariant in one place.) :class:`lesc_core.roles.learner.Learner` is the node that holds
it (subscriptions, decoding, served keys, publish cadence); serial and distributed runs use the same core.

Phases (algorithm.md §3.1)::

    collect  (random-start pretrain episodes)  ->  fit (φ round 0, V pre-train, RND catch-up)
             ->  train (Algorithm 2)  ->  done (max_env_steps reached)

Every trainable part but φ sits behind one interface, ``step(replay, rng, stats) -> metrics``, and is owed
``utd × env steps since its base − updates done`` steps (algorithm.md §3.11); the ratios live in one table,
:func:`~lesc_core.roles.ratios.update_ratios`. φ trains in rounds every I training episodes (algorithm.md
§3.5). Long jobs (φ rounds,
pre-training) run as generators in slices, so a distributed learner stays live.

The core knows no topic and no bytes: it takes decoded messages (``ingest_batch(header, arrays)``,
``ingest_summary``, ``ingest_eval``, ``ingest_low_status``, ``ingest_low_actor``) and reports what the node must
publish as typed values: ``outbox`` (new :class:`PoolEpisode` s), ``stale`` (bundles whose networks changed),
``urgent`` (bundles to send now: the end of ``fit``, a φ commit, a resume) and :meth:`LearnerCore.new_bundle`
(a :class:`Bundle`, header and tensors).
"""

from __future__ import annotations

import math
import time
import uuid
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch

from lesc_core.agent.factory import flat_sac, high_sac, low_sac, phi_learner, rnd_learner, value_learner
from lesc_core.agent.replay import Episode, EpisodeReplay
from lesc_core.agent.sac import SAC
from lesc_core.config import RunConfig
from lesc_core.envs import env_spec, make_env
from lesc_core.roles.assembly import EpisodeAssembler
from lesc_core.roles.ratios import Ratio, update_ratios
from lesc_core.wire import bundles as B
from lesc_core.wire import messages as wire
from lesc_core.wire.bundles import load_into, pack

MetricsSink = Callable[[dict[str, Any]], None]
BUNDLES = (B.ACTOR, B.PLANNER)


def exploration_probability(successes: list[bool] | deque[bool], window: int) -> float:
    """p = σ(1 − 20·f), f = success fraction of the last ``window`` training episodes (algorithm.md §3.10)."""
    recent = list(successes)[-window:]
    f = float(np.mean(recent)) if recent else 0.0
    return 1.0 / (1.0 + math.exp(-(1.0 - 20.0 * f)))


def phi_move(old: np.ndarray, new: np.ndarray) -> dict[str, float]:
    """How far a φ commit moved the subgoal space (SPEC revision R3), on the same states (N, 2):
    ``phi_rms_move`` = sqrt(mean ‖φ_new − φ_old‖²), ``phi_rms_move_rel`` = that over φ_old's RMS spread,
    ``phi_scale_ratio`` = φ_new's RMS spread over φ_old's (spread: RMS distance from the mean)."""
    old, new = np.asarray(old, np.float64), np.asarray(new, np.float64)
    spread_old = float(np.sqrt(((old - old.mean(0)) ** 2).sum(1).mean()))
    spread_new = float(np.sqrt(((new - new.mean(0)) ** 2).sum(1).mean()))
    rms = float(np.sqrt(((new - old) ** 2).sum(1).mean()))
    return {"phi_rms_move": rms, "phi_rms_move_rel": rms / max(spread_old, 1e-12),
            "phi_scale_ratio": spread_new / max(spread_old, 1e-12)}


class Component(Protocol):
    """What the learner trains: one gradient step on a batch it draws from B."""

    def step(self, replay: EpisodeReplay, rng: np.random.Generator, stats: bool = True) -> dict[str, float]: ...


class SACStep:
    """A SAC behind the component interface: ``sample(replay, rng)`` draws its batch."""

    def __init__(self, sac: SAC, sample: Callable[[EpisodeReplay, np.random.Generator], dict[str, np.ndarray]]):
        self.sac, self.sample = sac, sample

    def step(self, replay: EpisodeReplay, rng: np.random.Generator, stats: bool = True) -> dict[str, float]:
        return self.sac.update(self.sample(replay, rng), stats=stats)


@dataclass(frozen=True)
class PoolEpisode:
    """One episode of the planner's pool: its header, obs (T + 1, D) and xy (T + 1, 2)."""

    header: wire.PoolHeader
    obs: np.ndarray
    xy: np.ndarray


@dataclass(frozen=True)
class Bundle:
    """A new version of a weights bundle: its header and its tensors by key."""

    header: wire.WeightsHeader
    tensors: dict[str, np.ndarray]


class LearnerCore:
    """Holds B and all learners; the node calls ``ingest_*``, :meth:`work` and publishes what it reports."""

    def __init__(self, config: RunConfig, metrics: MetricsSink | None = None,
                 clock: Callable[[], float] = time.monotonic, split: bool = False, boot: str | None = None) -> None:
        self.cfg, self.clock = config, clock
        # this process's boot id (given by a supervisor, which then accepts only its statuses; else random):
        # actors reset their in-flight count when it changes
        self.boot = boot or uuid.uuid4().hex[:8]
        self.emit = metrics or (lambda record: None)
        spec = env_spec(config.env)
        env = make_env(config.env, **config.env_kwargs)
        self.act_low = env.action_space.low.astype(np.float32)
        self.act_high = env.action_space.high.astype(np.float32)
        self.success_radius = float(env.unwrapped.success_radius)  # r_succ, for the high level's relabel (R25)
        env.close()
        self.T, self.D, self.A, self.c = config.horizon(), spec.obs_dim, spec.act_dim, config.task.c
        self.flat = config.algo == "flat"
        self.split = split and not self.flat  # the low SAC runs in a LowLearner process (issue 9)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.replay = EpisodeReplay(config.buffer_transitions, self.T, self.D, self.A, seed=config.seed,
                                    keep_pretrain=config.pretrain.keep_episodes)
        self._build_learners()
        self.phase = "train" if self.flat or config.pretrain.episodes == 0 else "collect"
        self.env_steps = 0
        self.env_steps_pretrain = 0
        self.env_steps_received = 0  # steps in batches ingested, complete episode or not
        self.received_by_actor: Counter[str] = Counter()  # lets an actor tell its own steps in flight
        self.episodes_train = 0
        self.train_start = 0
        self.updates: Counter[str] = Counter()
        self.base_steps = 0  # ratio bases, moved on resume without a buffer
        self.base_updates: Counter[str] = Counter()
        self.counters: Counter[str] = Counter()
        self.successes: deque[bool] = deque(maxlen=config.explore.p_window)
        self.evals: deque[float] = deque(maxlen=config.freeze.window)  # the newest validation success rates
        self.low_frozen = False  # freeze.success reached (HESS's early stop): no φ round, no π_l update
        self.high_stats: dict[str, float] = {}  # the last π_h update's statistics, logged as high_* (not checkpointed)
        self.versions = {"actor": 0, "planner": 0, "phi": 0, "v": 0, "rnd": 0}
        self.pool_ids: deque[str] = deque()  # the planner pool's evictable episode ids, oldest first
        self.pool_pinned: list[str] = []  # R20 (pretrain.keep_episodes): pretraining ids, never evicted
        self.pool: dict[str, PoolEpisode] = {}  # the pool's episodes by id (pinned and evictable)
        self.assembler = EpisodeAssembler(self.T, self.counters)
        self._job: Iterator[None] | None = None
        self._phi_round_due = False
        self.low_status: wire.LowLearnerStatus | None = None
        self.awaiting_low = False  # split, at the budget: the low learner still pays its owed updates
        self.outbox: list[PoolEpisode] = []  # new pool episodes for the node to publish, in order
        self.stale: set[str] = set(b for b in BUNDLES if not (self.flat and b == "planner"))
        self.urgent: set[str] = set(self.stale) if self.phase == "train" else set()
        self.should_stop: Callable[[], bool] = lambda: False  # a distributed node sets its stop event's is_set

    # ------------------------------------------------------------------ construction, ratios
    def _build_learners(self) -> None:
        cfg, D = self.cfg, self.D
        self.components: dict[str, Component] = {}
        if self.flat:
            self.flat_sac = flat_sac(cfg, D, self.act_low, self.act_high)
            self.components["flat"] = SACStep(self.flat_sac, lambda r, g: r.sample_flat(cfg.flat.batch_size, g))
            return
        self.high = high_sac(cfg, D)
        self.low = low_sac(cfg, D, self.act_low, self.act_high)
        self.phi = phi_learner(cfg, D)
        self.rnd = rnd_learner(cfg, D)
        self.value = value_learner(cfg, D)
        self.components = {
            "low": SACStep(self.low, lambda r, g: r.sample_low(cfg.low.batch_size, g, cfg.low.relative_goal,
                                                                 cfg.low.relabel, cfg.task.c, cfg.low.pretrain_share,
                                                                 cfg.low.egocentric)),
            "high": SACStep(self.high, lambda r, g: r.sample_high(cfg.high.batch_size, self.c, g, cfg.high.relabel,
                                                                   self.success_radius)),
            "rnd": self.rnd,
            "v": self.value,
        }
        self.replay.set_phi(self.phi.committed_numpy)

    def ratios(self) -> dict[str, Ratio]:
        """The ratios this learner pays (:func:`~lesc_core.roles.ratios.update_ratios`): all of them, less π_l's
        when the low learner pays it (split) or it is frozen."""
        table = update_ratios(self.cfg)
        if self.split or self.low_frozen:
            table.pop("low", None)
        return table

    def _ratio(self, key: str) -> Ratio:
        """``ratios()[key]``; a low SAC paid elsewhere (split) or frozen keeps its configured ratio."""
        return self.ratios().get(key) or update_ratios(self.cfg)[key]

    def _ready(self, key: str) -> bool:
        return key != "high" or self.replay.n_high_transitions(self.c) >= self.cfg.high.min_transitions

    # ------------------------------------------------------------------ ingestion
    def ingest_batch(self, h: wire.BatchHeader, arrays: dict[str, np.ndarray]) -> None:
        """One decoded TransitionBatch: assembled into episodes (complete ones are stored), then counted as
        received unless it was a replay, so a flood of copies cannot make an actor think its steps arrived.
        The assembler raises on a batch that does not fit its episode; the node counts that as malformed."""
        replay = self.assembler.is_replay(h)
        try:
            for episode_id, episode in self.assembler.feed(h, arrays, self.clock()):
                self._insert(episode_id, episode)
        finally:  # a batch the assembler refuses still arrived: the actor's steps in flight must drain
            if not replay:  # a copy of a batch counted once counts nothing
                self.env_steps_received += h.n
                self.received_by_actor[h.actor] += h.n

    def drop_stale_episodes(self) -> None:
        """Store the episodes the assembler gives up waiting for (their last batch is overdue)."""
        for episode_id, episode in self.assembler.drop_stale(self.clock()):
            self._insert(episode_id, episode)

    def ingest_summary(self, s: wire.EpisodeSummary) -> None:
        """An actor's episode summary: logged to the metrics."""
        self._log_episode(s)

    def ingest_eval(self, msg: wire.EvalResult) -> None:
        """An evaluation: a validation one may freeze the run; a reported one is logged and read by nothing."""
        if msg.run != self.cfg.run:
            self.malformed(f"eval/{msg.evaluator}", f"an evaluation of run {msg.run!r}")
        elif msg.env_steps > self.env_steps:  # of a learner before this one's resume: weights this run no longer has
            self.counters["eval_from_before_resume"] += 1
        elif msg.purpose == "validation":  # the freeze's own episodes; logged apart from the reported curve
            self.emit({"role": "evaluator", "id": msg.evaluator, "eval": "validation", "env_steps": msg.env_steps,
                       "updates": sum(self.updates.values()), "validation_success_rate": msg.success_rate,
                       "validation_episodes": msg.episodes, "weights_version": msg.weights_version})
            self._note_validation(msg.success_rate)
        else:  # the reported evaluation: logged, and read by nothing in training
            self.emit({"role": "evaluator", "id": msg.evaluator, "eval": "report", "env_steps": msg.env_steps,
                       "updates": sum(self.updates.values()), "eval_success_rate": msg.success_rate,
                       "eval_steps_mean": float(np.mean(msg.steps)),
                       "eval_final_dist": float(np.mean(msg.final_dist)), "weights_version": msg.weights_version})

    @property
    def wants_validation(self) -> bool:
        """True while a validation evaluation could still freeze the run (``freeze`` set, train phase, not frozen)."""
        return self.cfg.freeze.success is not None and not self.flat and not self.low_frozen and self.phase == "train"

    def _note_validation(self, success_rate: float) -> None:
        """HESS's early stop (``freeze``): freeze φ and π_l once the mean of the last ``freeze.window``
        validation evaluations of the train phase reaches ``freeze.success``. For good: the run keeps its frozen
        low level. An evaluation of the pretraining policies (before the train phase) does not enter the window."""
        if self.phase != "train":
            return
        self.evals.append(float(success_rate))
        self._freeze_if_due()

    def _freeze_if_due(self) -> None:
        """Freeze once the window holds ``freeze.window`` evaluations with a mean of at least ``freeze.success``;
        checked at each evaluation and at a resume, where a changed window (``--force``) may already be met."""
        target, window = self.cfg.freeze.success, self.cfg.freeze.window
        if (target is None or self.flat or self.low_frozen or self.phase != "train" or len(self.evals) < window
                or float(np.mean(self.evals)) < target):
            return
        self.low_frozen, self._phi_round_due = True, False
        self.emit({"role": "learner", "event": "freeze", "env_steps": self.env_steps,
                   "updates": sum(self.updates.values()), "validation": list(self.evals)})

    def ingest_low_status(self, status: wire.LowLearnerStatus) -> None:
        """Split learner: the low learner's status carries its update count."""
        self.low_status = status
        self.updates["low"] = status.updates_low

    def ingest_low_actor(self, tensors: dict[str, np.ndarray]) -> None:
        """Split learner: the low learner's newest π_l (a ``low`` bundle's tensors) into ``self.low.actor``."""
        load_into(self.low.actor, tensors, B.LO_ACTOR)
        self.stale.add("actor")

    def _insert(self, episode_id: str, ep: Episode) -> None:
        self.replay.add(ep)
        self.env_steps += self.T
        if ep.kind == "pretrain":
            self.env_steps_pretrain += self.T
        else:
            self.episodes_train += 1
            self.successes.append(bool(ep.success.any()))
            if not self.flat and not self.low_frozen and self.episodes_train % self.cfg.phi.round_interval == 0:
                self._phi_round_due = True
        if not self.flat:
            self._add_to_pool(episode_id, ep)

    def _add_to_pool(self, episode_id: str, ep: Episode) -> None:
        header = wire.PoolHeader(run=self.cfg.run, episode=episode_id, kind=ep.kind,
                                 insert_seq=self.replay.insert_count - 1)
        entry = PoolEpisode(header, ep.obs.copy(), ep.xy.copy())  # never a view the replay may overwrite
        pinned = self.cfg.pretrain.keep_episodes and ep.kind == "pretrain"
        (self.pool_pinned if pinned else self.pool_ids).append(episode_id)
        self.pool[episode_id] = entry
        while len(self.pool_pinned) + len(self.pool_ids) > self.cfg.plan.pool_episodes:
            gone = self.pool_ids.popleft() if self.pool_ids else self.pool_pinned.pop(0)
            self.pool.pop(gone, None)
        self.outbox.append(entry)

    def pool_order(self) -> list[str]:
        """The pool's episode ids: pinned pretraining episodes first, then the evictable ones, oldest first."""
        return [*self.pool_pinned, *self.pool_ids]

    def malformed(self, key: str, reason: str) -> None:
        """Count a message on ``key`` that could not be used; the first of each kind goes to the metrics."""
        kind = key.split("/", 1)[0]
        self.counters[f"malformed_{kind}"] += 1
        if self.counters[f"malformed_{kind}"] == 1:
            self.emit({"role": "learner", "event": "malformed", "key": key, "reason": reason})

    def _alarm(self, counter: str, message: str) -> None:
        """Count a numerical fault; the first of each kind goes to the metrics as an ``alarm`` event."""
        self.counters[counter] += 1
        if self.counters[counter] == 1:
            self.emit({"role": "learner", "event": "alarm", "counter": counter, "message": message,
                       "env_steps": self.env_steps})

    def _log_episode(self, s: wire.EpisodeSummary) -> None:
        rec: dict[str, Any] = {"role": "actor", "id": s.actor, "env_steps": self.env_steps,
                               "updates": sum(self.updates.values()), "kind": s.kind, "return": s.ret,
                               "success": s.success, "p": self.p, "episodes_train": self.episodes_train,
                               "fallbacks": sum(s.fallbacks.values()), "explore": s.sources.get("explore", 0),
                               "env_steps_per_s": s.env_steps_per_s}
        if s.alpha_mean is not None:
            rec["alpha"] = s.alpha_mean
            rec["landmark_reachable"] = rec["path_found"] = s.landmark_reachable
        for k in ("subgoal_dist_start", "subgoal_dist_end", "subgoal_reached", "max_travel", "maze_progress",
                  "outward_step", "hl_action_norm"):
            if getattr(s, k) is not None:
                rec[k] = getattr(s, k)
        self.emit(rec)

    # ------------------------------------------------------------------ p, allowance, status
    @property
    def p(self) -> float:
        mode = self.cfg.explore.p_mode
        if mode == "off" or self.flat:
            return 0.0
        if mode == "fixed":
            return self.cfg.explore.p_fixed
        return exploration_probability(self.successes, self.cfg.explore.p_window)

    def env_steps_allowed(self) -> int:
        """Rate limit (algorithm.md §5.5): an actor waits while ``env_steps`` + its own steps in flight ≥ this.

        ``env_steps`` counts complete, stored episodes only, so steps of an episode that was dropped
        (stale, seq gap) never hold the limit shut. Liveness: whenever the learner owes no update it
        is able to run, at least ``max(rate_slack, T)`` more steps are allowed, so the limit can stop
        growing only while the learner is working (issue 13: pretrain episodes that completed after
        the fit left the train phase with owed low updates but no training episode to run them on).
        """
        if self.phase == "collect":  # + T: a learner resumed without its buffer re-collects its episodes
            return max(self.cfg.pretrain.episodes * self.T, self.env_steps + self.T)
        if self.phase in ("fit", "done"):
            return self.env_steps
        key = self._paced_by()
        utd = max(self._ratio(key).utd, 1e-9)
        done = self.updates[key] - self.base_updates[key]
        allowed = max(self.train_start, self.base_steps) + int(done / utd) + self.cfg.utd.rate_slack
        if self.split and not self.low_frozen:  # the low learner keeps its own ratio base (it may have restarted)
            covered = self.low_status.env_steps_covered if self.low_status else self.train_start
            allowed = max(covered, self.train_start) + self.cfg.utd.rate_slack
        if self.idle_reason() is not None:
            allowed = max(allowed, self.env_steps + max(self.cfg.utd.rate_slack, self.T))
        return allowed

    def idle_reason(self) -> str | None:
        """Why the learner cannot make progress on its own now, or None while it has work it can do."""
        if self.phase == "collect":
            return f"waiting for pretrain episodes ({self.replay.n_episodes}/{self.cfg.pretrain.episodes})"
        if self.phase == "fit":
            return None
        if self.phase == "done":
            return "done; waiting for the low learner's owed updates" if self.awaiting_low else "done"
        if self._job is not None or (self._phi_round_due and self.replay.n_episodes):
            return None
        if self.replay.n_train_episodes == 0:
            return "waiting for the first training episode"
        if self.split and not self.low_frozen:
            return None if self.low_status is not None else "waiting for the low learner"
        if self._owed(self._paced_by()) == 0:
            return "waiting for env steps (no update owed)"
        return None

    def status(self) -> wire.LearnerStatus:
        return wire.LearnerStatus(
            run=self.cfg.run, boot=self.boot, phase=self.phase, env_steps=self.env_steps,
            env_steps_pretrain=self.env_steps_pretrain,
            env_steps_received=self.env_steps_received, received_by_actor=dict(self.received_by_actor),
            env_steps_allowed=self.env_steps_allowed(), episodes_train=self.episodes_train, p=self.p,
            p_mode=self.cfg.explore.p_mode, updates=dict(self.updates), versions=dict(self.versions),
            buffer_transitions=len(self.replay), counters=dict(self.counters), stop=self.phase == "done",
            idle_reason=self.idle_reason(), train_start=self.train_start, low_frozen=self.low_frozen,
        )

    def _paced_by(self) -> str:
        """The component whose updates pace the rate limit: the low SAC (or the flat one), π_h once frozen."""
        return "flat" if self.flat else "high" if self.low_frozen else "low"

    @property
    def done(self) -> bool:
        return self.phase == "done"

    # ------------------------------------------------------------------ weights
    def actor_bundle(self) -> dict[str, np.ndarray]:
        if self.flat:
            return pack({B.FLAT_ACTOR: self.flat_sac.actor})
        return pack({B.HI_ACTOR: self.high.actor, B.LO_ACTOR: self.low.actor, B.PHI: self.phi.committed})

    def planner_bundle(self) -> dict[str, np.ndarray]:
        return pack({B.PHI: self.phi.committed, B.VALUE: self.value.net, B.RND_PREDICTOR: self.rnd.predictor,
                     B.RND_TARGET: self.rnd.target})

    def new_bundle(self, bundle: str) -> Bundle | None:
        """A new version of ``bundle`` (header and tensors), or None — counted and alarmed — when a weight is not
        finite: poisoned weights are never shipped."""
        self.stale.discard(bundle)
        self.urgent.discard(bundle)
        tensors = self.actor_bundle() if bundle == B.ACTOR else self.planner_bundle()
        if not all(np.isfinite(t).all() for t in tensors.values()):
            self._alarm(f"nonfinite_bundle_{bundle}", f"the {bundle} bundle has non-finite weights; not published")
            return None
        self.versions[bundle] += 1
        self.versions["v"] = self.updates["v"] + self.updates["v_offline"]
        self.versions["rnd"] = self.updates["rnd"]
        header = wire.WeightsHeader(
            run=self.cfg.run, bundle=bundle, version=self.versions[bundle], boot=self.boot,
            phi_version=self.versions["phi"], rnd_version=self.versions["rnd"], v_version=self.versions["v"],
            env_steps=self.env_steps, updates=sum(self.updates.values()), created_ns=time.time_ns(),
            config_hash=self.cfg.config_hash(), obs_dim=self.D, act_dim=self.A,
        )
        return Bundle(header, tensors)

    def _mark_all_urgent(self) -> None:
        new = {b for b in BUNDLES if not (self.flat and b == "planner")}
        self.stale |= new
        self.urgent |= new

    # ------------------------------------------------------------------ work
    def _owed(self, key: str, cap: int | None = None) -> int:
        """Updates component ``key`` is owed now, at most ``cap``."""
        r = self._ratio(key)
        since = self.train_start if r.since == "train" else 0
        steps = self.env_steps - max(since, self.base_steps)
        owed = max(0, int(r.utd * steps) - (self.updates[key] - self.base_updates[key]))
        return owed if cap is None else min(owed, cap)

    def _update(self, key: str, n: int, count_as: str | None = None) -> dict[str, float]:
        """Run ``n`` steps of component ``key``, counted under ``count_as`` (default ``key``); only the last
        step returns metrics (no device-to-host copy per update)."""
        info: dict[str, float] = {}
        comp = self.components[key]
        for i in range(n):
            info = comp.step(self.replay, self.rng, stats=i == n - 1)
            if info.get("skipped_nonfinite"):
                self._alarm(f"nonfinite_{key}", f"{key}: a non-finite loss; the update was skipped")
            self.updates[count_as or key] += 1
        if n:
            self.stale.add("actor" if key in ("low", "high", "flat") else "planner")
        return info

    def _fit_job(self) -> Iterator[None]:
        """Phase ``fit``: φ round 0 → V pre-training → RND catch-up, in slices; then publish."""
        cfg = self.cfg
        self._fit_rnd_input()
        yield from self._phi_round(cfg.phi.round0_steps, lam=0.0, catchup=0)
        left = cfg.value.pretrain_steps
        while left > 0:
            n = min(left, cfg.phi.slice_steps)
            self._update("v", n, count_as="v_offline")
            left -= n
            yield
        while (owed := self._owed("rnd")) > 0:
            self._update("rnd", min(owed, cfg.phi.slice_steps))
            yield
        self.phase = "train"
        self.train_start = self.env_steps
        self.emit({"role": "learner", "event": "fit_done", "env_steps": self.env_steps,
                   "updates": sum(self.updates.values())})
        self._mark_all_urgent()

    def _phi_round(self, steps: int, lam: float, catchup: int) -> Iterator[None]:
        """One φ round in slices (algorithm.md §3.5), then V catch-up on the new φ and the commit."""
        cfg = self.cfg
        self.phi.begin_round(self.replay, lam)
        left, info = steps, {}
        while left > 0:
            n = min(left, cfg.phi.slice_steps)
            info = self.phi.train_steps(n, self.replay, self.rng)
            self.updates["phi"] += n
            left -= n
            yield
        self.phi.end_round()
        if self.phi.round_index > 1:  # not round 0: the cache held a random φ
            slots = self.replay.all_slots()
            n = min(20_000, len(self.replay))
            s, t = self.rng.choice(slots, n), self.rng.integers(0, self.T + 1, n)
            obs, old = self.replay.obs[s, t], self.replay.phi[s, t]
            if cfg.phi.align_on_commit:
                info = {**info, **self.phi.align_to(obs, old)}
            info = {**info, **phi_move(old, self.phi.phi_numpy(obs))}
        # V and the φ cache move together: the buffer's cache switches to the new φ first.
        self.phi.commit()  # bundles carry the committed φ, labelled with its version, from here on
        self.versions["phi"] += 1
        self.replay.set_phi(self.phi.committed_numpy)
        left = catchup
        while left > 0:
            n = min(left, cfg.phi.slice_steps)
            self._update("v", n, count_as="v_offline")
            left -= n
            yield
        self.emit({"role": "learner", "event": "phi_commit", "phi_version": self.versions["phi"],
                   "env_steps": self.env_steps, "updates": sum(self.updates.values()), **info})
        if self.phase == "train":
            self._mark_all_urgent()
        else:
            self.stale |= {"actor", "planner"}

    def _advance_job(self, slices: int) -> None:
        for _ in range(slices):
            if self._job is None:
                return
            try:
                next(self._job)
            except StopIteration:
                self._job = None

    def work(self, max_slices: int | None = None, max_updates: int | None = None) -> None:
        """Advance the phase and run what is owed: at most ``max_slices`` slices of a long job and
        ``max_updates`` updates per component (None: all of it, the serial mode)."""
        cfg = self.cfg
        if self.phase == "collect" and self.replay.n_episodes >= cfg.pretrain.episodes:
            self.phase = "fit"
            self._job = self._fit_job()
        slices = max_slices if max_slices is not None else 1_000_000_000
        if self.phase == "fit":
            self._advance_job(slices)
        elif self.phase == "train":
            self._train_work(slices, max_updates)
        if self.env_steps >= cfg.max_env_steps and self.phase in ("collect", "train"):  # R7: a hard budget
            if self.phase == "train" and self._job is None and self.replay.n_train_episodes:
                self._pay_owed()
            self.phase = "done"
            if self.split:  # its low count is final only once the low learner has drained: the node emits it then
                self.awaiting_low = True
            else:
                self.emit_done()

    def emit_done(self) -> None:
        """The ``done`` event: the budget's env steps and every component's final update count. A split
        learner's node calls it once the low learner has paid its owed updates (``awaiting_low`` until then)."""
        self.awaiting_low = False
        self.emit({"role": "learner", "event": "done", "env_steps": self.env_steps,
                   "updates": sum(self.updates.values()), **{f"updates_{k}": v for k, v in self.updates.items()}})

    def _train_work(self, slices: int, max_updates: int | None) -> None:
        cfg = self.cfg
        if self._job is not None:
            self._advance_job(slices)
        elif self._phi_round_due and self.replay.n_episodes:  # a resumed learner may hold no episode yet
            self._phi_round_due = False
            lam = cfg.phi.lam_early if self.episodes_train < cfg.phi.lam_switch_episodes else cfg.phi.lam_late
            self._job = self._phi_round(cfg.phi.steps_per_round, lam, cfg.value.catchup_steps)
            self._advance_job(slices)
        if self.replay.n_train_episodes == 0:
            return
        infos = {key: self._update(key, self._owed(key, max_updates)) for key in self.ratios() if self._ready(key)}
        if infos.get("high"):
            self.high_stats = infos["high"]  # π_h's last q_loss / pi_loss / alpha / entropy / q_mean
        key = self._paced_by()  # a line about every 1,000 env steps of its updates (π_h's once frozen)
        utd = self._ratio(key).utd
        if infos.get(key) and self.updates[key] % max(1, round(1000 * utd)) < max(1, int(utd * self.T)):
            self.emit({"role": "learner", "env_steps": self.env_steps, "updates": sum(self.updates.values()),
                       "p": self.p, "buffer_transitions": len(self.replay),
                       **{f"updates_{k}": v for k, v in self.updates.items()}, **dict(self.counters),
                       **{f"{key}_{k}": v for k, v in infos[key].items() if key != "high"},
                       **{f"high_{k}": v for k, v in self.high_stats.items()}})

    def _pay_owed(self) -> None:
        """At the budget: run every update still owed, so each component ends on its configured ratio (a
        distributed learner pays at most ``max_updates`` per pump and may be behind by the rate slack). In chunks
        of 100, asking ``should_stop`` between them: a SIGTERM during a long debt still ends in a final
        checkpoint (a resumed run pays the rest; issue 35)."""
        for key in self.ratios():
            while self._ready(key) and (n := self._owed(key, 100)) and not self.should_stop():
                self._update(key, n)

    # ------------------------------------------------------------------ checkpoints
    def _checkpointed(self) -> dict[str, Any]:
        if self.flat:
            return {"flat": self.flat_sac}
        return {"high": self.high, "low": self.low, "phi": self.phi, "rnd": self.rnd, "value": self.value}

    def weights_finite(self) -> bool:
        """True when every network weight is finite (checkpoints are only written then)."""
        return all(bool(torch.isfinite(t).all()) for name, t in self.state_dict()[0].items()
                   if t.is_floating_point() and "optim" not in name and "_opt." not in name)

    def state_dict(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """(tensors for safetensors, JSON-able counters) — everything but the replay buffer."""
        tensors: dict[str, torch.Tensor] = {"torch_rng": torch.get_rng_state()}
        for name, comp in self._checkpointed().items():
            tensors.update({f"{name}/{k}": v.detach().cpu().contiguous() for k, v in comp.state_dict().items()})
        state = {
            "phase": self.phase, "env_steps": self.env_steps, "env_steps_pretrain": self.env_steps_pretrain,
            "episodes_train": self.episodes_train, "train_start": self.train_start, "updates": dict(self.updates),
            "counters": dict(self.counters), "successes": list(self.successes), "versions": dict(self.versions),
            "phi_round_due": self._phi_round_due, "numpy_rng": self.rng.bit_generator.state,
            "config_hash": self.cfg.config_hash(), "buffer_episodes": self.replay.n_episodes,
            "freeze": {"low_frozen": self.low_frozen, "validation": list(self.evals)},
        }
        if not self.flat:
            state["phi_rng"] = self.phi.rng.bit_generator.state  # the next round's tie-breaking permutation
        return tensors, state

    def load_state_dict(self, tensors: dict[str, torch.Tensor], state: dict[str, Any], with_buffer: bool) -> None:
        """Restore from :meth:`state_dict`. Without the buffer the UTD bases move to now, so the
        learner does not try to catch up on updates for data it no longer holds."""
        rnd_reinit = not self.flat and self._rnd_input_changed(tensors)
        saved_box = tensors.get("high/actor.high")
        if not self.flat and saved_box is not None and not torch.equal(saved_box, self.high.actor.high.cpu()):
            self.emit({"role": "learner", "event": "high_box_changed", "env_steps": int(state["env_steps"]),
                       "from": saved_box.tolist(), "to": self.high.actor.high.tolist()})
        for name, comp in self._checkpointed().items():
            if name == "rnd" and rnd_reinit:
                continue
            p = name + "/"
            comp.load_state_dict({k[len(p):]: v for k, v in tensors.items() if k.startswith(p)})
        torch.set_rng_state(tensors["torch_rng"])
        self.phase = {"fit": "collect", "done": "train"}.get(state["phase"], state["phase"])
        self.env_steps, self.env_steps_pretrain = state["env_steps"], state["env_steps_pretrain"]
        self.episodes_train, self.train_start = state["episodes_train"], state["train_start"]
        self.updates = Counter(state["updates"])
        self.counters.clear()
        self.counters.update(state["counters"])  # the assembler shares this Counter
        self.successes.extend(bool(s) for s in state["successes"])
        self.versions.update(state["versions"])
        self._phi_round_due = bool(state.get("phi_round_due", False))
        freeze = state.get("freeze", {})  # older checkpoints: not frozen, no evaluations seen
        self.low_frozen = bool(freeze.get("low_frozen", False))
        self.evals.clear()  # the newest freeze.window validation rates; an older checkpoint's "evals" were
        self.evals.extend(float(v) for v in freeze.get("validation", []))  # reported ones and do not count
        self.rng.bit_generator.state = state["numpy_rng"]
        if not self.flat and "phi_rng" in state:  # older checkpoints restart it from the seed
            self.phi.rng.bit_generator.state = state["phi_rng"]
        if not self.flat:
            self.replay.set_phi(self.phi.committed_numpy)
        if not with_buffer:
            self.base_steps, self.base_updates = self.env_steps, Counter(self.updates)
        elif not self.flat:  # re-offer the reloaded episodes to the planner's pool
            for slot in self.replay.pool_slots(self.cfg.plan.pool_episodes):
                ep = self.replay.episode(int(slot))
                self._add_to_pool(f"resumed-{int(self.replay.insert_seq[slot])}", ep)
        if rnd_reinit:
            self._rnd_catch_up(with_buffer)
        self._freeze_if_due()
        if self.phase in ("train", "done"):
            self._mark_all_urgent()

    def _rnd_input_changed(self, tensors: dict[str, torch.Tensor]) -> bool:
        """True when the checkpoint's RND target has other tensors or shapes than ours (``rnd.input``
        changed, R8)."""
        p = "rnd/rnd_target."
        saved = {k[len(p):]: tuple(v.shape) for k, v in tensors.items() if k.startswith(p)}
        ours = {k: tuple(v.shape) for k, v in self.rnd.target.state_dict().items()}
        return bool(saved) and saved != ours

    def _fit_rnd_input(self) -> None:
        """``rnd.input = "obs_norm"``: fix RND's standardisation from the pretraining episodes in B (all of
        B on a re-init, whose first episodes are those)."""
        slots = self.replay.pool_slots(self.replay.n_episodes)[: max(1, self.cfg.pretrain.episodes)]
        if slots.size and self.rnd.fit_input(self.replay.obs[slots].reshape(-1, self.D)):
            self.emit({"role": "learner", "event": "rnd_input_fit", "env_steps": self.env_steps,
                       "updates": sum(self.updates.values()), "episodes": int(slots.size)})

    def _rnd_catch_up(self, with_buffer: bool) -> None:
        """A fresh RND for a changed ``rnd.input``: as in phase ``fit``, rnd.utd × the pretraining steps
        updates on the reloaded buffer (none without one), counted as ``rnd_reinit``."""
        n = int(self.cfg.rnd.utd * self.env_steps_pretrain) if with_buffer and self.replay.n_episodes else 0
        if n:
            self._fit_rnd_input()
        self.emit({"role": "learner", "event": "rnd_reinit", "env_steps": self.env_steps, "input": self.cfg.rnd.input,
                   "updates": sum(self.updates.values()), "catch_up_updates": n})
        self._update("rnd", n, count_as="rnd_reinit")
        self.stale.add("planner")
