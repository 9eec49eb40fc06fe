"""Machine description written beside every benchmark result (SPEC §6)."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo (or platform)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, object]:
    """CPU, core count, GPU (none here) and the versions that matter for speed."""
    import mujoco
    import torch

    try:
        import zenoh

        zenoh_version = getattr(zenoh, "__version__", "1.x")
    except ImportError:  # pragma: no cover
        zenoh_version = None
    # the instruction set torch's CPU kernels dispatch to (e.g. AVX2, AVX512): runs repeat float for float only
    # between hosts that share it
    return {"cpu": cpu_model(), "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "cores_visible": os.cpu_count(), "gpu": None, "python": platform.python_version(),
            "torch": torch.__version__, "torch_threads": torch.get_num_threads(), "mujoco": mujoco.__version__,
            "zenoh": zenoh_version}
