"""Hostile and broken input never crashes or hangs a role (issue 10, part 1): deeply nested JSON in every
decoder and on every key a role receives is counted and dropped, and a role whose loop raises exits
non-zero at once although its zenoh session is open."""

from __future__ import annotations

import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from lesc_core import wire
from lesc_core.learner import Learner
from lesc_core.planner import Planner
from lesc_core.transport import InMemoryTransport
from services.cluster import free_port
from tests.test_roles import make_cfg

ROOT = Path(__file__).resolve().parents[1]
NESTED = b"[" * 3000 + b"]" * 3000  # 6 KB, 3000 deep


def nested_safetensors() -> bytes:
    header = b'{"__metadata__": {"run": "run", "x": "' + b"[" * 3000 + b'"}}'
    return struct.pack("<Q", len(header)) + header


def test_decoders_refuse_deep_nesting_before_parsing() -> None:
    with pytest.raises(wire.WireError, match="nested 3000 deep"):
        wire.decode_json(NESTED, wire.LearnerStatus)
    with pytest.raises(wire.WireError, match="nested"):
        wire.loads_bounded(NESTED)
    with pytest.raises(wire.WireError, match="nested"):
        wire.read_metadata(nested_safetensors())
    with pytest.raises(wire.WireError, match="exceeds"):
        wire.loads_bounded(b" " * (wire.MAX_JSON_BYTES + 1))
    assert wire.loads_bounded(b'{"a": [[1]], "s": "[[["}') == {"a": [[1]], "s": "[[["}


def test_nested_payloads_on_every_learner_and_planner_key_are_counted() -> None:
    cfg = make_cfg()
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    planner = Planner(cfg, tx)
    for key in ("transitions/actor-0", "episode/actor-0", "eval/evaluator-0"):
        tx.publish(key, NESTED)
        tx.publish(key, nested_safetensors())
    learner.pump()
    counted = {k: v for k, v in learner.counters.items() if k.startswith("malformed_")}
    assert counted == {"malformed_transitions": 2, "malformed_episode": 2, "malformed_eval": 2}
    for payload in (NESTED, nested_safetensors()):
        assert planner.add_pool_episode(payload) is False
        assert planner.load_weights(payload) is False
        reply = wire.decode_json(planner.handle(payload), wire.SelectReply)
        assert reply.status == "error"
    assert planner.counters["malformed_pool"] == 2 and planner.counters["malformed_select"] == 2


RAISES = textwrap.dedent("""
    import sys
    from services.processes import exit_on_error
    from services.zenoh_transport import ZenohTransport

    def role() -> int:
        tx = ZenohTransport("run", sys.argv[1])
        tx.subscribe("transitions/*")
        tx.declare_alive("actor", "9")
        raise RuntimeError("boom")

    exit_on_error("actor", role)
""")


def test_a_role_that_raises_exits_nonzero_at_once() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "services.cli", "router", "--listen", endpoint], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, "-c", RAISES, endpoint], cwd=ROOT, capture_output=True, text=True,
                              timeout=30)
        assert proc.returncode == 1 and "RuntimeError: boom" in proc.stderr
        assert time.monotonic() - t0 < 15.0  # interpreter + zenoh start-up included; the exit itself is immediate
    finally:
        router.terminate()
        router.wait(timeout=10)
