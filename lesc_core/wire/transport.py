"""The one transport interface the roles talk through, and its in-memory implementation.

Keys are relative to the run (``transitions/actor-0``, ``weights/actor``, ``planner/select``);
an implementation maps them onto its own namespace (Zenoh: ``lesc/<run>/<key>``). Payloads are
always ``bytes`` (safetensors or JSON, see :mod:`lesc_core.wire.messages`), so the in-memory transport
exercises exactly the encoding the network carries.

Receivers never block the sender: every subscription owns a bounded queue, fair across keys, and
counts what it had to drop (``Subscription.dropped``, ``dropped_by_key``).
"""

from __future__ import annotations

import collections
import fnmatch
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

QueryHandler = Callable[[bytes], bytes | None]
"""A queryable: request bytes -> reply bytes (``None`` means "no reply")."""


@dataclass
class Message:
    """One received payload and the concrete key it was published on."""

    key: str
    payload: bytes


@dataclass
class Subscription:
    """A bounded receive queue, fair across the keys it matches. ``newest_only`` keeps only the latest
    message (ring of 1).

    Messages wait in one FIFO per concrete key, at most ``maxsize`` in all. When full, the key with the
    most waiting messages loses one (its newest; the new message itself if it is that key's): a client
    flooding one key (``transitions/actor-99``) evicts only its own messages, never another key's.
    ``poll`` takes round-robin across keys, oldest first within each, so a flood delays nobody else.
    ``dropped`` counts every loss, ``dropped_by_key`` says whose."""

    pattern: str
    maxsize: int = 1024
    newest_only: bool = False
    dropped: int = 0
    dropped_by_key: collections.Counter[str] = field(default_factory=collections.Counter)
    _queues: dict[str, collections.deque[tuple[int, Message]]] = field(default_factory=dict)
    _size: int = 0
    _count: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _closed: bool = False

    def offer(self, message: Message) -> None:
        """Enqueue without blocking; when full, drop from the longest key queue (see the class doc)."""
        with self._lock:
            if self._closed:
                return
            self._count += 1
            if self.newest_only:
                self._queues = {message.key: collections.deque([(self._count, message)])}
                self._size = 1
                return
            if self._size >= self.maxsize:
                longest = max(self._queues, key=lambda k: len(self._queues[k]))
                if len(self._queues.get(message.key, ())) >= len(self._queues[longest]):
                    self._drop(message.key)
                    return
                self._queues[longest].pop()
                self._size -= 1
                if not self._queues[longest]:
                    del self._queues[longest]
                self._drop(longest)
            self._queues.setdefault(message.key, collections.deque()).append((self._count, message))
            self._size += 1

    def _drop(self, key: str) -> None:
        self.dropped += 1
        self.dropped_by_key[key] += 1

    def poll(self, limit: int | None = None) -> list[Message]:
        """Return (and remove) up to ``limit`` queued messages, one key after another (round-robin),
        oldest first within a key; never blocks."""
        with self._lock:
            n = self._size if limit is None else min(limit, self._size)
            out: list[Message] = []
            while len(out) < n:
                key = next(iter(self._queues))
                q = self._queues.pop(key)
                out.append(q.popleft()[1])
                if q:
                    self._queues[key] = q  # to the back of the rotation, across polls too
            self._size -= n
            return out

    def latest(self) -> Message | None:
        """Return the newest queued message (discarding all others), or None."""
        with self._lock:
            if not self._size:
                return None
            _, msg = max((q[-1] for q in self._queues.values()), key=lambda e: e[0])
            self._queues.clear()
            self._size = 0
            return msg

    def __len__(self) -> int:
        return self._size

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._queues.clear()
            self._size = 0


def key_matches(pattern: str, key: str) -> bool:
    """Zenoh-style matching for the subset we use: ``*`` is one chunk, ``**`` any number."""
    if pattern == key:
        return True
    p_chunks, k_chunks = pattern.split("/"), key.split("/")
    if "**" in p_chunks:
        return fnmatch.fnmatchcase(key, pattern.replace("**", "*"))
    if len(p_chunks) != len(k_chunks):
        return False
    return all(p == "*" or p == k for p, k in zip(p_chunks, k_chunks, strict=True))


class Transport(ABC):
    """Publish/subscribe plus request/reply, the whole surface the roles need."""

    @abstractmethod
    def publish(self, key: str, payload: bytes) -> None:
        """Send ``payload`` to every current subscriber of ``key`` (no history)."""

    @abstractmethod
    def subscribe(self, pattern: str, maxsize: int = 1024, newest_only: bool = False) -> Subscription:
        """Start receiving messages whose key matches ``pattern`` into a bounded queue."""

    @abstractmethod
    def serve(self, key: str, handler: QueryHandler) -> None:
        """Answer queries on ``key`` with ``handler`` (the in-memory form runs it inline)."""

    @abstractmethod
    def query(self, key: str, payload: bytes = b"", timeout: float = 0.25) -> bytes | None:
        """Ask the queryable on ``key``; ``None`` when nobody answers within ``timeout``."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources."""


class InMemoryTransport(Transport):
    """Single-process transport: publish delivers synchronously into the subscribers' queues.

    Several roles can share one instance (the serial trainer); queries call the handler inline,
    so the serial mode is deterministic.
    """

    def __init__(self) -> None:
        self._subs: list[Subscription] = []
        self._servers: dict[str, QueryHandler] = {}
        self._lock = threading.Lock()
        self.published: collections.Counter[str] = collections.Counter()

    def publish(self, key: str, payload: bytes) -> None:
        self.published[key] += 1
        with self._lock:
            subs = list(self._subs)
        for sub in subs:
            if key_matches(sub.pattern, key):
                sub.offer(Message(key, payload))

    def subscribe(self, pattern: str, maxsize: int = 1024, newest_only: bool = False) -> Subscription:
        sub = Subscription(pattern, maxsize=maxsize, newest_only=newest_only)
        with self._lock:
            self._subs.append(sub)
        return sub

    def serve(self, key: str, handler: QueryHandler) -> None:
        self._servers[key] = handler

    def query(self, key: str, payload: bytes = b"", timeout: float = 0.25) -> bytes | None:
        handler = self._servers.get(key)
        if handler is None:
            handler = next((h for k, h in self._servers.items() if key_matches(k, key)), None)
        if handler is None:
            return None
        return handler(payload)

    def close(self) -> None:
        with self._lock:
            for sub in self._subs:
                sub.close()
            self._subs.clear()
        self._servers.clear()
