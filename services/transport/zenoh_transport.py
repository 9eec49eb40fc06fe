"""Zenoh implementation of :class:`lesc_core.wire.transport.Transport` (docs/algorithm.md §5.2, §5.3, §5.5, §5.10).

Every key the roles use is relative to the run and is mapped to ``lesc/<run>/<key>``. Rules kept here:

* Subscriber callbacks run on Zenoh threads and only copy ``sample.payload.to_bytes()`` into the
  :class:`Subscription`'s bounded queue with the non-blocking ``offer()``.
* Queryables use the channel form: one worker thread per served key receives each query, runs the
  handler, replies and finalises the query (context manager). A handler exception becomes an error
  reply (``reply_err``) and is counted; it never kills the worker.
* Queries go through one cached ``Querier`` per (key, timeout); the outcome of the last failed query is
  kept in :attr:`ZenohTransport.last_query_error`.
* :meth:`ZenohTransport.close` never blocks longer than its timeout (eclipse-zenoh/zenoh#2675).
"""

from __future__ import annotations

import collections
import json
import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import zenoh

from lesc_core.wire.transport import Message, QueryHandler, Subscription, Transport

log = logging.getLogger(__name__)

Mode = Literal["client", "router", "peer"]
QueryFailure = Literal["no_reply", "timeout", "error"]
AliveCallback = Callable[[str, str], None]
"""``callback(kind, key)`` with kind ``"put"`` or ``"delete"`` and key relative to the run."""

DROP_PREFIXES: tuple[str, ...] = ("weights/", "status/")
"""Keys published DROP ("newest wins"); everything else is BLOCK + RELIABLE (docs/algorithm.md §5.3, §5.5)."""
DATA_PREFIXES: tuple[str, ...] = ("transitions/", "pool/")
"""Bulk keys published at priority DATA."""


CONFIG_ENV = "LESC_ZENOH_CONFIG"
"""A JSON5 Zenoh config file every session of this process merges over lesc's defaults (credentials,
TLS, ACL); ``--zenoh-config FILE`` on any role sets it."""


def _has_key(tree: dict[str, Any], path: str) -> bool:
    node: Any = tree
    for part in path.split("/"):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def zenoh_config(
    mode: Mode,
    connect: list[str] | None = None,
    listen: list[str] | None = None,
    shared_memory: bool = False,
    config_file: str | os.PathLike[str] | None = None,
    connect_timeout_s: float | None = None,
) -> zenoh.Config:
    """Build a session configuration per docs/algorithm.md §5.2, merged under a user's JSON5 file (issue 10).

    Multicast scouting is off, endpoints are explicit, shared memory is off unless asked for, and a
    client waits for its router forever (``connect/timeout_ms`` −1) instead of failing after 2 ms, unless
    ``connect_timeout_s`` bounds the wait (a one-shot client such as ``lesc status``).
    ``config_file`` (default: ``$LESC_ZENOH_CONFIG``) is loaded first and wins over those defaults,
    e.g. ``transport/auth/usrpwd`` credentials, ``transport/link/tls`` certificates or, for the router,
    ``access_control``; the mode and the endpoints given on the command line always apply.
    """
    import json5

    path = config_file if config_file is not None else os.environ.get(CONFIG_ENV) or None
    user: dict[str, Any] = {}
    if path:
        try:
            user = json5.loads(Path(path).read_text())
            conf = zenoh.Config.from_file(str(path))
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot use zenoh config {path}: {exc}") from None
    else:
        conf = zenoh.Config()

    def default(key: str, value: Any) -> None:
        if not _has_key(user, key):
            conf.insert_json5(key, json.dumps(value))

    conf.insert_json5("mode", json.dumps(mode))
    default("scouting/multicast/enabled", False)
    default("transport/shared_memory/enabled", bool(shared_memory))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if mode == "client" and connect_timeout_s is not None:
        conf.insert_json5("connect/timeout_ms", json.dumps(int(connect_timeout_s * 1000)))
    elif mode == "client":
        default("connect/timeout_ms", -1)
    return conf


def close_with_timeout(closer: Callable[[], Any], timeout: float, what: str) -> bool:
    """Run ``closer`` in a daemon thread; return True if it finished within ``timeout`` seconds."""
    done = threading.Event()

    def run() -> None:
        try:
            closer()
        except Exception as exc:  # noqa: BLE001 - closing must never raise
            log.warning("%s close failed: %s", what, exc)
        finally:
            done.set()

    threading.Thread(target=run, name=f"close-{what}", daemon=True).start()
    if not done.wait(timeout):
        log.warning("%s close did not finish within %.1f s; abandoning it", what, timeout)
        return False
    return True


class ZenohTransport(Transport):
    """A Zenoh session scoped to one run.

    ``connect`` is the router endpoint (e.g. ``tcp/127.0.0.1:7447``) for clients; ``listen`` gives
    the listen endpoints for router or peer modes. ``drop_keys`` overrides the DROP inference by
    prefix: a callable ``key -> bool`` returning True for keys to publish with congestion DROP.
    """

    def __init__(
        self,
        run: str,
        connect: str | None,
        mode: Mode = "client",
        listen: list[str] | None = None,
        shared_memory: bool = False,
        drop_keys: Callable[[str], bool] | None = None,
        config_file: str | os.PathLike[str] | None = None,
        connect_timeout_s: float | None = None,
    ) -> None:
        self.run = run
        self.prefix = f"lesc/{run}/"
        self._drop_keys = drop_keys or (lambda key: key.startswith(DROP_PREFIXES))
        conf = zenoh_config(mode, [connect] if connect else None, listen, shared_memory, config_file,
                            connect_timeout_s)
        self.session = zenoh.open(conf)
        self._lock = threading.Lock()
        self._closed = False
        self._last_put = float("-inf")
        self._publishers: dict[str, Any] = {}
        self._queriers: dict[tuple[str, float], Any] = {}
        self._subscribers: list[tuple[Subscription, Any]] = []
        self._queryables: list[Any] = []
        self._workers: list[threading.Thread] = []
        self._tokens: list[Any] = []
        self.counters: collections.Counter[str] = collections.Counter()
        """published, publish_errors, serve_ok, serve_errors, query_ok/no_reply/timeout/error."""
        self.last_query_error: QueryFailure | None = None
        """Reason of the most recent failed :meth:`query` (None until one fails)."""
        self.last_query_error_detail: str = ""

    # ---- keys -------------------------------------------------------------------------------
    def full_key(self, key: str) -> str:
        """``key`` relative to the run -> absolute Zenoh key expression."""
        return self.prefix + key

    def relative_key(self, key_expr: object) -> str:
        """Absolute Zenoh key expression -> key relative to the run."""
        text = str(key_expr)
        return text[len(self.prefix) :] if text.startswith(self.prefix) else text

    # ---- pub/sub ----------------------------------------------------------------------------
    def _publisher(self, key: str) -> Any:
        with self._lock:
            pub = self._publishers.get(key)
            if pub is None:
                drop = self._drop_keys(key)
                pub = self.session.declare_publisher(
                    self.full_key(key),
                    congestion_control=zenoh.CongestionControl.DROP if drop else zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE,
                    priority=zenoh.Priority.DATA if key.startswith(DATA_PREFIXES) else None,
                )
                self._publishers[key] = pub
            return pub

    def publish(self, key: str, payload: bytes) -> None:
        """Put ``payload`` on ``lesc/<run>/<key>``; a no-op (counted) once closed."""
        if self._closed:
            self.counters["publish_after_close"] += 1
            return
        try:
            self._publisher(key).put(payload)
            self._last_put = time.monotonic()
            self.counters["published"] += 1
        except Exception as exc:  # noqa: BLE001 - a failing put must not kill a role
            self.counters["publish_errors"] += 1
            log.warning("publish on %s failed: %s", key, exc)

    def has_subscribers(self, key: str) -> bool:
        """True when some subscriber currently matches ``key`` (puts are dropped otherwise)."""
        return bool(self._publisher(key).matching_status.matching)

    def subscribe(self, pattern: str, maxsize: int = 1024, newest_only: bool = False) -> Subscription:
        """Receive ``lesc/<run>/<pattern>`` into a bounded queue; the Zenoh thread only copies bytes."""
        sub = Subscription(pattern, maxsize=maxsize, newest_only=newest_only)

        def on_sample(sample: Any) -> None:
            try:
                sub.offer(Message(self.relative_key(sample.key_expr), sample.payload.to_bytes()))
            except Exception:  # noqa: BLE001 - never raise on a Zenoh thread
                self.counters["subscriber_errors"] += 1

        zsub = self.session.declare_subscriber(self.full_key(pattern), on_sample)
        with self._lock:
            self._subscribers.append((sub, zsub))
        return sub

    # ---- query/reply -------------------------------------------------------------------------
    def serve(self, key: str, handler: QueryHandler) -> None:
        """Answer queries on ``key`` from one worker thread (channel-form queryable)."""
        queryable = self.session.declare_queryable(self.full_key(key))
        # Block on the handler, not on the queryable: a thread inside ``queryable.recv()`` holds a
        # borrow of the queryable and ``undeclare()`` would then fail with "Already borrowed".
        channel = queryable.handler
        worker = threading.Thread(
            target=self._serve_loop, args=(key, channel, handler), name=f"serve-{key}", daemon=True
        )
        with self._lock:
            self._queryables.append(queryable)
            self._workers.append(worker)
        worker.start()

    def _serve_loop(self, key: str, channel: Any, handler: QueryHandler) -> None:
        while True:
            try:
                query = channel.recv()
            except Exception:  # noqa: BLE001 - the channel closes when the queryable is undeclared
                return
            with query:
                payload = query.payload
                request = payload.to_bytes() if payload is not None else b""
                try:
                    reply = handler(request)
                except Exception as exc:  # noqa: BLE001 - a handler bug becomes an error reply
                    self.counters["serve_errors"] += 1
                    log.warning("handler for %s raised: %r", key, exc)
                    self._safe(query.reply_err, f"{type(exc).__name__}: {exc}".encode())
                    continue
                if reply is None:
                    self.counters["serve_none"] += 1
                    continue
                self.counters["serve_ok"] += 1
                self._safe(query.reply, query.key_expr, reply)

    def _safe(self, fn: Callable[..., Any], *args: Any) -> None:
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 - e.g. replying after the querier timed out
            self.counters["reply_errors"] += 1
            log.debug("reply failed: %s", exc)

    def _querier(self, key: str, timeout: float) -> Any:
        with self._lock:
            querier = self._queriers.get((key, timeout))
            if querier is None:
                querier = self.session.declare_querier(self.full_key(key), timeout=timeout)
                self._queriers[(key, timeout)] = querier
            return querier

    def query(self, key: str, payload: bytes = b"", timeout: float = 0.25) -> bytes | None:
        """First ok reply's bytes, or None (reason in :attr:`last_query_error`)."""
        if self._closed:
            return self._fail("error", "transport closed")
        try:
            replies = self._querier(key, float(timeout)).get(payload=payload)
            result: bytes | None = None
            failure: tuple[QueryFailure, str] = ("no_reply", "")
            for reply in replies:  # drain so the query is finalised
                if result is not None:
                    continue
                if reply.ok is not None:
                    result = reply.ok.payload.to_bytes()
                else:
                    detail = reply.err.payload.to_bytes().decode("utf-8", "replace")
                    failure = ("timeout" if detail == "Timeout" else "error", detail)
        except Exception as exc:  # noqa: BLE001
            return self._fail("error", repr(exc))
        if result is None:
            return self._fail(*failure)
        self.counters["query_ok"] += 1
        return result

    def _fail(self, reason: QueryFailure, detail: str) -> None:
        self.counters[f"query_{reason}"] += 1
        self.last_query_error = reason
        self.last_query_error_detail = detail
        return None

    # ---- liveliness --------------------------------------------------------------------------
    def declare_alive(self, role: str, id: str) -> Any:
        """Declare the liveliness token ``lesc/<run>/alive/<role>/<id>`` (held until close)."""
        token = self.session.liveliness().declare_token(self.full_key(f"alive/{role}/{id}"))
        with self._lock:
            self._tokens.append(token)
        return token

    def watch_alive(self, pattern: str, callback: AliveCallback) -> Any:
        """Call ``callback(kind, key)`` for liveliness changes under ``pattern`` (with history).

        The callback runs on a Zenoh thread: keep it short (record, enqueue, set an event).
        """

        def on_sample(sample: Any) -> None:
            kind = "delete" if sample.kind == zenoh.SampleKind.DELETE else "put"
            try:
                callback(kind, self.relative_key(sample.key_expr))
            except Exception as exc:  # noqa: BLE001
                self.counters["alive_callback_errors"] += 1
                log.warning("liveliness callback raised: %r", exc)

        zsub = self.session.liveliness().declare_subscriber(self.full_key(pattern), on_sample, history=True)
        with self._lock:
            self._subscribers.append((Subscription(pattern, maxsize=0), zsub))
        return zsub

    # ---- shutdown ----------------------------------------------------------------------------
    def close(self, timeout: float = 3.0, linger: float = 0.2) -> None:
        """Undeclare everything and close the session, never waiting more than ``timeout`` s.

        ``session.close()`` does not drain the transmission queue: closing right after a burst of
        puts lost the last few messages (measured on loopback), so close first waits until
        ``linger`` seconds have passed since the last publish (counted inside ``timeout``).
        """
        if self._closed:
            return
        since_put = time.monotonic() - self._last_put
        if since_put < linger:
            time.sleep(min(linger - since_put, timeout))
            timeout = max(0.1, timeout - (linger - since_put))
        with self._lock:
            if self._closed:
                return
            self._closed = True
            subs, self._subscribers = self._subscribers, []
            queryables, self._queryables = self._queryables, []
        for sub, _ in subs:
            sub.close()

        def shutdown() -> None:
            for queryable in queryables:  # closes the channels, so the workers exit
                try:
                    queryable.undeclare()
                except Exception as exc:  # noqa: BLE001
                    log.debug("undeclare failed: %s", exc)
            self.session.close()

        close_with_timeout(shutdown, timeout, "zenoh")
