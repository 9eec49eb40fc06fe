"""MCAP recording, crash recovery and summaries (docs/algorithm.md §5.12–§5.14).

Files are ``<dir>/<run>_<role><id>_<boot>_<NNNN>.mcap.part`` while written and ``….mcap`` once
finished. Every message is a JSON object on a ``json`` channel whose ``jsonschema`` schema has its
``$defs``/``$ref`` inlined (Foxglove). The writer closes its chunk at every episode end, so a killed
process loses at most the episode in progress, and :func:`recover` rewrites what survived.
"""

from __future__ import annotations

import collections
import json
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

PROFILE = "lesc"
MIB = 1024 * 1024
STEP_TOPIC = "/lesc/step"
EPISODE_TOPIC = "/lesc/episode"


# ---- schemas ------------------------------------------------------------------------------------
def inline_refs(schema: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``schema`` with every local ``#/$defs/…`` reference replaced by its definition.

    Keys next to a ``$ref`` (e.g. a field's description) are kept and win over the definition's.
    A recursive model cannot be inlined; its inner occurrence becomes a plain ``object``.
    """
    defs: Mapping[str, Any] = schema.get("$defs", {})

    def resolve(node: Any, stack: tuple[str, ...]) -> Any:
        if isinstance(node, list):
            return [resolve(item, stack) for item in node]
        if not isinstance(node, Mapping):
            return node
        ref = node.get("$ref")
        rest = {k: resolve(v, stack) for k, v in node.items() if k not in ("$ref", "$defs")}
        if not isinstance(ref, str):
            return rest
        prefix = "#/$defs/"
        if not ref.startswith(prefix):
            raise ValueError(f"cannot inline non-local reference {ref!r}")
        name = ref[len(prefix) :]
        if name in stack:
            return {"type": "object", **rest}
        return {**resolve(defs[name], (*stack, name)), **rest}

    out = resolve(schema, ())
    out.setdefault("type", "object")
    return out


def schema_for(model: Any) -> tuple[str, dict[str, Any]]:
    """(name, inlined jsonschema) for a pydantic model class or a ready jsonschema dict."""
    if isinstance(model, Mapping):
        return str(model.get("title", "object")), inline_refs(model)
    return model.__name__, inline_refs(model.model_json_schema())


def _encode(message: Any) -> bytes:
    if hasattr(message, "model_dump_json"):
        return message.model_dump_json().encode()
    if not isinstance(message, Mapping):
        raise TypeError(f"a recorded message must be a pydantic model or a dict, not {type(message)}")
    return json.dumps(message, separators=(",", ":"), allow_nan=True).encode()


# ---- writer ---------------------------------------------------------------------------------------
class McapRecorder:
    """One actor's (or evaluator's) rotating MCAP recording.

    ``register(topic, model_cls)`` declares a topic; its schema and channel are written lazily to
    each file on the first message. ``end_episode()`` closes the current chunk and flushes, and
    rotates to the next file after ``rotate_episodes`` episodes or ``rotate_bytes`` bytes.
    """

    def __init__(
        self,
        directory: Path,
        run: str,
        role: str,
        actor_id: str,
        boot: str,
        metadata: Mapping[str, Any] | None = None,
        rotate_episodes: int = 50,
        rotate_bytes: int = 256 * MIB,
        chunk_size: int = MIB,
    ) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.stem = f"{run}_{role}{actor_id}_{boot}"
        self.metadata = {"run": run, "role": role, "id": actor_id, "boot": boot}
        self.metadata.update({str(k): v if isinstance(v, str) else json.dumps(v) for k, v in (metadata or {}).items()})
        self.rotate_episodes = rotate_episodes
        self.rotate_bytes = rotate_bytes
        self.chunk_size = chunk_size
        self._topics: dict[str, tuple[str, bytes]] = {}
        self._channels: dict[str, int] = {}
        self._preamble: list[tuple[str, Callable[[int], Any]]] = []
        self._writer: Writer | None = None
        self._file: IO[bytes] | None = None
        self._index = 0
        self._episodes_in_file = 0
        self.finished: list[Path] = []
        """Completed ``.mcap`` files, in order."""
        self.messages = 0
        self._open()

    @property
    def path(self) -> Path | None:
        """The ``.part`` file being written (None between a rotation and the next message)."""
        return self._part_path(self._index) if self._writer is not None else None

    def _part_path(self, index: int) -> Path:
        return self.directory / f"{self.stem}_{index:04d}.mcap.part"

    def _open(self, log_time_ns: int | None = None) -> None:
        self._file = open(self._part_path(self._index), "wb")  # noqa: SIM115 - closed in _finish
        self._writer = Writer(
            self._file, chunk_size=self.chunk_size, compression=CompressionType.ZSTD, enable_crcs=True
        )
        self._writer.start(profile=PROFILE, library="lesc")
        self._writer.add_metadata("lesc", {**self.metadata, "file_index": str(self._index)})
        self._channels = {}
        self._episodes_in_file = 0
        t = time.time_ns() if log_time_ns is None else int(log_time_ns)
        for topic, make in self._preamble:
            self.write(topic, make(t), log_time_ns=t)

    def add_preamble(self, topic: str, make: Callable[[int], Any], schema: Any = None) -> None:
        """Write ``make(log_time_ns)`` on ``topic`` at the start of every file (the open one now), e.g. a
        static Foxglove scene; ``schema`` (a pydantic class or jsonschema dict) registers the topic."""
        if schema is not None:
            self.register(topic, schema)
        self._preamble.append((topic, make))
        if self._writer is not None:
            t = time.time_ns()
            self.write(topic, make(t), log_time_ns=t)

    def register(self, topic: str, model_cls: Any) -> None:
        """Declare ``topic`` with a pydantic model class (or a jsonschema dict) as its schema."""
        name, schema = schema_for(model_cls)
        self._topics[topic] = (name, json.dumps(schema).encode())

    def write(self, topic: str, message: Any, log_time_ns: int | None = None, sequence: int = 0) -> None:
        """Record one JSON message; log_time = publish_time (wall-clock ns by default)."""
        if topic not in self._topics:
            self.register(
                topic,
                type(message)
                if hasattr(message, "model_json_schema")
                else {"title": topic.strip("/").replace("/", "_"), "type": "object"},
            )
        if self._writer is None:
            self._index += 1
            self._open(log_time_ns)
        assert self._writer is not None
        channel = self._channels.get(topic)
        if channel is None:
            name, schema = self._topics[topic]
            schema_id = self._writer.register_schema(name, "jsonschema", schema)
            channel = self._writer.register_channel(topic, "json", schema_id)
            self._channels[topic] = channel
        t = time.time_ns() if log_time_ns is None else int(log_time_ns)
        self._writer.add_message(channel, log_time=t, data=_encode(message), publish_time=t, sequence=int(sequence))
        self.messages += 1

    def flush(self) -> None:
        """Close the chunk in progress and flush the file (no fsync)."""
        if self._writer is None or self._file is None:
            return
        flush = getattr(self._writer, "flush", None)  # public since mcap 1.3
        if flush is not None:
            flush()
        else:  # older mcap: the name-mangled private chunk finaliser
            self._writer._Writer__finalize_chunk()  # type: ignore[attr-defined]
            self._file.flush()

    def end_episode(self) -> None:
        """Mark an episode boundary: flush, then rotate when the file is due."""
        if self._writer is None or self._file is None:
            return
        self.flush()
        self._episodes_in_file += 1
        if self._episodes_in_file >= self.rotate_episodes or self._file.tell() >= self.rotate_bytes:
            self._finish()

    def _finish(self) -> None:
        if self._writer is None or self._file is None:
            return
        self._writer.finish()
        self._file.close()
        part = self._part_path(self._index)
        final = part.with_suffix("")  # drop ".part"
        os.replace(part, final)
        self.finished.append(final)
        self._writer, self._file = None, None

    def close(self) -> None:
        """Finish the current file and rename it ``.mcap`` (idempotent)."""
        self._finish()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


# ---- recovery ---------------------------------------------------------------------------------------
@dataclass
class RecoverReport:
    """What :func:`recover` salvaged: messages kept, bytes after the last complete record, output."""

    kept: int
    lost_bytes: int
    out_path: Path
    error: str = ""


def recover(part_path: Path, record_size_limit: int = 1 << 30) -> RecoverReport:
    """Rewrite the complete chunks of a crashed recording as a complete ``.mcap``. The input is never
    deleted: ``X.mcap.part`` becomes ``X.mcap`` with the original kept as ``X.mcap.part.orig`` (which
    readers skip); any other file ``X.mcap`` is rewritten to ``X.recovered.mcap`` beside it.

    Streams the records (schemas, channels, messages and metadata inside complete, CRC-valid chunks)
    until the truncation, rewrites them to a fresh file, checks that a seeking reader sees exactly the
    kept messages and only then renames it into place. An existing output is never overwritten.
    """
    part_path = Path(part_path)
    name = part_path.name
    if not part_path.is_file():
        raise FileNotFoundError(f"no recording at {part_path}")
    if name.endswith(".mcap.part"):
        out_path = part_path.with_name(name[: -len(".part")])
    else:
        stem = name[: -len(".mcap")] if name.endswith(".mcap") else name
        out_path = part_path.with_name(stem + ".recovered.mcap")
    if out_path.exists():
        raise FileExistsError(f"{out_path} already exists; move it away to recover {part_path} again")
    tmp_path = out_path.with_name(out_path.name + ".tmp")
    size = part_path.stat().st_size
    kept, good_offset, error = 0, 0, ""
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(part_path, "rb") as src, open(tmp_path, "wb") as dst:
        writer = Writer(dst, compression=CompressionType.ZSTD, enable_crcs=True)
        writer.start(profile=PROFILE, library="lesc-recover")
        try:
            for record in StreamReader(src, validate_crcs=True, record_size_limit=record_size_limit).records:
                if isinstance(record, Schema) and record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schema_ids.get(record.schema_id, 0),
                        dict(record.metadata),
                    )
                elif isinstance(record, Message):
                    writer.add_message(
                        channel_ids[record.channel_id],
                        record.log_time,
                        record.data,
                        record.publish_time,
                        record.sequence,
                    )
                    kept += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                good_offset = src.tell()
        except Exception as exc:  # noqa: BLE001 - EndOfFile, McapError, CRC or zstd errors: stop here
            error = f"{type(exc).__name__}: {exc}"
        writer.finish()
    with open(tmp_path, "rb") as f:
        verified = sum(1 for _ in make_reader(f).iter_messages(log_time_order=False))
    if verified != kept:
        tmp_path.unlink()
        raise RuntimeError(f"recovered file has {verified} messages, expected {kept}; kept {part_path}")
    os.replace(tmp_path, out_path)
    if name.endswith(".mcap.part"):
        os.replace(part_path, part_path.with_name(name + ".orig"))
    return RecoverReport(kept=kept, lost_bytes=size - good_offset, out_path=out_path, error=error)


# ---- reading and summaries ----------------------------------------------------------------------------
def read_messages(path: Path) -> Iterator[tuple[str, dict[str, Any], int]]:
    """Yield ``(topic, decoded JSON, log_time)`` from a finished ``.mcap`` or a (truncated) ``.part``.

    ``.part`` files, and ``.mcap`` files a seeking reader cannot read to the end (truncated), are
    streamed in file order and end quietly at the first incomplete record.
    """
    path = Path(path)
    done = 0
    if not path.name.endswith(".part"):
        try:
            with open(path, "rb") as f:
                for _schema, channel, message in make_reader(f).iter_messages():
                    yield channel.topic, json.loads(message.data), message.log_time
                    done += 1
            return
        except Exception:  # noqa: BLE001 - no summary or a cut file: stream what is complete instead
            pass
    with open(path, "rb") as f:
        messages = NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False)
        try:
            for k, (_schema, channel, message) in enumerate(messages):
                if k >= done:
                    yield channel.topic, json.loads(message.data), message.log_time
        except Exception:  # noqa: BLE001 - the truncation point
            return


def _expand(paths: Iterable[Path]) -> list[Path]:
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out.extend(sorted(q for q in p.rglob("*") if q.name.endswith((".mcap", ".mcap.part"))))
        else:
            out.append(p)
    return out


def summarise(paths: Iterable[Path]) -> dict[str, Any]:
    """Episodes, steps, successes and decision sources, overall and per actor.

    Reads ``/lesc/step`` (fields ``actor``, ``episode``, ``t``, ``success``, optional ``hl_source``)
    and ``/lesc/episode`` (``episode``, ``actor``, ``kind``, ``length``, ``success``) generically as
    dicts; directories are searched for recordings.
    """
    files = _expand(paths)
    per_actor: dict[str, dict[str, Any]] = collections.defaultdict(
        lambda: {
            "episodes": 0,
            "steps": 0,
            "successes": 0,
            "episode_ids": set(),
            "kinds": collections.Counter(),
            "sources": collections.Counter(),
        }
    )
    evals: list[dict[str, Any]] = []
    for path in files:
        for topic, msg, _t in read_messages(path):
            if topic == "/lesc/eval":
                evals.append({k: msg.get(k) for k in ("evaluator", "env_steps", "success_rate", "episodes")})
                continue
            if topic not in (STEP_TOPIC, EPISODE_TOPIC):
                continue
            actor = str(msg.get("actor", "?"))
            entry = per_actor[actor]
            if topic == STEP_TOPIC:
                entry["steps"] += 1
                if "hl_source" in msg:
                    entry["sources"][str(msg["hl_source"])] += 1
                if "episode" in msg:
                    entry["episode_ids"].add(str(msg["episode"]))
            elif topic == EPISODE_TOPIC:
                entry["episodes"] += 1
                entry["successes"] += int(bool(msg.get("success", False)))
                entry["kinds"][str(msg.get("kind", "?"))] += 1
    actors: dict[str, dict[str, Any]] = {}
    for actor, e in sorted(per_actor.items()):
        actors[actor] = {
            "episodes": e["episodes"],
            "steps": e["steps"],
            "successes": e["successes"],
            "success_rate": e["successes"] / e["episodes"] if e["episodes"] else 0.0,
            "episodes_with_steps": len(e["episode_ids"]),
            "kinds": dict(e["kinds"]),
            "sources": dict(e["sources"]),
        }
    total = {k: sum(a[k] for a in actors.values()) for k in ("episodes", "steps", "successes")}
    sources: collections.Counter[str] = collections.Counter()
    for a in actors.values():
        sources.update(a["sources"])
    return {
        "files": len(files),
        **total,
        "success_rate": total["successes"] / total["episodes"] if total["episodes"] else 0.0,
        "sources": dict(sources),
        "per_actor": actors,
        "evals": evals,
    }
