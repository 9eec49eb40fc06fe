"""``lesc actor --foxglove-port P``: the Foxglove scene channels of :mod:`services.recording.foxglove_scene`, streamed
live through the Foxglove SDK's WebSocket server (protocol ``foxglove.sdk.v1``; Foxglove: *Open connection*
→ *Foxglove WebSocket* → ``ws://HOST:P``). The messages are the ones the MCAP recording holds, on the same
topics and with the same JSON schemas."""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from services.recording.foxglove_scene import MAZE_TOPIC, Message, SceneBuilder, topic_schemas


class FoxgloveLive:
    """An actor observer that logs the scene channels to a Foxglove WebSocket server.

    The static maze scene goes out at start, at every episode start and after any client subscribes to
    ``/foxglove/maze`` (the server keeps no history), so a client that joins late still sees the maze.

    Args:
        cfg: the run configuration (maze, robot, decision period).
        port: TCP port (0: any free one; see :attr:`port`).
        host: address to bind (default loopback; ``0.0.0.0`` to reach it from other hosts).
        candidates: ask the planner for its candidate set at exploratory decisions (drawn on
            ``/foxglove/planner``).
    """

    def __init__(self, cfg: Any, port: int, host: str = "127.0.0.1", candidates: bool = False) -> None:
        import foxglove

        self.scene = SceneBuilder.for_config(cfg)
        self.want_candidates = bool(candidates)
        self._maze_due = threading.Event()
        self.context = foxglove.Context()  # own channels: no clash with other users of the SDK in-process
        self.channels = {topic: foxglove.Channel(topic, schema=schema, context=self.context)
                         for topic, schema in topic_schemas().items()}
        self.server = foxglove.start_server(name=f"lesc {cfg.run}", host=host, port=int(port), context=self.context,
                                            server_listener=_Listener(self._maze_due))
        self.logged = 0
        self._log_static(time.time_ns())

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.port)

    def _log(self, messages: Sequence[tuple[str, Message]], ns: int) -> None:
        for topic, msg in messages:
            self.channels[topic].log(msg, log_time=ns)
            self.logged += 1

    def _log_static(self, ns: int) -> None:
        self._maze_due.clear()
        self._log(self.scene.static(ns), ns)

    def on_step(self, record: dict[str, Any]) -> None:
        ns = time.time_ns()
        if record["t"] == 0 or self._maze_due.is_set():
            self._log_static(ns)
        self._log(self.scene.on_step(record, ns), ns)

    def on_decision(self, request: dict[str, Any], reply: dict[str, Any] | None) -> None:
        self.scene.on_decision(request, reply)

    def on_final_state(self, episode: str, t: int, obs: np.ndarray, xy: np.ndarray) -> None:
        ns = time.time_ns()
        self._log(self.scene.on_final(np.asarray(xy).tolist(), np.asarray(obs).tolist(), ns), ns)

    def on_episode(self, summary: Any) -> None:
        pass

    def close(self) -> None:
        """Stop the server (idempotent)."""
        for channel in self.channels.values():
            channel.close()
        self.server.stop()


class _Listener:
    """Marks the maze scene due when a client subscribes to its topic (logged from the actor's thread)."""

    def __init__(self, due: threading.Event) -> None:
        self.due = due

    def on_subscribe(self, client: Any, channel: Any) -> None:
        if channel.topic == MAZE_TOPIC:
            self.due.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        pass


class TeeObserver:
    """Several actor observers as one (e.g. the MCAP recording and the live stream)."""

    def __init__(self, *observers: Any) -> None:
        self.observers = [o for o in observers if o is not None]
        self.want_candidates = any(getattr(o, "want_candidates", False) for o in self.observers)

    def on_step(self, record: dict[str, Any]) -> None:
        for o in self.observers:
            o.on_step(record)

    def on_decision(self, request: dict[str, Any], reply: dict[str, Any] | None) -> None:
        for o in self.observers:
            o.on_decision(request, reply)

    def on_final_state(self, episode: str, t: int, obs: np.ndarray, xy: np.ndarray) -> None:
        for o in self.observers:
            fn = getattr(o, "on_final_state", None)
            if fn is not None:
                fn(episode, t, obs, xy)

    def on_episode(self, summary: Any) -> None:
        for o in self.observers:
            o.on_episode(summary)
