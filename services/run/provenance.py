"""Where a run or a benchmark figure came from: the machine, the source revision and the command.

``machine_info()`` is written beside every benchmark result; :func:`record_start` appends one start record (the
resolved configuration's hash and setting hash, the git revision, the machine, the command line) to a run
directory's ``run.json`` at every start and resume, so a run's record says what produced each stretch of it.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from lesc_core.config import RunConfig

SOURCE = Path(__file__).resolve().parents[2]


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


def git_revision(source: Path = SOURCE) -> dict[str, object] | None:
    """``{"commit": sha, "dirty": bool}`` of the source tree this code runs from, or None outside a git checkout
    (an installed wheel, a container image without ``.git``)."""
    try:
        sha = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip() != ""
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": sha, "dirty": dirty}


def start_record(cfg: RunConfig, resume: str | None, argv: list[str] | None = None) -> dict[str, Any]:
    """What one start of a run was: configuration (hash of the whole resolved config, and of its setting:
    everything but seed, run id and budget), source revision, machine record and command line."""
    host = machine_info()
    return {"time": time.time(), "resume": resume, "config_hash": cfg.config_hash(),
            "setting_hash": cfg.setting_hash(), "git": git_revision(),
            "machine": {k: host[k] for k in ("cpu", "cpu_capability", "cores_visible", "torch")},
            "argv": list(sys.argv if argv is None else argv)}


def record_start(run_dir: Path, cfg: RunConfig, resume: str | None, argv: list[str] | None = None) -> dict[str, Any]:
    """Append :func:`start_record` to ``<run_dir>/run.json`` (``{"starts": [...]}``), written whole."""
    from services.run.runio import atomic_write_text

    path = Path(run_dir) / "run.json"
    try:
        starts = json.loads(path.read_text()).get("starts", []) if path.exists() else []
    except (OSError, ValueError, AttributeError):
        starts = []  # an unreadable record is replaced, never fatal to training
    rec = start_record(cfg, resume, argv)
    atomic_write_text(path, json.dumps({"starts": [*starts, rec]}, indent=1))
    return rec


def read_starts(run_dir: Path) -> list[dict[str, Any]]:
    """The start records of a run directory (empty for a run from before ``run.json``)."""
    path = Path(run_dir) / "run.json"
    if not path.exists():
        return []
    return list(json.loads(path.read_text()).get("starts", []))
