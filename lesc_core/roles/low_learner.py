"""The low-level SAC on its own core (issue 9): half of a split learner.

The low-level update is ≈ 46 % of a serial Ant step; φ, V, RND and π_h together ≈ 40 %. A distributed
run with ``system.learner_split`` therefore runs two learner processes:

* the **main learner** (:class:`lesc_core.roles.learner.Learner`): phases, φ rounds, V, RND, π_h, the pool, the
  rate limit and the actor bundle; it runs no low-level updates itself;
* this **low learner**: its own replay from the same ``transitions/*`` stream, the low SAC, and the φ
  cache, which it rebuilds whenever a planner bundle brings a new φ version (between two updates, so a
  batch never mixes two φ versions).

The low learner publishes ``weights/low`` (π_l) and ``status/lowlearner/0`` (its update count); the main
learner folds π_l into the actor bundle and the count into its rate limit, so actors see one learner::

    main learner ── weights/planner (φ) ──▶ low learner ── weights/low, status/lowlearner/0 ──▶ main learner

Low updates are owed as in the single learner (algorithm.md §3.11): ``utd.low`` per env step of complete
episodes since the main learner's ``train_start``, once φ round 0 is committed.
"""

from __future__ import annotations

import time
import uuid
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from lesc_core.agent.factory import low_sac, numpy_phi
from lesc_core.agent.replay import EpisodeReplay
from lesc_core.config import RunConfig
from lesc_core.envs import env_spec, make_env
from lesc_core.roles.assembly import EpisodeAssembler
from lesc_core.roles.ratios import update_ratios
from lesc_core.wire import bundles as B
from lesc_core.wire import messages as wire
from lesc_core.wire.bundles import load_into, pack
from lesc_core.wire.transport import Transport

MetricsSink = Callable[[dict[str, Any]], None]
STATUS_KEY = "status/lowlearner/0"


class LowLearner:
    """Replay + low SAC; ``pump()`` ingests, follows φ and the main learner's phase, and runs owed updates."""

    def __init__(self, config: RunConfig, transport: Transport, metrics: MetricsSink | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.cfg, self.tx, self.clock = config, transport, clock
        self.emit = metrics or (lambda record: None)
        self.boot = uuid.uuid4().hex[:8]
        spec = env_spec(config.env)
        env = make_env(config.env, **config.env_kwargs)
        act_low, act_high = env.action_space.low.astype(np.float32), env.action_space.high.astype(np.float32)
        env.close()
        self.T, self.D, self.A = config.horizon(), spec.obs_dim, spec.act_dim
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng([config.seed, 2])
        self.replay = EpisodeReplay(config.buffer_transitions, self.T, self.D, self.A, seed=config.seed,
                                    keep_pretrain=config.pretrain.keep_episodes)
        self.low = low_sac(config, self.D, act_low, act_high)
        self.utd = update_ratios(config)["low"].utd  # π_l's row of the one ratio table
        self.phi = numpy_phi(config, self.D)
        self.phi_version = -1  # none yet: updates wait for φ round 0
        self._main_boot: str | None = None
        self.counters: Counter[str] = Counter()
        self.assembler = EpisodeAssembler(self.T, self.counters)
        self.env_steps = 0
        self.updates_low = 0
        self.base_steps, self.base_updates = 0, 0  # ratio bases, moved on resume without a buffer
        self._rebase = False
        self.version = 0
        self._published_updates = 0  # the update count of the π_l last published
        self.main: wire.LearnerStatus | None = None
        self.max_updates_per_pump = 25
        self._last_publish = -1e9
        self._last_status = -1e9
        self._sub_tx = transport.subscribe("transitions/*", maxsize=1024)
        self._sub_planner = transport.subscribe("weights/planner", newest_only=True)
        self._sub_main = transport.subscribe("status/learner/0", newest_only=True)
        transport.serve("weights/low/latest", lambda _q: self._latest)
        self._latest: bytes | None = None

    # ------------------------------------------------------------------ inputs
    def _drain(self) -> None:
        for msg in self._sub_tx.poll():
            try:
                h, arrays = wire.decode_batch(msg.payload, self.D, self.A)
                if msg.key.rsplit("/", 1)[-1] != h.actor:
                    raise wire.WireError("key and header name different actors")
            except Exception:  # noqa: BLE001 - counted, never fatal
                self.counters["malformed_transitions"] += 1
                continue
            for _episode_id, ep in self.assembler.feed(h, arrays, self.clock()):
                self.replay.add(ep)
                self.env_steps += self.T
        for _episode_id, ep in self.assembler.drop_stale(self.clock()):
            self.replay.add(ep)
            self.env_steps += self.T
        self.counters["tx_dropped"] = self._sub_tx.dropped
        msg = self._sub_main.latest()
        if msg is not None:
            try:
                self.main = wire.decode_json(msg.payload, wire.LearnerStatus)
            except wire.WireError:
                self.counters["malformed_status"] += 1
        msg = self._sub_planner.latest()
        if msg is not None:
            self._follow_phi(msg.payload)

    def told_to_stop(self) -> bool:
        """Whether the main learner's status says the run is over: only the learner whose φ this process follows
        can say so (:func:`~lesc_core.wire.messages.stops_the_run`)."""
        return wire.stops_the_run(self.main, self._main_boot)

    def _follow_phi(self, payload: bytes) -> None:
        """A planner bundle: if its φ version is new, load φ and rebuild the whole φ cache now."""
        try:
            header, tensors = wire.decode_weights(payload)
            if header.phi_version <= self.phi_version and header.boot == self._main_boot:
                return
            if (header.run, header.config_hash) != (self.cfg.run, self.cfg.config_hash()):
                self.counters["foreign_weights"] += 1
                return
            self._main_boot = header.boot
            load_into(self.phi.module, tensors, B.PHI)
        except (wire.WireError, KeyError, RuntimeError):
            self.counters["malformed_weights"] += 1
            return
        self.phi.sync()
        self.replay.set_phi(self.phi)
        self.phi_version = header.phi_version
        self.emit({"role": "lowlearner", "event": "phi_follow", "phi_version": self.phi_version,
                   "env_steps": self.env_steps, "updates_low": self.updates_low})

    # ------------------------------------------------------------------ work
    def owed(self) -> int:
        """Low updates owed now (capped per pump); 0 before training, before φ round 0, once frozen (``freeze``)
        or without a training episode. The ratio counts the main learner's env steps: this replay may lack
        episodes the main learner holds (it joined late, or dropped some), and its own count would then never
        reach the ratio's base (a deadlock seen under load)."""
        m = self.main
        if (m is None or m.phase not in ("train", "done") or m.low_frozen or self.phi_version < 1
                or self.replay.n_train_episodes == 0):
            return 0
        if self._rebase:  # resumed: the ratio starts again from where the main learner is now
            self.base_steps, self.base_updates, self._rebase = m.env_steps, self.updates_low, False
        steps = m.env_steps - max(m.train_start, self.base_steps)
        owed = int(self.utd * steps) - (self.updates_low - self.base_updates)
        return max(0, min(owed, self.max_updates_per_pump))

    def env_steps_covered(self) -> int:
        """The env steps the updates so far pay for: the main learner's rate limit adds its slack to this."""
        start = max(self.main.train_start if self.main else 0, self.base_steps)
        return start + int((self.updates_low - self.base_updates) / max(self.utd, 1e-9))

    def pump(self) -> int:
        """One round: ingest, follow φ, run owed updates, publish π_l and the status. Returns updates run."""
        self._drain()
        n = self.owed()
        info: dict[str, float] = {}
        for i in range(n):
            batch = self.replay.sample_low(self.cfg.low.batch_size, self.rng, self.cfg.low.relative_goal,
                                             self.cfg.low.relabel, self.cfg.task.c, self.cfg.low.pretrain_share,
                                             self.cfg.low.egocentric)
            info = self.low.update(batch, stats=i == n - 1)
            self.updates_low += 1
            if self.updates_low % 1000 == 0:
                self.emit({"role": "lowlearner", "env_steps": self.env_steps, "updates_low": self.updates_low,
                           "phi_version": self.phi_version, **{f"low_{k}": v for k, v in info.items()}})
        now = self.clock()
        if n and now - self._last_publish >= self.cfg.system.actor_weights_every_s:
            self.publish_weights()
        if now - self._last_status >= 0.1:
            self.publish_status()
        return n

    def publish_weights(self) -> None:
        self.version += 1
        header = wire.WeightsHeader(
            run=self.cfg.run, bundle=B.LOW, version=self.version, phi_version=self.phi_version,
            env_steps=self.env_steps, updates=self.updates_low, created_ns=time.time_ns(),
            config_hash=self.cfg.config_hash(), obs_dim=self.D, act_dim=self.A)
        self._latest = wire.encode_weights(header, pack({B.LO_ACTOR: self.low.actor}))
        self.tx.publish("weights/low", self._latest)
        self._last_publish = self.clock()
        self._published_updates = self.updates_low

    def publish_final(self) -> None:
        """After the last owed update: π_l (if it changed since it was last published) and the final count, so
        the main learner's final status, ``done`` event and checkpoint hold what the low learner ended on."""
        if self.updates_low != self._published_updates:
            self.publish_weights()
        self.publish_status()

    def status(self) -> wire.LowLearnerStatus:
        return wire.LowLearnerStatus(run=self.cfg.run, boot=self.boot, env_steps=self.env_steps,
                                     updates_low=self.updates_low, env_steps_covered=self.env_steps_covered(),
                                     phi_version=self.phi_version,
                                     weights_version=self.version, buffer_transitions=len(self.replay),
                                     counters=dict(self.counters))

    def publish_status(self) -> None:
        self.tx.publish(STATUS_KEY, wire.encode_json(self.status()))
        self._last_status = self.clock()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        tensors = {f"low/{k}": v.detach().cpu().contiguous() for k, v in self.low.state_dict().items()}
        state = {"env_steps": self.env_steps, "updates_low": self.updates_low, "version": self.version,
                 "counters": dict(self.counters), "numpy_rng": self.rng.bit_generator.state,
                 "config_hash": self.cfg.config_hash()}
        return tensors, state

    def load_state_dict(self, tensors: dict[str, torch.Tensor], state: dict[str, Any]) -> None:
        """Restore π_l, its critics and counters; the buffer restarts empty, so the ratio base moves to now
        and φ is taken again from the next planner bundle."""
        self.low.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("low/")})
        self.env_steps, self.updates_low = int(state["env_steps"]), int(state["updates_low"])
        self.version = int(state["version"])
        self.counters.update(state["counters"])
        self.rng.bit_generator.state = state["numpy_rng"]
        self._rebase = True  # the bases move to the main learner's count at its next status
