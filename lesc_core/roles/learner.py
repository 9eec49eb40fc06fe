"""The learner role as a node on a :class:`~lesc_core.wire.transport.Transport` (issue 9): the wire around
:class:`~lesc_core.roles.learner_core.LearnerCore`, which holds the algorithm.

The node owns what touches the transport and nothing else:

* subscriptions: ``transitions/*``, ``episode/*``, ``eval/*`` (and, for a split learner,
  ``weights/low`` and ``status/lowlearner/0``), drained into the core's ``ingest_*`` methods;
* served keys: ``weights/<bundle>/latest``, ``pool/manifest``, ``pool/get/<id>``, answered from the core;
* the publish cadence: the core's ``outbox`` (pool episodes) at once, its ``urgent`` bundles at once and
  its ``stale`` ones every ``system.actor_weights_every_s`` / ``planner_weights_every_s`` (serial runs
  count env steps instead of seconds, so a seed gives the same run), and ``status/learner/0`` at 10 Hz.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from lesc_core.config import RunConfig
from lesc_core.roles.learner_core import LearnerCore, MetricsSink, exploration_probability, phi_move
from lesc_core.wire import messages as wire
from lesc_core.wire.transport import Transport

__all__ = ["Learner", "exploration_probability", "phi_move"]


class Learner(LearnerCore):
    """The learner node; ``pump()`` does one round of ingestion, owed work and publishing."""

    def __init__(
        self,
        config: RunConfig,
        transport: Transport,
        metrics: MetricsSink | None = None,
        serial: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(config, metrics, clock, split=config.system.learner_split and not serial)
        self.tx, self.serial = transport, serial
        self.max_updates_per_pump = 25  # distributed: keep ingesting and publishing status between updates
        self.status_every_s = 0.1  # distributed: actors poll it for the rate limit
        self._last_status = -1e9
        self._last_publish = {"actor": -1e9, "planner": -1e9}
        self._subs: list[tuple[Any, Callable[[str, bytes], None]]] = [
            (transport.subscribe("transitions/*", maxsize=1024), self.ingest_batch),
            (transport.subscribe("episode/*", maxsize=1024), self.ingest_json),
            (transport.subscribe("eval/*", maxsize=64), self.ingest_json),
        ]
        if self.split:
            self._subs += [(transport.subscribe("weights/low", newest_only=True), self.ingest_low),
                           (transport.subscribe("status/lowlearner/0", newest_only=True), self.ingest_low)]
        transport.serve("weights/actor/latest", lambda _q: self.latest("actor"))
        transport.serve("weights/planner/latest", lambda _q: self.latest("planner"))
        transport.serve("pool/manifest", lambda _q: self.pool_manifest())
        transport.serve("pool/get/*", self.pool_blob)
        if self.urgent:  # a learner that starts in train (flat-sac, no pretraining) ships its policy at once
            self._publish_weights()

    def _drain(self) -> None:
        for sub, ingest in self._subs:
            if sub.newest_only:
                msg = sub.latest()
                if msg is not None:
                    ingest(msg.key, msg.payload)
            else:
                for msg in sub.poll():
                    ingest(msg.key, msg.payload)
        for episode_id, episode in self.assembler.drop_stale(self.clock()):
            self._insert(episode_id, episode)
        # full queues never drop silently
        for (sub, _), name in zip(self._subs[:3], ("tx_dropped", "episode_dropped", "eval_dropped"), strict=True):
            self.counters[name] = sub.dropped

    def drain_low(self) -> None:
        """Split learner at the budget: take only the low learner's newest π_l and update count, so its owed
        updates show in the status while no episode still in flight moves ``env_steps`` past the budget."""
        for sub, ingest in self._subs[3:]:
            msg = sub.latest()
            if msg is not None:
                ingest(msg.key, msg.payload)

    def _publish_outbox(self) -> None:
        while self.outbox:
            key, payload = self.outbox.pop(0)
            self.tx.publish(key, payload)

    def _publish_weights(self, force: bool = False, bundles: tuple[str, ...] = ("actor", "planner")) -> None:
        """Publish the bundles the core marked ``urgent`` now, and ``stale`` ones at their cadence."""
        now = float(self.env_steps) if self.serial else self.clock()
        for bundle in bundles:
            if bundle == "planner" and self.flat:
                continue
            if self.serial:
                every = 0.0 if bundle == "actor" else float(self.cfg.system.serial_planner_sync_steps)
            else:
                every = (self.cfg.system.actor_weights_every_s if bundle == "actor"
                         else self.cfg.system.planner_weights_every_s)
            due = bundle in self.stale and now - self._last_publish[bundle] >= every
            if not (force or bundle in self.urgent or due):
                continue
            blob = self.pack_bundle(bundle)
            if blob is not None:
                self.tx.publish(f"weights/{bundle}", blob)
            self._last_publish[bundle] = now

    def publish_state(self) -> dict[str, Any]:
        """When each bundle was last published (serial runs: in env steps) and which the core has marked
        ``stale`` or ``urgent``: with :meth:`load_publish_state` a resumed serial run publishes the planner
        bundle when the uninterrupted run would have, instead of at once."""
        return {"last_publish": dict(self._last_publish), "stale": sorted(self.stale), "urgent": sorted(self.urgent)}

    def load_publish_state(self, state: dict[str, Any]) -> None:
        self._last_publish.update({k: float(v) for k, v in state["last_publish"].items()})
        self.stale, self.urgent = set(state["stale"]), set(state["urgent"])

    def publish_status(self) -> None:
        self.tx.publish("status/learner/0", wire.encode_json(self.status()))
        self._last_status = self.clock()

    def pump(self, max_slices: int | None = None) -> None:
        """Ingest what arrived, advance phases, run owed updates, publish pool episodes, weights, status.

        ``max_slices`` bounds long jobs per call (None: run them to completion, the serial mode).
        """
        self._drain()
        self.work(max_slices, None if self.serial else self.max_updates_per_pump)
        self._publish_outbox()
        self._publish_weights(force=self.serial and self.phase in ("train", "done"), bundles=("actor",))
        self._publish_weights(bundles=("planner",))
        if self.serial or self.clock() - self._last_status >= self.status_every_s or self.phase == "done":
            self.publish_status()
