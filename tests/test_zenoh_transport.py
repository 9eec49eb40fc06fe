"""ZenohTransport across real processes on loopback: a router subprocess, a peer role in another
subprocess and the test process as the third client (docs/algorithm.md §5.2, §5.3, §5.7, §5.9).

The child roles live at the bottom of this file and run as ``python -m tests.test_zenoh_transport``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from services.transport.zenoh_transport import ZenohTransport, zenoh_config

ROOT = Path(__file__).resolve().parents[1]
RUN = "ztest"
N_MESSAGES = 3000


def free_port() -> int:
    """A TCP port that was free on 127.0.0.1 a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn(*args: str) -> subprocess.Popen[str]:
    """Start ``python -m <args>`` from the repository root with line-buffered text stdout."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)


def wait_line(proc: subprocess.Popen[str], prefix: str, timeout: float = 15.0) -> str:
    """Read the child's stdout until a line starting with ``prefix`` (fails on timeout or exit)."""
    found: list[str] = []

    def reader() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith(prefix):
                found.append(line.strip())
                return

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    t.join(timeout)
    assert found, f"no {prefix!r} line from {proc.args} (rc={proc.poll()})"
    return found[0]


def stop(proc: subprocess.Popen[str], timeout: float = 10.0) -> int:
    """SIGTERM the child and return its exit status (SIGKILL if it ignores us)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


@pytest.fixture(scope="module")
def router() -> Iterator[str]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = spawn("services.transport.router", "--listen", endpoint)
    wait_line(proc, "router ready")
    yield endpoint
    t0 = time.monotonic()
    assert stop(proc) == 0
    assert time.monotonic() - t0 < 10.0


@pytest.fixture
def client(router: str) -> Iterator[ZenohTransport]:
    transport = ZenohTransport(RUN, router)
    yield transport
    transport.close()


def wait_until(predicate, timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


def test_config_is_explicit() -> None:
    conf = zenoh_config("client", connect=["tcp/127.0.0.1:1"])

    def get(c, key: str):  # get_json returns JSON text
        return json.loads(c.get_json(key))

    assert get(conf, "mode") == "client"
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "transport/shared_memory/enabled") is False
    assert get(conf, "connect/timeout_ms") == -1
    assert get(conf, "connect/endpoints") == ["tcp/127.0.0.1:1"]
    router_conf = zenoh_config("router", listen=["tcp/127.0.0.1:2"])
    assert get(router_conf, "listen/endpoints") == ["tcp/127.0.0.1:2"]
    assert get(router_conf, "mode") == "router"


def test_pubsub_in_order_and_wildcard(router: str, client: ZenohTransport) -> None:
    exact = client.subscribe("transitions/a", maxsize=N_MESSAGES + 10)
    wild = client.subscribe("transitions/*", maxsize=2 * N_MESSAGES + 10)
    pub = spawn("tests.test_zenoh_transport", "publisher", router)
    rate_line = wait_line(pub, "published")
    assert pub.wait(10) == 0
    ok = wait_until(lambda: len(exact) >= N_MESSAGES and len(wild) >= N_MESSAGES + 10, 10.0)
    assert ok, (len(exact), len(wild), rate_line, [m.payload[:4] for m in wild.poll() if m.key.endswith("b")])
    got = exact.poll()
    assert [m.key for m in got] == ["transitions/a"] * N_MESSAGES
    assert [int.from_bytes(m.payload[:4], "little") for m in got] == list(range(N_MESSAGES))
    assert all(len(m.payload) == 40_000 for m in got)
    all_msgs = wild.poll()
    assert sorted({m.key for m in all_msgs}) == ["transitions/a", "transitions/b"]
    b_seq = [int.from_bytes(m.payload[:4], "little") for m in all_msgs if m.key == "transitions/b"]
    assert b_seq == list(range(10))
    assert exact.dropped == 0 and wild.dropped == 0
    print(rate_line)


def test_queries_liveliness_and_kill(router: str, client: ZenohTransport) -> None:
    events: list[tuple[str, str]] = []
    client.watch_alive("alive/**", lambda kind, key: events.append((kind, key)))
    server = spawn("tests.test_zenoh_transport", "server", router)
    try:
        wait_line(server, "serving")
        assert wait_until(lambda: ("put", "alive/planner/p0") in events, 5.0)
        # The queryable's declaration reaches us through the router shortly after "serving".
        assert wait_until(lambda: client.query("planner/select", b"hi", timeout=1.0) is not None, 5.0)
        rtts = []
        for i in range(200):
            t0 = time.perf_counter()
            assert client.query("planner/select", b"q%d" % i) == b"echo:q%d" % i
            rtts.append(time.perf_counter() - t0)
        rtts.sort()
        print(f"query round trip p50 {rtts[100] * 1e3:.2f} ms, p99 {rtts[198] * 1e3:.2f} ms")

        assert client.query("planner/select", b"boom") is None
        assert client.last_query_error == "error"
        assert "RuntimeError" in client.last_query_error_detail
        assert client.query("planner/select", b"after") == b"echo:after"  # the worker survived

        t0 = time.perf_counter()
        assert client.query("planner/select", b"slow", timeout=0.2) is None
        assert client.last_query_error == "timeout"
        assert 0.15 < time.perf_counter() - t0 < 1.5

        t0 = time.perf_counter()  # zero replies: returns at once, without waiting for the timeout
        assert client.query("planner/absent", b"x", timeout=2.0) is None
        assert time.perf_counter() - t0 < 0.5
        print(f"query with zero replies returned in {(time.perf_counter() - t0) * 1e3:.2f} ms")
        assert client.last_query_error == "no_reply"
        assert client.counters["query_no_reply"] == 1
        assert client.counters["query_error"] == 1 and client.counters["query_timeout"] == 1

        server.kill()  # SIGKILL: the router notices the dead link and deletes the token
        t0 = time.perf_counter()
        assert wait_until(lambda: ("delete", "alive/planner/p0") in events, 3.0)
        print(f"liveliness DELETE after SIGKILL in {(time.perf_counter() - t0) * 1e3:.0f} ms")
    finally:
        server.kill()
        server.wait()


def test_close_is_bounded_even_without_router() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = spawn("services.transport.router", "--listen", endpoint)
    wait_line(proc, "router ready")
    transport = ZenohTransport(RUN, endpoint)
    sub = transport.subscribe("status/*", newest_only=True)
    transport.serve("weights/actor/latest", lambda req: b"w")
    transport.publish("status/learner/0", b"{}")
    proc.kill()
    proc.wait()
    t0 = time.monotonic()
    transport.close()
    assert time.monotonic() - t0 < 3.5
    transport.publish("status/learner/0", b"{}")  # a no-op after close
    assert transport.query("weights/actor/latest") is None
    assert sub.poll() == []


# ---- child roles ----------------------------------------------------------------------------
def _publisher(endpoint: str) -> None:
    transport = ZenohTransport(RUN, endpoint)
    # Puts without a matching subscriber are dropped: wait for the test's subscription.
    assert wait_until(lambda: transport.has_subscribers("transitions/a"), 10.0)
    body = bytes(40_000 - 4)
    t0 = time.perf_counter()
    for seq in range(N_MESSAGES):
        transport.publish("transitions/a", seq.to_bytes(4, "little") + body)
    elapsed = time.perf_counter() - t0
    for seq in range(10):
        transport.publish("transitions/b", seq.to_bytes(4, "little") + body)
    print(f"published {N_MESSAGES} x 40,000 B in {elapsed:.3f} s = {N_MESSAGES / elapsed:,.0f} msg/s")
    transport.close()


def _server(endpoint: str) -> None:
    transport = ZenohTransport(RUN, endpoint)

    def handler(request: bytes) -> bytes:
        if request == b"boom":
            raise RuntimeError("handler failure")
        if request == b"slow":
            time.sleep(0.4)
        return b"echo:" + request

    transport.serve("planner/select", handler)
    transport.declare_alive("planner", "p0")
    print("serving", flush=True)
    stopped = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stopped.set())
    stopped.wait(30.0)
    transport.close()


if __name__ == "__main__":
    {"publisher": _publisher, "server": _server}[sys.argv[1]](sys.argv[2])


def test_a_flooded_key_loses_only_its_own_messages() -> None:
    """issue 10: a client flooding one key cannot crowd another key out of a subscription's queue; the
    losses are counted against the flooder, and polling takes the keys in turn."""
    from lesc_core.wire.transport import Message, Subscription

    sub = Subscription("transitions/*", maxsize=64)
    for i in range(10_000):
        sub.offer(Message("transitions/actor-99", b"x%d" % i))
        if i % 500 == 0:
            sub.offer(Message("transitions/actor-0", b"h%d" % (i // 500)))
    assert len(sub) == 64
    assert sub.dropped == sub.dropped_by_key["transitions/actor-99"] == 10_000 + 20 - 64
    got = sub.poll()
    honest = [m.payload for m in got if m.key == "transitions/actor-0"]
    assert honest == [b"h%d" % k for k in range(20)]  # every one, in order
    flood = [int(m.payload[1:]) for m in got if m.key == "transitions/actor-99"]
    assert flood == sorted(flood)  # the flooder's survivors keep their order
    # round-robin: a poll of one at a time alternates between waiting keys
    for i in range(5):
        sub.offer(Message("a", b"a%d" % i))
        sub.offer(Message("b", b"b%d" % i))
    sub.offer(Message("a", b"a5"))
    assert [sub.poll(1)[0].payload for _ in range(4)] == [b"a0", b"b0", b"a1", b"b1"]
    assert sub.latest().payload == b"a5" and len(sub) == 0


def test_a_flood_over_zenoh_does_not_crowd_out_an_honest_publisher(router: str) -> None:
    """The same across real Zenoh sessions: 5,000 messages on one key and 50 on another into a 256-slot
    subscription that is not drained meanwhile; all 50 honest ones arrive."""
    sub_tx, flood_tx, honest_tx = (ZenohTransport(RUN, router) for _ in range(3))
    try:
        sub = sub_tx.subscribe("transitions/*", maxsize=256)
        assert wait_until(lambda: flood_tx.has_subscribers("transitions/actor-99")
                          and honest_tx.has_subscribers("transitions/actor-0"), 10.0)
        for i in range(5000):
            flood_tx.publish("transitions/actor-99", b"x" * 64)
            if i % 100 == 0:
                honest_tx.publish("transitions/actor-0", b"h%d" % (i // 100))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and sub.dropped + len(sub) < 5050:
            time.sleep(0.1)
        got = [m.payload for m in sub.poll() if m.key == "transitions/actor-0"]
        assert got == [b"h%d" % k for k in range(50)]
        assert sub.dropped_by_key["transitions/actor-0"] == 0 and sub.dropped > 0
    finally:
        for tx in (sub_tx, flood_tx, honest_tx):
            tx.close()
