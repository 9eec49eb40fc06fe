"""The actor role: one environment, the high-level decisions of Algorithm 2, and transition batches.
(Past 400 lines: the training episode, its diagnostics and the evaluation loop share one env and policy.)

Per training episode (algorithm.md §3.10)::

    read latest p, actor weights, phase
    for t in 0 .. T-1:
        if t % c == 0:
            if u < p:                   ask the planner            -> source = explore
                                        (no reply / warming / ...)  -> source = fallback, below
            elif episodes_train < 300:  a ~ U([-20, 20]^2)         -> source = random
            else:                       a ~ π_h(· | obs ⊕ g)       -> source = policy
            subgoal = φ(obs) + a
        action ~ π_l(· | obs ⊕ φ(obs) ⊕ subgoal); step; append to the outgoing batch

The actor talks only through a :class:`~lesc_core.wire.transport.Transport`; an optional
:class:`ActorObserver` (MCAP recording in ``services``) sees every step, decision and episode.
"""

from __future__ import annotations

import time
import uuid
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from lesc_core.agent.factory import actor_nets
from lesc_core.agent.replay import low_level_input
from lesc_core.config import RunConfig
from lesc_core.envs import GeodesicField, env_spec, make_env
from lesc_core.wire import bundles as B
from lesc_core.wire import messages as wire
from lesc_core.wire.bundles import load_into


class ActorObserver(Protocol):
    """Receives what an actor does (recording, UI). All methods must be cheap."""

    def on_step(self, record: dict[str, Any]) -> None: ...
    def on_decision(self, request: dict[str, Any], reply: dict[str, Any] | None) -> None: ...
    def on_episode(self, summary: wire.EpisodeSummary) -> None: ...


MAX_UNANNOUNCED_VERSIONS = 1000
"""A bundle more than this many versions past the newest its learner's status announced is refused (issue 35):
statuses go out at 10 Hz, bundles at most once per update, so a real learner stays far below it."""

ExploreRecord = tuple[float, bool, float | None]
"""One exploratory decision: (α, path found, outward step in m or None)."""


@dataclass
class _Episode:
    """A training or pre-training episode in progress (:meth:`Actor.run_episode`): its outgoing buffer, the current
    state, the high level's current segment, and what its summary will report."""

    id: str
    kind: str
    goal: np.ndarray
    low_frozen: bool
    buf: dict[str, np.ndarray]
    obs: np.ndarray
    xy: np.ndarray
    xy0: np.ndarray  # where the episode started (max_travel)
    subgoal: np.ndarray = field(default_factory=lambda: np.zeros(2, np.float32))
    hl_action: np.ndarray = field(default_factory=lambda: np.zeros(2, np.float32))
    source: str = "none"
    hl_t0: int = 0  # the current segment's decision step
    ret: float = 0.0
    first_success: int | None = None
    sent_upto: int = 0
    max_travel: float = 0.0
    sources: Counter[str] = field(default_factory=Counter)
    fallbacks: Counter[str] = field(default_factory=Counter)
    explore_log: list[ExploreRecord] = field(default_factory=list)
    hl_norms: list[float] = field(default_factory=list)  # ‖a‖ of π_h's own decisions: does it saturate at the box?
    seg_start: list[float] = field(default_factory=list)  # ‖g − φ(s_t0)‖ at each decision
    seg_end: list[float] = field(default_factory=list)  # ‖g − φ(s_t0+c)‖ at its end: does the low level get there?


def actor_seed(seed: int, actor_index: int) -> int:
    """Actor k's env seed: seed + 1000·(k+1) (algorithm.md §4 pitfall 28)."""
    return seed + 1000 * (actor_index + 1)


class Actor:
    """Runs episodes and publishes them as TransitionBatches on ``transitions/<actor_id>``."""

    def __init__(
        self,
        config: RunConfig,
        transport: Any,
        actor_id: str = "actor-0",
        actor_index: int = 0,
        boot: str | None = None,
        observer: ActorObserver | None = None,
        rate_limit: bool = False,
        sleep: Callable[[float], None] = time.sleep,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        self.cfg = config
        self.tx = transport
        self.id = actor_id
        self.boot = boot or uuid.uuid4().hex[:8]
        self.observer = observer
        self.rate_limit = rate_limit
        self.sleep = sleep
        self.should_stop = should_stop or (lambda: False)
        self.fallbacks_total: Counter[str] = Counter()
        self.spec = env_spec(config.env)
        self.env = make_env(config.env, **config.env_kwargs)
        self.seed = actor_seed(config.seed, actor_index)
        self.rng = np.random.default_rng(self.seed)
        self.noise_rng = np.random.default_rng([self.seed, 1])  # policy exploration noise
        self.T, self.c = config.horizon(), config.task.c
        self.obs_dim, self.act_dim = self.spec.obs_dim, self.spec.act_dim
        self.act_low = self.env.action_space.low.astype(np.float32)
        self.act_high = self.env.action_space.high.astype(np.float32)
        self.flat = config.algo == "flat"
        self.hl_scale = config.high.action_scale
        self._geodesic: tuple[tuple[float, ...], GeodesicField | None] | None = None  # (goal, field) cache
        self._weights_sub = transport.subscribe("weights/actor", newest_only=True)
        self._status_sub = transport.subscribe("status/learner/*", newest_only=True)
        self.status: wire.LearnerStatus | None = None
        self.weights_version = -1
        self.phi_version = -1
        self._weights_boot: str | None = None
        self._config_hash = config.config_hash()
        self.seq = 0
        self.steps_sent = 0
        self._learner_boot: str | None = None  # the learner process the in-flight count refers to
        self._sent_before_boot = 0  # steps sent before that learner started: never in its counts
        self.episodes_run = 0
        self.env_steps = 0
        self.counters: Counter[str] = Counter()
        self._first_reset = True
        self._planner_ms: list[float] = []
        self._xy0 = np.zeros(2, np.float32)  # the current episode's start
        self._build_networks()

    # ------------------------------------------------------------------ weights and status
    def _build_networks(self) -> None:
        nets = actor_nets(self.cfg, self.obs_dim, self.act_low, self.act_high)
        if self.flat:
            self.flat_pi = nets.flat_pi
        else:
            self.hi_pi, self.lo_pi, self.phi = nets.hi_pi, nets.lo_pi, nets.phi

    def load_weights(self, payload: bytes) -> bool:
        """Install an actor bundle; returns False (and counts it) when it is malformed or old."""
        try:
            header, tensors = wire.decode_weights(payload)
            if not wire.of_this_run(header, B.ACTOR, self.obs_dim, self.cfg.run, self._config_hash):
                self.counters["foreign_weights"] += 1  # another run or configuration: never loaded
                return False
            # versions grow within one learner process; a restarted learner (new boot) starts again from
            # its checkpoint's versions, so its bundles are taken although their numbers are lower
            if header.version <= self.weights_version and header.boot == self._weights_boot:
                return False
            if self._unannounced(header):
                self.counters["unannounced_weights"] += 1  # a version jump no learner status named: refused
                return False
            if self.flat:
                load_into(self.flat_pi.net, tensors, B.FLAT_ACTOR)
                self.flat_pi.sync()
            else:
                load_into(self.hi_pi.net, tensors, B.HI_ACTOR)
                load_into(self.lo_pi.net, tensors, B.LO_ACTOR)
                load_into(self.phi.module, tensors, B.PHI)
                for net in (self.hi_pi, self.lo_pi, self.phi):
                    net.sync()
        except Exception as exc:  # noqa: BLE001 - a bad bundle is counted; the old weights stay (issue 10)
            self.counters["malformed_weights"] += 1
            self._last_error = str(exc)
            return False
        self.weights_version, self.phi_version = header.version, header.phi_version
        self._weights_boot = header.boot
        return True

    def _unannounced(self, header: wire.WeightsHeader) -> bool:
        """Whether a bundle claims a version far past what its learner last announced: the status of the same
        learner process (boot) names its newest bundle, and a real learner publishes at most a few between two
        statuses; a forged version 10⁹ would pin every actor to it. Without a status of that boot yet (the
        first bundle, a restarted learner), nothing is refused."""
        st = self.status
        if st is None or st.boot != header.boot:
            return False
        return header.version > st.versions.get(B.ACTOR, 0) + MAX_UNANNOUNCED_VERSIONS

    def told_to_stop(self) -> bool:
        """Whether the learner's status says the run is over: only the learner whose weights this actor runs can
        say so (:func:`~lesc_core.wire.messages.stops_the_run`); the supervisor stops a finished run's roles anyway."""
        return wire.stops_the_run(self.status, self._weights_boot)

    def refresh(self) -> None:
        """Take the newest learner status and weights that arrived (non-blocking), the status first so that
        the bundle is checked against it."""
        st = self._status_sub.latest()
        if st is not None:
            try:
                self.status = wire.decode_json(st.payload, wire.LearnerStatus)
            except Exception:  # noqa: BLE001
                self.counters["malformed_status"] += 1
        msg = self._weights_sub.latest()
        if msg is not None:
            self.load_weights(msg.payload)
        if self.weights_version < 0:
            reply = self.tx.query("weights/actor/latest", b"", timeout=1.0)
            if reply:
                self.load_weights(reply)

    @property
    def phase(self) -> str:
        return self.status.phase if self.status else "collect"

    @property
    def planner_ms(self) -> list[float]:
        """Planner round-trip times (ms) of the current (or last) episode's exploratory decisions."""
        return list(self._planner_ms)

    # ------------------------------------------------------------------ resume
    def rng_state(self) -> dict[str, Any]:
        """The random streams between two episodes, JSON-able: the decisions' (p draws, random subgoals,
        pre-training actions), the policy noise's and the environment's (reset noise). With
        :meth:`load_rng_state` a resumed serial run repeats the uninterrupted one (`services.run.serial`)."""
        state = {"rng": self.rng.bit_generator.state, "noise_rng": self.noise_rng.bit_generator.state,
                 "env_rng": self.env.unwrapped.np_random.bit_generator.state, "episodes_run": self.episodes_run}
        if hasattr(self.env.unwrapped, "inner_rng_state"):  # a gymnasium-robotics maze's own reset streams
            state["env_inner_rng"] = self.env.unwrapped.inner_rng_state()
        return state

    def load_rng_state(self, state: dict[str, Any]) -> None:
        """Continue the streams of :meth:`rng_state`; the environment is not reseeded at its next reset."""
        self.rng.bit_generator.state = state["rng"]
        self.noise_rng.bit_generator.state = state["noise_rng"]
        self.env.unwrapped.np_random.bit_generator.state = state["env_rng"]
        if "env_inner_rng" in state and hasattr(self.env.unwrapped, "load_inner_rng_state"):
            self.env.unwrapped.load_inner_rng_state(state["env_inner_rng"])
        self.episodes_run = int(state["episodes_run"])
        self._first_reset = False

    # ------------------------------------------------------------------ small helpers
    def phi_of(self, obs: np.ndarray) -> np.ndarray:
        """φ(obs) with the actor's current weights; (D,) → (2,)."""
        return self.phi(obs)

    def _decide(self, obs: np.ndarray, xy: np.ndarray, goal: np.ndarray, episode: str, t: int,
                sources: Counter[str], fallbacks: Counter[str], explore_log: list[ExploreRecord]
                ) -> tuple[np.ndarray, str]:
        """One high-level decision (the ``t % c == 0`` branch of Algorithm 2)."""
        st = self.status
        p = st.p if st else 0.0
        source = None
        if self.cfg.explore.p_mode != "off" and self.rng.random() < p:
            action, reason = self._ask_planner(obs, xy, goal, episode, t, explore_log)
            if action is not None:
                return action, "explore"
            fallbacks[reason] += 1
            source = "fallback"
        episodes_train = st.episodes_train if st else 0
        if episodes_train < self.cfg.explore.hl_warmup_episodes:
            action = self.rng.uniform(-self.hl_scale, self.hl_scale, 2).astype(np.float32)
            return action, source or "random"
        x = np.concatenate([obs, goal]).astype(np.float32)
        return self.hi_pi.act(x, deterministic=False, rng=self.noise_rng), source or "policy"

    def _ask_planner(self, obs: np.ndarray, xy: np.ndarray, goal: np.ndarray, episode: str, t: int,
                     explore_log: list[ExploreRecord]) -> tuple[np.ndarray | None, str]:
        req = wire.SelectRequest(
            request_id=f"{self.id}-{self.boot}-{self.seq}-{t}", actor=self.id, episode=episode, t=t,
            obs=obs.tolist(), xy=xy.tolist(), goal=goal.tolist(), phi_version=self.phi_version,
            want_candidates=bool(getattr(self.observer, "want_candidates", False)),  # e.g. for a Foxglove scene
        )
        t0 = time.perf_counter()
        raw = self.tx.query("planner/select", wire.encode_json(req), timeout=self.cfg.system.planner_timeout_s)
        self._planner_ms.append((time.perf_counter() - t0) * 1e3)
        if raw is None:
            reason = getattr(self.tx, "last_query_error", None) or "no_reply"
            if self.observer:
                self.observer.on_decision(req.model_dump(by_alias=True, exclude={"obs"}), None)
            return None, reason
        try:
            reply = wire.decode_json(raw, wire.SelectReply)
        except wire.WireError:
            return None, "malformed"
        if self.observer:
            self.observer.on_decision(req.model_dump(by_alias=True, exclude={"obs"}),
                                      reply.model_dump(by_alias=True))
        if reply.status != "ok" or reply.action is None:
            return None, reply.status
        if reply.versions.get("phi", self.phi_version) != self.phi_version:
            self.counters["phi_version_mismatch"] += 1
        outward = None  # how much farther from the episode's start the chosen candidate lies than s_t
        if "x" in reply.chosen and "y" in reply.chosen:
            cand = np.array([reply.chosen["x"], reply.chosen["y"]])
            outward = float(np.linalg.norm(cand - self._xy0) - np.linalg.norm(xy - self._xy0))
        explore_log.append((float(reply.alpha or 0.0), reply.path_found, outward))
        return np.asarray(reply.action, np.float32), "explore"

    # ------------------------------------------------------------------ the episode
    def _reset(self, random_start: bool) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        seed = self.seed if self._first_reset else None
        self._first_reset = False
        return self.env.reset(seed=seed, options={"random_start": random_start})

    def run_episode(self) -> wire.EpisodeSummary | None:
        """Run one episode in the learner's current phase; None while the learner is fitting."""
        self.refresh()
        if self.status is None and self.rate_limit:
            return None  # a rate-limited actor waits until it has heard from the learner
        phase = self.phase
        if phase in ("fit", "done") or (phase == "train" and self.weights_version < 0):
            return None
        ep = self._begin_episode("pretrain" if phase == "collect" and not self.flat else "train")
        t_start = time.perf_counter()
        for t in range(self.T):
            self._env_step(ep, t, self._action(ep, t))
        return self._end_episode(ep, time.perf_counter() - t_start)

    def _begin_episode(self, kind: str) -> _Episode:
        """Reset the environment (random start for a pre-training episode) and open the episode's buffer."""
        low_frozen = bool(self.status and self.status.low_frozen)
        obs_d, info = self._reset(random_start=kind == "pretrain")
        episode = f"{self.id}-{self.boot}-{self.episodes_run}"
        goal = obs_d["desired_goal"].astype(np.float32)
        T, D, A = self.T, self.obs_dim, self.act_dim
        buf = {
            "obs": np.zeros((T, D), np.float32), "xy": np.zeros((T, 2), np.float32),
            "action": np.zeros((T, A), np.float32), "reward": np.zeros(T, np.float32),
            "success": np.zeros(T, np.uint8), "hl_action": np.zeros((T, 2), np.float32),
            "hl_t0": np.zeros(T, np.int32), "hl_source": np.full(T, wire.SOURCE_CODES["none"], np.uint8),
        }
        self._planner_ms = []
        obs = obs_d["observation"].astype(np.float32)
        xy = np.asarray(info["xy"], np.float32)
        self._xy0 = xy.copy()
        return _Episode(id=episode, kind=kind, goal=goal, low_frozen=low_frozen, buf=buf, obs=obs, xy=xy,
                        xy0=xy.copy())

    def _action(self, ep: _Episode, t: int) -> np.ndarray:
        """The action at step t: uniform in pre-training, π_flat, or π_l toward the current subgoal (after the high
        level's decision at every ``t % c == 0``)."""
        if ep.kind == "pretrain":
            return self.rng.uniform(self.act_low, self.act_high).astype(np.float32)
        if self.flat:
            return self.flat_pi.act(np.concatenate([ep.obs, ep.goal]), False, self.noise_rng)
        phi_s = self.phi_of(ep.obs)
        if t % self.c == 0:
            self._high_level(ep, t, phi_s)
        x = low_level_input(ep.obs, phi_s, ep.subgoal, self.cfg.low.relative_goal, self.cfg.low.egocentric)
        return self.lo_pi.act(x, ep.low_frozen, self.noise_rng)  # frozen: HESS's early stop

    def _high_level(self, ep: _Episode, t: int, phi_s: np.ndarray) -> None:
        """The decision at ``t % c == 0`` (Algorithm 2): ends the previous segment's measure and sets the new
        subgoal φ(s_t) + a."""
        if t > 0:
            ep.seg_end.append(float(np.linalg.norm(phi_s - ep.subgoal)))
        raw, ep.source = self._decide(ep.obs, ep.xy, ep.goal, ep.id, t, ep.sources, ep.fallbacks, ep.explore_log)
        ep.hl_action = np.clip(raw, -self.hl_scale, self.hl_scale).astype(np.float32)
        ep.subgoal = phi_s + raw
        if ep.source == "policy":
            ep.hl_norms.append(float(np.linalg.norm(raw)))
        ep.seg_start.append(float(np.linalg.norm(raw)))
        ep.sources[ep.source] += 1
        ep.hl_t0 = t

    def _env_step(self, ep: _Episode, t: int, action: np.ndarray) -> None:
        """Step the environment, store the transition (and show it to the observer), and send a batch when
        ``system.batch_steps`` steps or the episode are complete."""
        next_d, reward, _term, _trunc, info = self.env.step(action)
        buf, T = ep.buf, self.T
        buf["obs"][t], buf["xy"][t], buf["action"][t] = ep.obs, ep.xy, action
        buf["reward"][t], buf["success"][t] = reward, bool(info["is_success"])
        if ep.kind == "train" and not self.flat:
            buf["hl_action"][t], buf["hl_t0"][t] = ep.hl_action, ep.hl_t0
            buf["hl_source"][t] = wire.SOURCE_CODES[ep.source]
        else:
            buf["hl_t0"][t] = t - t % self.c
        ep.ret += float(reward)
        if info["is_success"] and ep.first_success is None:
            ep.first_success = t
        if self.observer:
            self.observer.on_step(self._step_record(ep.id, t, ep.kind, ep.obs, ep.xy, action, float(reward),
                                                    bool(info["is_success"]), ep.subgoal, ep.hl_action,
                                                    ep.source, ep.goal))
        ep.obs = next_d["observation"].astype(np.float32)
        ep.xy = np.asarray(info["xy"], np.float32)
        ep.max_travel = max(ep.max_travel, float(np.linalg.norm(ep.xy - ep.xy0)))
        self.env_steps += 1
        if t + 1 - ep.sent_upto == self.cfg.system.batch_steps or t == T - 1:
            self._send(buf, ep.sent_upto, t + 1, ep.id, ep.kind, ep.goal, ep.obs, ep.xy, final=t == T - 1)
            ep.sent_upto = t + 1

    def _end_episode(self, ep: _Episode, elapsed: float) -> wire.EpisodeSummary:
        """Close the last segment's measure, publish the episode's summary and hand s_T and the summary to the
        observer."""
        geo = self.geodesic_to(ep.goal)
        along = geo.many(np.concatenate([ep.buf["xy"], ep.xy[None]])) if geo is not None else None
        if ep.seg_start and len(ep.seg_end) < len(ep.seg_start):
            ep.seg_end.append(float(np.linalg.norm(self.phi_of(ep.obs) - ep.subgoal)))
        self.episodes_run += 1
        self.fallbacks_total.update(ep.fallbacks)
        summary = self._summary(ep, elapsed, along)
        self.tx.publish(f"episode/{self.id}", wire.encode_json(summary))
        if self.observer:
            on_final = getattr(self.observer, "on_final_state", None)  # optional: s_T for replay
            if on_final is not None:
                on_final(ep.id, self.T, ep.obs, ep.xy)
            self.observer.on_episode(summary)
        return summary

    def _summary(self, ep: _Episode, elapsed: float, along: np.ndarray | None) -> wire.EpisodeSummary:
        """The episode's summary with its diagnostics: planner latency, α, landmark reachability, outward steps,
        ‖a‖ of π_h, subgoal distances at a segment's start and end, travel and progress along the maze."""
        T, explore_log, seg_end = self.T, ep.explore_log, ep.seg_end
        pm = np.array(self._planner_ms) if self._planner_ms else None
        return wire.EpisodeSummary(
            run=self.cfg.run, actor=self.id, episode=ep.id, kind=ep.kind, length=T, ret=ep.ret,
            success=ep.first_success is not None, first_success_t=ep.first_success,
            final_dist=float(np.linalg.norm(ep.xy - ep.goal)), sources=dict(ep.sources), fallbacks=dict(ep.fallbacks),
            planner_ms_p50=float(np.percentile(pm, 50)) if pm is not None else None,
            planner_ms_p99=float(np.percentile(pm, 99)) if pm is not None else None,
            env_steps_per_s=T / max(elapsed, 1e-9), weights_version=self.weights_version,
            alpha_mean=float(np.mean([e[0] for e in explore_log])) if explore_log else None,
            landmark_reachable=float(np.mean([e[1] for e in explore_log])) if explore_log else None,
            outward_step=float(np.mean(outs)) if (outs := [e[2] for e in explore_log if e[2] is not None]) else None,
            hl_action_norm=float(np.mean(ep.hl_norms)) if ep.hl_norms else None,
            subgoal_dist_start=float(np.mean(ep.seg_start)) if ep.seg_start else None,
            subgoal_dist_end=float(np.mean(seg_end)) if seg_end else None,
            subgoal_reached=float(np.mean(np.array(seg_end) < self.cfg.value.delta)) if seg_end else None,
            max_travel=ep.max_travel,
            maze_progress=float(along[0] - along.min()) if along is not None else None,
        )

    def geodesic_to(self, goal: np.ndarray) -> GeodesicField | None:
        """The env's distance-along-the-maze field to ``goal`` (None for an env without a maze geometry),
        built once per goal."""
        key = tuple(float(v) for v in goal[:2])
        if self._geodesic is None or self._geodesic[0] != key:
            geometry = getattr(self.env.unwrapped, "geometry", None)
            self._geodesic = (key, GeodesicField(geometry, goal) if geometry is not None else None)
        return self._geodesic[1]

    def _send(self, buf: dict[str, np.ndarray], lo: int, hi: int, episode: str, kind: str,
              goal: np.ndarray, final_obs: np.ndarray, final_xy: np.ndarray, final: bool) -> None:
        if self.rate_limit:
            self._wait_for_allowance()
        header = wire.BatchHeader(
            run=self.cfg.run, actor=self.id, boot=self.boot, seq=self.seq, episode=episode, kind=kind,
            t0=lo, n=hi - lo, final=final, weights_version=self.weights_version,
            phi_version=self.phi_version, env_id=self.cfg.env, sent_ns=time.time_ns(),
        )
        arrays = {k: v[lo:hi] for k, v in buf.items()}
        arrays["goal"] = goal
        if final:
            arrays["final_obs"], arrays["final_xy"] = final_obs, final_xy
        self.tx.publish(f"transitions/{self.id}", wire.encode_batch(header, arrays))
        self.seq += 1
        self.steps_sent += hi - lo

    def steps_in_flight(self, st: wire.LearnerStatus) -> int:
        """This actor's steps sent but not yet ingested by the learner that published ``st``.

        A restarted learner (new ``boot``) has counted none of the steps sent before it started, so
        the count restarts from what it reports then (issue 10: in-flight steps that a new learner
        would never receive held the rate limit shut)."""
        received = st.received_by_actor.get(self.id, 0)
        if st.boot != self._learner_boot:
            self._learner_boot = st.boot
            self._sent_before_boot = self.steps_sent - received
        return max(0, self.steps_sent - self._sent_before_boot - received)

    def _wait_for_allowance(self) -> None:
        """Rate limit (algorithm.md §5.5): wait while the learner's stored env steps plus this actor's
        steps in flight ≥ ``env_steps_allowed``. Steps of episodes still being assembled are not
        counted (each actor holds at most one), so an episode in progress can always finish."""
        waited = 0.0
        while True:
            self.refresh()
            st = self.status
            steps = 0
            if st is not None:
                steps = st.env_steps + self.steps_in_flight(st)
            if st is None or st.stop or steps < st.env_steps_allowed or self.should_stop():
                break
            self.sleep(0.05)
            waited += 0.05
        self.counters["rate_limited_ms"] += int(waited * 1000)

    def _step_record(self, episode: str, t: int, kind: str, obs: np.ndarray, xy: np.ndarray,
                     action: np.ndarray, reward: float, success: bool, subgoal: np.ndarray,
                     hl_action: np.ndarray, source: str, goal: np.ndarray) -> dict[str, Any]:
        return {
            "run": self.cfg.run, "actor": self.id, "episode": episode, "t": t, "kind": kind,
            "env_step": self.env_steps, "xy": xy.tolist(), "obs": obs.tolist(), "action": action.tolist(),
            "reward": reward, "success": success, "subgoal": subgoal.tolist(),
            "hl_action": hl_action.tolist(), "hl_source": source, "goal": goal.tolist(),
            "weights_version": self.weights_version,
        }

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, episodes: int, env_steps: int,
                 on_decision: Callable[[int, int, np.ndarray, np.ndarray], None] | None = None,
                 sample: tuple[str, ...] = (), purpose: str = "report") -> wire.EvalResult:
        """Deterministic π_h and π_l, fixed start and goal, stop at success (algorithm.md §3.12).
        ``purpose`` ``"report"`` resets episode j with seed ``seed + eval.seed_offset + j``; ``"validation"``
        (the episodes that decide the freeze) with ``seed + freeze.seed_offset + j``, disjoint from them.
        ``on_decision(episode, t, xy (2,), a_h (2,))`` is called at every high-level decision (tools that
        trace where an evaluation goes; `lesc_lab/eval_checkpoint.py --trace`). ``sample`` names the levels
        (``"high"``, ``"low"``) whose actions are drawn from the policy, as in training, instead of its mean:
        a diagnostic (`lesc_lab/eval_checkpoint.py --sample`), from a stream seeded per episode, so it repeats."""
        unknown = set(sample) - {"high", "low"}
        if unknown:
            raise ValueError(f"sample takes 'high' and 'low', not {sorted(unknown)}")
        offsets = {"report": self.cfg.eval.seed_offset, "validation": self.cfg.freeze.seed_offset}
        if purpose not in offsets:
            raise ValueError(f"purpose is 'report' or 'validation', not {purpose!r}")
        first = self.cfg.seed + offsets[purpose]
        self.refresh()
        env = make_env(self.cfg.env, terminate_on_success=True, **self.cfg.env_kwargs)
        successes, steps, dists = 0, [], []
        for j in range(episodes):
            obs_d, info = env.reset(seed=first + j)
            noise = np.random.default_rng([first + j, 2]) if sample else None
            goal = obs_d["desired_goal"].astype(np.float32)
            obs = obs_d["observation"].astype(np.float32)
            subgoal = np.zeros(2, np.float32)
            done, t, success = False, 0, False
            while not done:
                if self.flat:
                    action = self.flat_pi.act(np.concatenate([obs, goal]), True)
                else:
                    phi_s = self.phi_of(obs)
                    if t % self.c == 0:
                        a_h = self.hi_pi.act(np.concatenate([obs, goal]), "high" not in sample, rng=noise)
                        subgoal = phi_s + a_h
                        if on_decision is not None:
                            on_decision(j, t, np.asarray(obs_d["achieved_goal"], np.float32), a_h)
                    x = low_level_input(obs, phi_s, subgoal, self.cfg.low.relative_goal, self.cfg.low.egocentric)
                    action = self.lo_pi.act(x, "low" not in sample, rng=noise)
                obs_d, _r, term, trunc, info = env.step(action)
                obs = obs_d["observation"].astype(np.float32)
                t += 1
                success = success or bool(info["is_success"])
                done = term or trunc
            successes += int(success)
            steps.append(t)
            dists.append(float(np.linalg.norm(np.asarray(info["xy"]) - goal)))
        env.close()
        result = wire.EvalResult(
            run=self.cfg.run, evaluator=self.id, env_steps=env_steps, weights_version=self.weights_version,
            episodes=episodes, success_rate=successes / episodes, steps=steps, final_dist=dists, purpose=purpose,
        )
        self.tx.publish(f"eval/{self.id}", wire.encode_json(result))
        return result

    def close(self) -> None:
        self.env.close()
