"""``lesc actor --actor-id auto``: an actor id unique per container and stable across its restarts.

Replicas of one compose service share their command line, and compose gives them no replica index. Under a
bridge network each container has its own hostname, but under ``network_mode: host`` every replica has the
host's. What is always its own is the container id, which the engine mounts the container's ``hostname``,
``hosts`` and ``resolv.conf`` from (``/var/lib/docker/containers/<id>/…`` in ``/proc/self/mountinfo``, on
cgroup v1 and v2 alike). The id is the CRC-32 of that container id: the same after ``restart: on-failure``
restarts the container, different for every replica (a collision is a 1-in-4-billion event per pair).
"""

from __future__ import annotations

import re
import zlib
from pathlib import Path

_CONTAINER = re.compile(r"/containers/([0-9a-f]{64})/")


def container_id(mountinfo: str) -> str | None:
    """The 64-hex container id the engine's mounts name, or None outside a container."""
    m = _CONTAINER.search(mountinfo)
    return m.group(1) if m else None


def actor_id_of(container: str) -> int:
    """The actor index K for a container id: its CRC-32 (0 ≤ K < 2³²)."""
    return zlib.crc32(container.encode())


def resolve_actor_id(value: str, mountinfo_path: Path = Path("/proc/self/mountinfo")) -> int:
    """``--actor-id``: a non-negative integer K, or ``auto`` (in a container: :func:`actor_id_of` its id).
    Raises ValueError with what to do instead."""
    if value != "auto":
        try:
            k = int(value)
        except ValueError:
            raise ValueError(f"--actor-id must be an integer K >= 0 or 'auto', not {value!r}") from None
        if k < 0:
            raise ValueError(f"--actor-id must be >= 0, not {k}")
        return k
    try:
        text = mountinfo_path.read_text()
    except OSError:
        text = ""
    found = container_id(text)
    if found is None:
        raise ValueError("--actor-id auto names a container's actor, but no container id was found in "
                         f"{mountinfo_path}: outside a container give each actor --actor-id K "
                         "(lesc train does that by itself)")
    return actor_id_of(found)
