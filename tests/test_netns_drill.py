"""bench/delay_relay.py, bench/netns_drill.py's delay line (the kernel here has no sch_netem): a TCP stream through
it arrives whole, in order, and each way no sooner than the configured one-way latency."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from services.run.cluster import free_port

ROOT = Path(__file__).resolve().parents[1]


def test_the_delay_relay_keeps_the_stream_and_adds_its_latency() -> None:
    echo = socket.create_server(("127.0.0.1", 0))
    echo_port = echo.getsockname()[1]

    def serve() -> None:
        conn, _ = echo.accept()
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    threading.Thread(target=serve, daemon=True).start()
    port = free_port()
    relay = subprocess.Popen([sys.executable, "-m", "bench.delay_relay", str(port), "127.0.0.1",
                              str(echo_port), "0.05", "0.01"], cwd=ROOT)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                client = socket.create_connection(("127.0.0.1", port), timeout=5)
                break
            except OSError:
                assert time.monotonic() < deadline, "the relay never listened"
                time.sleep(0.1)
        with client:
            payload = bytes(range(256)) * 800  # 200 KB, many chunks
            t0 = time.monotonic()
            client.sendall(payload)
            got = b""
            while len(got) < len(payload):
                got += client.recv(65536)
            rtt = time.monotonic() - t0
        assert got == payload  # whole and in order, through two jittered delay lines
        assert rtt >= 2 * 0.05 * 0.5  # each way ~50 ms (± jitter): well above a loopback round trip
    finally:
        relay.terminate()
        relay.wait(timeout=10)
        echo.close()
