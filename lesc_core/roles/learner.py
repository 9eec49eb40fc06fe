"""The learner role as a node on a :class:`~lesc_core.wire.transport.Transport` (issue 9): the wire around a
:class:`~lesc_core.roles.learner_core.LearnerCore` it holds as ``core``, which holds the algorithm.

The node owns what touches the transport, and the core knows no topic and no bytes:

* subscriptions: ``transitions/*``, ``episode/*``, ``eval/*`` (and, for a split learner,
  ``weights/low`` and ``status/lowlearner/0``), decoded here and handed to the core's ``ingest_*`` methods
  (a message that does not decode or fit is counted by ``core.malformed``, never raised);
* served keys: ``weights/<bundle>/latest``, ``pool/manifest``, ``pool/get/<id>``, encoded here from the core's
  state;
* the publish cadence: the core's ``outbox`` (pool episodes) at once, its ``urgent`` bundles at once and
  its ``stale`` ones every ``system.actor_weights_every_s`` / ``planner_weights_every_s`` (serial runs
  count env steps instead of seconds, so a seed gives the same run), and ``status/learner/0`` at 10 Hz.

A few read-mostly members of the core (``cfg``, ``env_steps``, ``phase``, ``replay``, ``counters``,
``updates``, ``done``, ``status()``, ``state_dict()``, ``load_state_dict()``) are offered on the node too,
as the runners and checkpoints need them; everything else is ``learner.core.<name>``.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import torch

from lesc_core.agent.replay import EpisodeReplay
from lesc_core.config import RunConfig
from lesc_core.roles.learner_core import LearnerCore, MetricsSink, PoolEpisode, exploration_probability, phi_move
from lesc_core.wire import bundles as B
from lesc_core.wire import messages as wire
from lesc_core.wire.transport import Transport

__all__ = ["Learner", "exploration_probability", "phi_move"]


def encode_pool_episode(entry: PoolEpisode) -> bytes:
    """A pool episode as the ``pool/new`` / ``pool/get`` payload (docs/protocol.md §3.3)."""
    return wire.encode_arrays({"obs": entry.obs, "xy": entry.xy}, entry.header)


class Learner:
    """The learner node; ``pump()`` does one round of ingestion, owed work and publishing."""

    def __init__(
        self,
        config: RunConfig,
        transport: Transport,
        metrics: MetricsSink | None = None,
        serial: bool = True,
        clock: Callable[[], float] = time.monotonic,
        boot: str | None = None,
    ) -> None:
        self.core = LearnerCore(config, metrics, clock, split=config.system.learner_split and not serial, boot=boot)
        self.tx, self.serial, self.clock = transport, serial, clock
        self.max_updates_per_pump = 25  # distributed: keep ingesting and publishing status between updates
        self.status_every_s = 0.1  # distributed: actors poll it for the rate limit
        self._last_status = -1e9
        self._last_publish = {"actor": -1e9, "planner": -1e9}
        self._latest: dict[str, bytes] = {}  # the newest encoded bundle, served as weights/<bundle>/latest
        self._subs: list[tuple[Any, Callable[[str, bytes], None]]] = [
            (transport.subscribe("transitions/*", maxsize=1024), self._on_batch),
            (transport.subscribe("episode/*", maxsize=1024), self._on_json),
            (transport.subscribe("eval/*", maxsize=64), self._on_json),
        ]
        if self.core.split:
            self._subs += [(transport.subscribe("weights/low", newest_only=True), self._on_low),
                           (transport.subscribe("status/lowlearner/0", newest_only=True), self._on_low)]
        transport.serve("weights/actor/latest", lambda _q: self.latest("actor"))
        transport.serve("weights/planner/latest", lambda _q: self.latest("planner"))
        transport.serve("pool/manifest", lambda _q: self.pool_manifest())
        transport.serve("pool/get/*", self.pool_blob)
        if self.core.urgent:  # a learner that starts in train (flat-sac, no pretraining) ships its policy at once
            self._publish_weights()

    # ------------------------------------------------------------------ the core's common members
    @property
    def cfg(self) -> RunConfig:
        return self.core.cfg

    @property
    def env_steps(self) -> int:
        return self.core.env_steps

    @property
    def phase(self) -> str:
        return self.core.phase

    @property
    def replay(self) -> EpisodeReplay:
        return self.core.replay

    @property
    def counters(self) -> Counter[str]:
        return self.core.counters

    @property
    def updates(self) -> Counter[str]:
        return self.core.updates

    def status(self) -> wire.LearnerStatus:
        return self.core.status()

    @property
    def done(self) -> bool:
        return self.core.done

    def state_dict(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        return self.core.state_dict()

    def load_state_dict(self, tensors: dict[str, torch.Tensor], state: dict[str, Any], with_buffer: bool) -> None:
        self.core.load_state_dict(tensors, state, with_buffer)

    # ------------------------------------------------------------------ decoding into the core
    def _on_batch(self, key: str, payload: bytes) -> None:
        """One TransitionBatch from ``transitions/<actor>``; bad ones are counted, never raised."""
        core = self.core
        try:
            h, arrays = wire.decode_batch(payload, core.D, core.A)
            if key.rsplit("/", 1)[-1] != h.actor:
                raise wire.WireError(f"key {key} carries a batch of actor {h.actor!r}")
            core.ingest_batch(h, arrays)
        except Exception as exc:  # noqa: BLE001 - one bad message must never stop the learner (issue 10)
            core.malformed(key, f"{type(exc).__name__}: {exc}")

    def _on_json(self, key: str, payload: bytes) -> None:
        """An ``episode/*`` summary or an ``eval/*`` result."""
        model = wire.EpisodeSummary if key.startswith("episode/") else wire.EvalResult
        try:
            msg = wire.decode_json(payload, model)
        except wire.WireError as exc:
            self.core.malformed(key, str(exc))
            return
        if isinstance(msg, wire.EpisodeSummary):
            self.core.ingest_summary(msg)
        else:
            self.core.ingest_eval(msg)

    def _on_low(self, key: str, payload: bytes) -> None:
        """Split learner: the low learner's status (its update count) or π_l."""
        core = self.core
        try:
            if key.startswith("status/"):
                core.ingest_low_status(wire.decode_json(payload, wire.LowLearnerStatus))
                return
            header, tensors = wire.decode_weights(payload)
            if header.bundle != B.LOW or header.obs_dim != core.D:
                raise wire.WireError(f"wrong bundle {header.bundle}/{header.obs_dim}")
            core.ingest_low_actor(tensors)
        except Exception as exc:  # noqa: BLE001
            core.malformed(key, f"{type(exc).__name__}: {exc}")

    def _drain(self) -> None:
        for sub, ingest in self._subs:
            if sub.newest_only:
                msg = sub.latest()
                if msg is not None:
                    ingest(msg.key, msg.payload)
            else:
                for msg in sub.poll():
                    ingest(msg.key, msg.payload)
        self.core.drop_stale_episodes()
        # full queues never drop silently
        for (sub, _), name in zip(self._subs[:3], ("tx_dropped", "episode_dropped", "eval_dropped"), strict=True):
            self.core.counters[name] = sub.dropped

    def drain_low(self) -> None:
        """Split learner at the budget: take only the low learner's newest π_l and update count, so its owed
        updates show in the status while no episode still in flight moves ``env_steps`` past the budget."""
        for sub, ingest in self._subs[3:]:
            msg = sub.latest()
            if msg is not None:
                ingest(msg.key, msg.payload)

    # ------------------------------------------------------------------ served keys
    def latest(self, bundle: str) -> bytes | None:
        """The newest encoded bundle (``weights/<bundle>/latest``), None before the first."""
        return self._latest.get(bundle)

    def pool_manifest(self) -> bytes:
        return json.dumps(self.core.pool_order()).encode()

    def pool_blob(self, episode_id: bytes) -> bytes | None:
        """``pool/get/<id>``: the query payload carries the episode id."""
        entry = self.core.pool.get(episode_id.decode(errors="replace"))
        return None if entry is None else encode_pool_episode(entry)

    # ------------------------------------------------------------------ publishing
    def pack_bundle(self, bundle: str) -> bytes | None:
        """A new version of ``bundle`` as WeightsBundle bytes (kept for ``latest``), or None when the core
        refused it (non-finite weights)."""
        new = self.core.new_bundle(bundle)
        if new is None:
            return None
        self._latest[bundle] = wire.encode_weights(new.header, new.tensors)
        return self._latest[bundle]

    def _publish_outbox(self) -> None:
        outbox = self.core.outbox
        while outbox:
            self.tx.publish("pool/new", encode_pool_episode(outbox.pop(0)))

    def _publish_weights(self, force: bool = False, bundles: tuple[str, ...] = ("actor", "planner")) -> None:
        """Publish the bundles the core marked ``urgent`` now, and ``stale`` ones at their cadence."""
        core = self.core
        now = float(core.env_steps) if self.serial else self.clock()
        for bundle in bundles:
            if bundle == "planner" and core.flat:
                continue
            if self.serial:
                every = 0.0 if bundle == "actor" else float(self.cfg.system.serial_planner_sync_steps)
            else:
                every = (self.cfg.system.actor_weights_every_s if bundle == "actor"
                         else self.cfg.system.planner_weights_every_s)
            due = bundle in core.stale and now - self._last_publish[bundle] >= every
            if not (force or bundle in core.urgent or due):
                continue
            blob = self.pack_bundle(bundle)
            if blob is not None:
                self.tx.publish(f"weights/{bundle}", blob)
            self._last_publish[bundle] = now

    def publish_state(self) -> dict[str, Any]:
        """When each bundle was last published (serial runs: in env steps) and which the core has marked
        ``stale`` or ``urgent``: with :meth:`load_publish_state` a resumed serial run publishes the planner
        bundle when the uninterrupted run would have, instead of at once."""
        return {"last_publish": dict(self._last_publish), "stale": sorted(self.core.stale),
                "urgent": sorted(self.core.urgent)}

    def load_publish_state(self, state: dict[str, Any]) -> None:
        self._last_publish.update({k: float(v) for k, v in state["last_publish"].items()})
        self.core.stale, self.core.urgent = set(state["stale"]), set(state["urgent"])

    def publish_status(self) -> None:
        self.tx.publish("status/learner/0", wire.encode_json(self.core.status()))
        self._last_status = self.clock()

    def pump(self, max_slices: int | None = None) -> None:
        """Ingest what arrived, advance phases, run owed updates, publish pool episodes, weights, status.

        ``max_slices`` bounds long jobs per call (None: run them to completion, the serial mode).
        """
        self._drain()
        self.core.work(max_slices, None if self.serial else self.max_updates_per_pump)
        self._publish_outbox()
        self._publish_weights(force=self.serial and self.phase in ("train", "done"), bundles=("actor",))
        self._publish_weights(bundles=("planner",))
        if self.serial or self.clock() - self._last_status >= self.status_every_s or self.phase == "done":
            self.publish_status()
