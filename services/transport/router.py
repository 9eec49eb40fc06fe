"""The Zenoh router as our own Python process (docs/algorithm.md §5.1, §5.2): a router-mode session, nothing else.

``python -m services.transport.router --listen tcp/127.0.0.1:7447`` prints one ``router ready <endpoint>`` line
once listening and exits cleanly on SIGTERM or SIGINT.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

import zenoh

from services.transport.zenoh_transport import close_with_timeout, zenoh_config


def run_router(listen: str, stop_event: threading.Event, close_timeout: float = 3.0,
               config_file: str | None = None) -> None:
    """Open a router-mode session listening on ``listen`` and block until ``stop_event`` is set.
    ``config_file`` (JSON5) adds credentials (``transport/auth/usrpwd/dictionary_file``), TLS and an
    ``access_control`` block (deploy/auth/)."""
    t0 = time.perf_counter()
    session = zenoh.open(zenoh_config("router", listen=[listen], config_file=config_file))
    print(f"router ready {listen} ({time.perf_counter() - t0:.2f} s)", flush=True)
    try:
        while not stop_event.wait(0.2):
            pass
    finally:
        close_with_timeout(session.close, close_timeout, "router")


def main(listen: str, config_file: str | None = None) -> int:
    """Run the router until SIGTERM/SIGINT; returns the exit status."""
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    zenoh.init_log_from_env_or("warn")
    run_router(listen, stop, config_file=config_file)
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="lesc Zenoh router")
    parser.add_argument("--listen", default="tcp/0.0.0.0:7447", help="Zenoh endpoint to listen on")
    sys.exit(main(parser.parse_args().listen))
