"""How long a role lives: as long as the ``lesc train`` that started it (no heavy imports: the router uses it)."""

from __future__ import annotations

import ctypes
import os
import signal
import sys


def die_with_supervisor() -> None:
    """A role that ``lesc train`` started (``LESC_SUPERVISOR_PID`` set) gets SIGTERM when the supervisor dies,
    however it dies (Linux ``PR_SET_PDEATHSIG``): it then writes its final checkpoint and exits, instead of
    training on unsupervised after a kill -9 of ``lesc train`` (issue 35). Already orphaned: exit at once."""
    pid = os.environ.get("LESC_SUPERVISOR_PID")
    if not pid or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != int(pid):  # it died before the prctl
        os._exit(1)
