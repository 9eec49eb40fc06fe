"""MCAP recorder, crash recovery, reading and summaries (docs/algorithm.md §5.12–§5.14)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from pydantic import BaseModel

from services.recording.recorder import McapRecorder, inline_refs, read_messages, recover, summarise

ROOT = Path(__file__).resolve().parents[1]
STEPS = 20


class Vec(BaseModel):
    x: float
    y: float


class Step(BaseModel):
    actor: str
    episode: str
    t: int
    success: bool
    hl_source: int
    xy: list[float]
    subgoal: Vec | None = None
    path: list[Vec] = []


class Episode(BaseModel):
    episode: str
    actor: str
    kind: str
    length: int
    success: bool


def write_episode(rec: McapRecorder, k: int, steps: int = STEPS, actor: str = "0", finish: bool = True) -> None:
    """``steps`` step messages, then (if ``finish``) the summary and the episode boundary."""
    ep = f"{actor}-boot-{k}"
    for t in range(steps):
        step = Step(
            actor=actor,
            episode=ep,
            t=t,
            success=t == steps - 1 and k % 2 == 0,
            hl_source=t % 3,
            xy=[0.1 * t, -0.5 * t],
            subgoal=Vec(x=t, y=k),
            path=[Vec(x=1, y=2)],
        )
        rec.write("/lesc/step", step, log_time_ns=1_000_000 * (k * 1000 + t), sequence=t)
    if finish:
        rec.write(
            "/lesc/episode",
            Episode(episode=ep, actor=actor, kind="train", length=steps, success=k % 2 == 0),
            log_time_ns=1_000_000 * (k * 1000 + steps),
        )
        rec.end_episode()


def recorder(tmp_path: Path, **kw) -> McapRecorder:
    rec = McapRecorder(tmp_path, "r1", "actor", "0", "b00t", {"env_id": "lesc/PointMaze-v0", "seed": 3}, **kw)
    rec.register("/lesc/step", Step)
    rec.register("/lesc/episode", Episode)
    return rec


def count(path: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    with open(path, "rb") as f:
        for _s, channel, _m in make_reader(f).iter_messages():
            out[channel.topic] = out.get(channel.topic, 0) + 1
    return out


def test_schema_is_inlined_object() -> None:
    schema = inline_refs(Step.model_json_schema())
    assert schema["type"] == "object"
    assert "$ref" not in json.dumps(schema) and "$defs" not in schema
    assert schema["properties"]["path"]["items"]["properties"]["x"]["type"] == "number"


def test_write_close_read_back(tmp_path: Path) -> None:
    rec = recorder(tmp_path)
    for k in range(3):
        write_episode(rec, k)
    part = rec.path
    assert part is not None and part.name == "r1_actor0_b00t_0000.mcap.part"
    rec.close()
    final = tmp_path / "r1_actor0_b00t_0000.mcap"
    assert final.exists() and not part.exists() and rec.finished == [final]
    assert count(final) == {"/lesc/step": 3 * STEPS, "/lesc/episode": 3}
    with open(final, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "lesc"
        meta = list(reader.iter_metadata())
        summary = reader.get_summary()
    assert [m.name for m in meta] == ["lesc"]
    assert meta[0].metadata["boot"] == "b00t" and meta[0].metadata["env_id"] == "lesc/PointMaze-v0"
    assert summary is not None
    assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}
    for s in summary.schemas.values():
        schema = json.loads(s.data)
        assert schema["type"] == "object" and "$ref" not in s.data.decode()
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
    msgs = list(read_messages(final))
    assert msgs[0][0] == "/lesc/step" and msgs[0][1]["xy"] == [0.0, -0.0]
    assert msgs[0][1]["subgoal"] == {"x": 0.0, "y": 0.0}
    assert [t for _topic, _m, t in msgs] == sorted(t for _topic, _m, t in msgs)


def test_rotation_after_n_episodes(tmp_path: Path) -> None:
    rec = recorder(tmp_path, rotate_episodes=2)
    for k in range(4):
        write_episode(rec, k)
    assert rec.path is None  # rotated after the 4th episode; the next file opens on demand
    write_episode(rec, 4)
    write_episode(rec, 5, finish=False)
    rec.close()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"r1_actor0_b00t_{i:04d}.mcap" for i in range(3)]
    counts = [count(tmp_path / n) for n in names]
    assert [c["/lesc/episode"] for c in counts[:2]] == [2, 2]
    assert counts[2] == {"/lesc/step": 2 * STEPS, "/lesc/episode": 1}


def test_rotation_by_bytes(tmp_path: Path) -> None:
    rec = recorder(tmp_path, rotate_bytes=1)
    write_episode(rec, 0)
    write_episode(rec, 1)
    rec.close()
    assert len(rec.finished) == 2


CRASH = """
import os, sys
from pathlib import Path
from tests.test_recording import STEPS, recorder, write_episode
rec = recorder(Path(sys.argv[1]))
for k in range(3):
    write_episode(rec, k)
write_episode(rec, 3, finish=False)  # half an episode, still in the in-memory chunk
write_episode(rec, 4, steps=STEPS // 2, finish=False)
os._exit(0)  # no close(), no finish(): like a SIGKILL
"""


def test_kill_and_recover(tmp_path: Path) -> None:
    subprocess.run([sys.executable, "-c", CRASH, str(tmp_path)], cwd=ROOT, check=True, timeout=60)
    part = tmp_path / "r1_actor0_b00t_0000.mcap.part"
    assert part.exists() and part.stat().st_size > 0
    with pytest.raises(Exception), open(part, "rb") as f:  # noqa: B017 - any mcap error will do
        list(make_reader(f).iter_messages())
    streamed = list(read_messages(part))
    assert len(streamed) == 3 * (STEPS + 1)
    report = recover(part)
    assert report.kept == 3 * (STEPS + 1)
    assert report.lost_bytes == 0  # the lost steps never left the writer's memory
    assert report.out_path == tmp_path / "r1_actor0_b00t_0000.mcap"
    assert not part.exists() and part.with_name(part.name + ".orig").stat().st_size > 0  # input kept aside
    assert count(report.out_path) == {"/lesc/step": 3 * STEPS, "/lesc/episode": 3}
    with open(report.out_path, "rb") as f:
        meta = list(make_reader(f).iter_metadata())
    assert meta and meta[0].name == "lesc" and meta[0].metadata["role"] == "actor"


def test_recover_truncated_mid_chunk(tmp_path: Path) -> None:
    rec = recorder(tmp_path)
    part = rec.path
    assert part is not None
    for k in range(3):
        write_episode(rec, k)
    good = part.stat().st_size  # end of the 3rd episode's chunk and message indexes
    write_episode(rec, 3)
    data = part.read_bytes()
    assert len(data) > good + 100
    part.write_bytes(data[: good + 30])  # cut inside the 4th chunk
    report = recover(part)
    assert report.kept == 3 * (STEPS + 1)
    # A short read inside a record surfaces as struct.error, not EndOfFile: recover catches both.
    assert report.lost_bytes == 30 and report.error
    assert count(report.out_path)["/lesc/episode"] == 3


def test_recover_keeps_its_input_and_never_overwrites(tmp_path: Path) -> None:
    """issue 10: `lesc recover X.mcap` wrote X.mcap.mcap and deleted X.mcap."""
    rec = recorder(tmp_path)
    for k in range(3):
        write_episode(rec, k)
    rec.close()
    final = rec.finished[0]
    cut = final.with_name("cut.mcap")
    data = final.read_bytes()
    cut.write_bytes(data[: len(data) // 3])  # a .mcap cut short: no summary, no footer
    streamed = list(read_messages(cut))  # readers fall back to streaming what is complete
    assert 0 < len(streamed) < 3 * (STEPS + 1)
    report = recover(cut)
    assert report.out_path == tmp_path / "cut.recovered.mcap" and cut.read_bytes() == data[: len(data) // 3]
    assert report.kept == len(streamed)
    with pytest.raises(FileExistsError, match="already exists"):
        recover(cut)
    assert recover(final).kept == 3 * (STEPS + 1) and final.exists()


def test_summarise(tmp_path: Path) -> None:
    rec = recorder(tmp_path, rotate_episodes=2)
    for k in range(3):
        write_episode(rec, k)
    rec.close()
    other = McapRecorder(tmp_path / "a1", "r1", "actor", "1", "b2", {})
    write_episode(other, 0, actor="1")
    write_episode(other, 1, actor="1", finish=False)  # incomplete; stays a .part
    other.flush()
    s = summarise([tmp_path])
    assert s["files"] == 3
    assert s["episodes"] == 4 and s["successes"] == 3 and s["steps"] == 5 * STEPS
    assert s["per_actor"]["0"]["episodes"] == 3 and s["per_actor"]["0"]["successes"] == 2
    assert s["per_actor"]["1"]["episodes_with_steps"] == 2
    assert sum(s["sources"].values()) == 5 * STEPS
    other.close()


def _recorded(episode: str, actor: str, steps: int, kind: str = "train", final: bool = True):
    """A RecordedEpisode as ``load_episodes`` returns it: D = 6, A = 2, a decision every 10 steps."""
    from services.recording.replaytools import RecordedEpisode

    ep = RecordedEpisode(episode, actor, source=f"{actor}/{episode.split('-')[-2]}")
    for t in range(steps):
        ep.steps[t] = {"t": t, "kind": kind, "obs": [t, 0.0, 0.0, 0.0, 0.0, 1.0], "xy": [0.1 * t, 0.0],
                       "action": [0.5, -0.5], "reward": -1.0, "success": False, "hl_action": [t // 10, 1.0],
                       "hl_source": "policy", "goal": [0.0, 8.0], "weights_version": 3}
    ep.final = {"obs": [steps, 0.0, 0.0, 0.0, 0.0, 1.0], "xy": [0.1 * steps, 0.0]} if final else None
    return ep


def test_publish_recordings_streams_each_recorded_actor_as_its_own_replay_actor(monkeypatch, capsys) -> None:
    """``lesc replay --publish`` with a stand-in transport: one ``replay<k>`` per recorded (actor, boot) stream, its
    own episode count and batch seq, 100-step batches with s_T on the last; an incomplete episode is reported."""
    import uuid

    from lesc_core.wire import messages as wire
    from services.recording import replaytools
    from services.transport import zenoh_transport

    episodes = [_recorded("actor-0-b1-0", "actor-0", 150), _recorded("actor-1-b2-0", "actor-1", 50, "pretrain"),
                _recorded("actor-0-b1-1", "actor-0", 100), _recorded("actor-0-b1-2", "actor-0", 20, final=False)]
    sent: list[tuple[str, wire.BatchHeader, dict]] = []

    class Transport:
        def __init__(self, run: str, connect: str) -> None:
            assert (run, connect) == ("r1", "tcp/127.0.0.1:1")

        def has_subscribers(self, key: str) -> bool:
            return True

        def publish(self, key: str, payload: bytes) -> None:
            sent.append((key, *wire.decode_batch(payload, 6, 2)))

        def close(self, timeout: float, linger: float) -> None:
            sent.append(("closed", None, {}))

    monkeypatch.setattr(replaytools, "load_episodes", lambda files: (episodes, {"run": "r1", "env_id": "lesc/X"}))
    monkeypatch.setattr(zenoh_transport, "ZenohTransport", Transport)
    monkeypatch.setattr(uuid, "uuid4", lambda: uuid.UUID(int=0xB007 << 112))
    assert replaytools.publish_recordings([], "tcp/127.0.0.1:1", max_batches_per_s=0.0) == 4
    err = capsys.readouterr().err
    assert "skipped 1 incomplete episode(s): 1 × no final state s_T (/lesc/final) (actor-0-b1-2)" in err
    assert sent[-1][0] == "closed"
    got = [(key, h.actor, h.boot, h.seq, h.episode, h.kind, h.t0, h.n, h.final, h.weights_version, h.env_id)
           for key, h, _a in sent[:-1]]
    assert got == [
        ("transitions/replay0", "replay0", "b0070000", 0, "replay0-b0070000-0", "train", 0, 100, False, 3, "lesc/X"),
        ("transitions/replay0", "replay0", "b0070000", 1, "replay0-b0070000-0", "train", 100, 50, True, 3, "lesc/X"),
        ("transitions/replay1", "replay1", "b0070000", 0, "replay1-b0070000-0", "pretrain", 0, 50, True, 3, "lesc/X"),
        ("transitions/replay0", "replay0", "b0070000", 2, "replay0-b0070000-1", "train", 0, 100, True, 3, "lesc/X"),
    ]
    first, last = sent[0][2], sent[1][2]
    assert "final_obs" not in first and first["obs"][:, 0].tolist() == list(range(100))
    assert first["hl_t0"].tolist()[:11] == [0] * 10 + [10]
    assert last["final_obs"].tolist() == [[150.0, 0.0, 0.0, 0.0, 0.0, 1.0]] and last["obs"][0, 0] == 100.0


def test_lesc_replay_of_a_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "services.cli", "replay", str(tmp_path / "missing.mcap")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "no such file" in out.stdout + out.stderr
    assert "Traceback" not in out.stdout + out.stderr
