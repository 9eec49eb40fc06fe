"""Foxglove scenes in the MCAP recordings (issue 11): a real actor episode (real MuJoCo Point Maze, real
learner and planner in memory) is recorded, read back with the ``mcap`` reader, and every message on the new
channels is validated with ``jsonschema`` against the official Foxglove JSON schema its channel declares;
the wall cubes must be the layout grid's ``1`` cells, where MuJoCo has its wall boxes."""

from __future__ import annotations

import collections
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
import torch
from mcap.reader import make_reader

from lesc_core.config import resolve_config
from lesc_core.envs import ENV_SPECS, make_env
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.roles.planner import Planner
from lesc_core.wire.transport import InMemoryTransport
from services.recording.foxglove_scene import (
    MAZE_TOPIC,
    PLANNER_TOPIC,
    SCHEMA_DIR,
    SUBGOAL_TOPIC,
    TF_TOPIC,
    SceneBuilder,
    load_schema,
)
from services.recording.observer import McapObserver
from services.recording.recorder import summarise
from services.recording.replaytools import episode_batches, load_episodes
from tests.test_roles import make_cfg

EPISODES, ROTATE = 4, 2  # 2 pretrain + 2 train episodes, 2 per file


@dataclass
class Recording:
    files: list[Path]
    messages: list[tuple[Path, str, str, dict[str, Any], int]] = field(default_factory=list)
    """(file, topic, schema name, decoded message, log time) in log-time order per file."""
    schemas: dict[str, tuple[str, str, dict[str, Any]]] = field(default_factory=dict)
    """topic -> (schema name, schema encoding, schema) as declared by the channel."""
    encodings: dict[str, str] = field(default_factory=dict)

    def on(self, topic: str) -> list[dict[str, Any]]:
        return [m for _f, t, _s, m, _lt in self.messages if t == topic]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Recording:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        tmp = tmp_path_factory.mktemp("fox")
        cfg = make_cfg()
        tx = InMemoryTransport()
        learner = Learner(cfg, tx, serial=True)
        planner = Planner(cfg, tx)
        planner.serve()
        observer = McapObserver(tmp, cfg, "actor", "0", "b00t", candidates=True)
        observer.rec.rotate_episodes = ROTATE
        actor = Actor(cfg, tx, "actor-0", 0, boot="b00t", observer=observer)
        learner.publish_status()
        kinds = []
        for _ in range(EPISODES):
            kinds.append(actor.run_episode().kind)
            learner.pump()
        observer.close()
        actor.close()
    finally:
        torch.set_num_threads(n)
    assert kinds == ["pretrain", "pretrain", "train", "train"]
    rec = Recording(sorted((tmp / "recordings").rglob("*.mcap")))
    for path in rec.files:
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                assert schema is not None
                rec.schemas.setdefault(channel.topic, (schema.name, schema.encoding, json.loads(schema.data)))
                rec.encodings[channel.topic] = channel.message_encoding
                rec.messages.append((path, channel.topic, schema.name, json.loads(message.data), message.log_time))
    return rec


FOX_TOPICS = {MAZE_TOPIC: "foxglove.SceneUpdate", TF_TOPIC: "foxglove.FrameTransform",
              SUBGOAL_TOPIC: "foxglove.SceneUpdate", PLANNER_TOPIC: "foxglove.SceneUpdate"}


def test_every_foxglove_message_validates_against_its_declared_schema(recording: Recording) -> None:
    assert len(recording.files) == EPISODES // ROTATE
    counts: collections.Counter[str] = collections.Counter()
    validators: dict[str, Any] = {}
    for topic, name in FOX_TOPICS.items():
        got_name, encoding, schema = recording.schemas[topic]
        assert (got_name, encoding, recording.encodings[topic]) == (name, "jsonschema", "json")
        # the declared schema is the vendored official file, unchanged
        assert schema == json.loads((SCHEMA_DIR / f"{name.split('.')[1]}.json").read_text())
        cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
        cls.check_schema(schema)
        validators[topic] = cls(schema)
    for _f, topic, name, msg, _t in recording.messages:
        if topic.startswith("/foxglove/"):
            validators[topic].validate(msg)  # raises jsonschema.ValidationError
            counts[name] += 1
    by_topic = collections.Counter(t for _f, t, _s, _m, _lt in recording.messages)
    steps = recording.on("/lesc/step")
    decisions = [s for s in steps if s["kind"] == "train" and s["t"] % 20 == 0]
    no_decision_starts = [s for s in steps if s["t"] == 0 and s["kind"] != "train"]
    assert by_topic[MAZE_TOPIC] == len(recording.files)  # once per file
    assert by_topic[TF_TOPIC] == len(steps) + EPISODES  # every step and every s_T
    assert by_topic[SUBGOAL_TOPIC] == by_topic[PLANNER_TOPIC] == len(decisions) + len(no_decision_starts)
    assert sum(counts.values()) == sum(by_topic[t] for t in FOX_TOPICS)
    print(f"\nvalidated: {dict(counts)}; by topic: { {t: by_topic[t] for t in FOX_TOPICS} }")
    # the validator is not vacuous: a scene entity without one of its required lists is refused
    entity = json.loads(json.dumps(recording.on(MAZE_TOPIC)[0]["entities"][0]))
    del entity["cubes"]
    with pytest.raises(jsonschema.ValidationError):
        validators[MAZE_TOPIC].validate({"deletions": [], "entities": [entity]})


def test_maze_scene_comes_first_in_every_file(recording: Recording) -> None:
    for path in recording.files:
        msgs = [(t, lt) for f, t, _s, _m, lt in recording.messages if f == path]
        assert msgs[0][0] == MAZE_TOPIC and [t for t, _ in msgs].count(MAZE_TOPIC) == 1
        assert msgs[0][1] <= min(lt for _t, lt in msgs)


def _grid_walls(env_id: str) -> tuple[set[tuple[float, float, float]], float]:
    """Wall cell centres (x, y, s/4) straight from the printed layout: x = (j − j_r)·s, y = (i − i_r)·s."""
    spec = ENV_SPECS[env_id]
    rows = [r.split() for r in spec.grid]
    i_r, j_r = next((i, row.index("r")) for i, row in enumerate(rows) if "r" in row)
    s = spec.cell_size
    return {((j - j_r) * s, (i - i_r) * s, s / 4) for i, row in enumerate(rows) for j, tok in enumerate(row)
            if tok == "1"}, s


def _cubes(update: dict[str, Any], ident: str) -> list[dict[str, Any]]:
    return next(e for e in update["entities"] if e["id"] == ident)["cubes"]


def test_recorded_wall_boxes_match_the_layout_grid(recording: Recording) -> None:
    expected, s = _grid_walls("lesc/PointMaze-v0")
    for update in recording.on(MAZE_TOPIC):
        cubes = _cubes(update, "walls")
        assert len(cubes) == len(expected) == 18  # the U maze: a 16-cell ring and a 2-cell bar
        got = {(c["pose"]["position"]["x"], c["pose"]["position"]["y"], c["pose"]["position"]["z"]) for c in cubes}
        assert got == expected
        assert all(c["size"] == {"x": s, "y": s, "z": s / 2} for c in cubes)
        goal = next(e for e in update["entities"] if e["id"] == "goal")
        assert goal["cylinders"][0]["size"]["x"] == 2 * 1.5 and goal["spheres"][0]["pose"]["position"]["y"] == 8.0


@pytest.mark.parametrize("env_id", list(ENV_SPECS))
def test_wall_boxes_match_the_grid_and_mujoco_for_every_maze(env_id: str) -> None:
    scene = SceneBuilder.for_config(resolve_config({}, [], env=env_id, seed=0))
    (topic, update), = scene.static(1_000)
    assert topic == MAZE_TOPIC
    jsonschema.Draft202012Validator(load_schema("SceneUpdate")).validate(update)
    expected, s = _grid_walls(env_id)
    cubes = _cubes(update, "walls")
    assert len(cubes) == len(expected)
    assert {(c["pose"]["position"]["x"], c["pose"]["position"]["y"], c["pose"]["position"]["z"]) for c in cubes} \
        == expected
    env = make_env(env_id)
    model = env.unwrapped.model
    walls = [model.geom(g) for g in range(model.ngeom) if model.geom(g).name.startswith("wall_")]
    assert len(walls) == len(cubes)
    mj = sorted((tuple(np.round(w.pos, 6)), tuple(np.round(2 * w.size, 6))) for w in walls)
    fox = sorted((tuple(round(c["pose"]["position"][k], 6) for k in "xyz"), tuple(round(c["size"][k], 6)
                                                                                  for k in "xyz")) for c in cubes)
    assert mj == fox  # same centres, full sizes (MuJoCo's are half-extents)
    blocks = [e for e in update["entities"] if e["id"] == "blocks"]
    assert len(blocks[0]["cubes"] if blocks else []) == sum(r.split().count("B") for r in ENV_SPECS[env_id].grid)
    env.close()


def test_wall_boxes_match_gymnasium_robotics_for_an_adapted_maze() -> None:
    """``--env PointMaze_UMaze-v3`` (the adapter): the scene draws gymnasium-robotics' own maze: one cube per
    MuJoCo wall box of the real env (``block_<i>_<j>``), same centres and full sizes (its walls are 0.4·s
    tall, not our s/2), in its frame (map centred on the origin); the goal is the adapter's."""
    pytest.importorskip("gymnasium_robotics")
    from lesc_core.envs import env_spec

    env_id = "PointMaze_UMaze-v3"
    spec = env_spec(env_id)
    scene = SceneBuilder.for_config(resolve_config({}, [], env=env_id, seed=0))
    assert scene.maze is not None and scene.robot == "point"
    (topic, update), = scene.static(1_000)
    assert topic == MAZE_TOPIC
    validator = jsonschema.Draft202012Validator(load_schema("SceneUpdate"))
    validator.validate(update)
    cubes = _cubes(update, "walls")
    env = make_env(env_id)
    try:
        model = env.unwrapped.model
        raw = env.unwrapped.inner  # gymnasium-robotics' PointMazeEnv behind the adapter
        walls = [model.geom(g) for g in range(model.ngeom) if model.geom(g).name.startswith("block_")]
        assert len(walls) == len(cubes) == sum(row.count("1") for row in spec.maze_rows) == 18
        mj = sorted((tuple(np.round(w.pos, 6)), tuple(np.round(2 * w.size, 6))) for w in walls)
        fox = sorted((tuple(round(c["pose"]["position"][k], 6) for k in "xyz"),
                      tuple(round(c["size"][k], 6) for k in "xyz")) for c in cubes)
        assert mj == fox  # same centres and full sizes (MuJoCo's are half-extents)
        s, height = raw.maze.maze_size_scaling, raw.maze.maze_height
        assert all(size == (s, s, round(height * s, 6)) for _pos, size in fox) and height == 0.4
        goal = next(e for e in update["entities"] if e["id"] == "goal")
        gpos = goal["spheres"][0]["pose"]["position"]
        assert (gpos["x"], gpos["y"]) == pytest.approx(spec.goal)
        assert goal["cylinders"][0]["size"]["x"] == pytest.approx(2 * spec.success_radius)
        floor = _cubes(update, "floor")[0]
        assert (floor["size"]["x"], floor["size"]["y"]) == (len(spec.maze_rows[0]) * s, len(spec.maze_rows) * s)
        assert (floor["pose"]["position"]["x"], floor["pose"]["position"]["y"]) == (0.0, 0.0)
        # the per-step messages of this env validate too (its 4-D obs carries no heading: identity rotation)
        obs, info = env.reset(seed=0)
        ft = jsonschema.Draft202012Validator(load_schema("FrameTransform"))
        for t in range(3):
            record = {"t": t, "kind": "pretrain", "hl_source": "none", "episode": "e-0",
                      "xy": info["xy"].tolist(), "obs": obs["observation"].tolist()}
            for topic, msg in scene.on_step(record, 2_000 + t):
                (ft if topic == TF_TOPIC else validator).validate(msg)
                if topic == TF_TOPIC:
                    assert msg["translation"]["x"] == pytest.approx(float(info["xy"][0]))
                    assert msg["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
            obs, _r, _te, _tr, info = env.step(env.action_space.sample())
        for _topic, msg in scene.on_final(info["xy"].tolist(), obs["observation"].tolist(), 3_000):
            ft.validate(msg)
    finally:
        env.close()


def test_robot_transform_follows_the_recorded_steps(recording: Recording) -> None:
    steps = recording.on("/lesc/step")
    tfs = recording.on(TF_TOPIC)
    finals = recording.on("/lesc/final")
    per_episode = 50 + 1
    assert len(tfs) == len(steps) + len(finals)
    for k in range(EPISODES):
        ep_tfs = tfs[k * per_episode : (k + 1) * per_episode]
        ep_states = steps[k * 50 : (k + 1) * 50] + [finals[k]]
        for tf, st in zip(ep_tfs, ep_states, strict=True):
            assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "robot")
            assert tf["translation"]["x"] == pytest.approx(st["xy"][0]) and tf["translation"]["y"] == pytest.approx(
                st["xy"][1])
            yaw = 2 * math.atan2(tf["rotation"]["z"], tf["rotation"]["w"])  # the Point's heading, qpos[2]
            assert math.cos(yaw) == pytest.approx(math.cos(st["obs"][2]), abs=1e-6)
            assert math.sin(yaw) == pytest.approx(math.sin(st["obs"][2]), abs=1e-6)


def test_subgoals_landmarks_and_candidates_at_exploratory_decisions(recording: Recording) -> None:
    decisions = recording.on("/lesc/planner")
    subgoals, planners = recording.on(SUBGOAL_TOPIC), recording.on(PLANNER_TOPIC)
    explore = [u for u in subgoals if u["entities"] and u["entities"][0]["frame_id"] == "world"]
    ok = [d for d in decisions if (d["reply"] or {}).get("status") == "ok"]
    assert ok and len(explore) == len(ok)
    chosen = [(d["reply"]["chosen"]["x"], d["reply"]["chosen"]["y"]) for d in ok]
    drawn = [(u["entities"][0]["spheres"][0]["pose"]["position"]["x"],
              u["entities"][0]["spheres"][0]["pose"]["position"]["y"]) for u in explore]
    np.testing.assert_allclose(drawn, chosen)
    with_landmark = [u for u in planners if any(e["id"] == "landmark" for e in u["entities"])]
    assert len(with_landmark) == len(ok)
    for update, d in zip(with_landmark, ok, strict=True):
        ents = {e["id"]: e for e in update["entities"]}
        assert len(ents["candidates"]["spheres"]) == d["reply"]["n_candidates"] == len(d["reply"]["candidates"]["xy"])
        lm = ents["landmark"]["spheres"][0]["pose"]["position"]
        nodes = [n["xy"] for n in d["reply"]["path"]] or [d["request"]["goal"]]
        assert any(lm["x"] == pytest.approx(x) and lm["y"] == pytest.approx(y) for x, y in nodes)
    # other decisions (random, policy, fallback) have no world position: a label, and the planner scene cleared
    others = [u for u in subgoals if u["entities"] and u["entities"][0]["frame_id"] == "robot"]
    cleared = [u for u in planners if not u["entities"]]
    assert len(others) + len(explore) == sum(1 for u in subgoals if u["entities"])
    assert len(cleared) == len(planners) - len(with_landmark)


def test_replay_skips_the_scene_channels(recording: Recording) -> None:
    """``lesc replay`` (summary, --plot, --publish) reads the same episodes as before the new channels."""
    episodes, meta = load_episodes(recording.files)
    assert len(episodes) == EPISODES and meta["env_id"] == "lesc/PointMaze-v0"
    for ep in episodes:
        assert ep.missing() == ""
        batches = episode_batches(ep)
        assert sum(len(b["obs"]) for b in batches) == 50 and "final_obs" in batches[-1]
    s = summarise(recording.files)
    assert s["episodes"] == EPISODES and s["steps"] == EPISODES * 50


def test_ant_pose_is_the_torso_z_and_quaternion() -> None:
    """The Ant's transform carries qpos[2] (torso z) and qpos[3:7] (w, x, y, z) as Foxglove's (x, y, z, w)."""
    from services.recording.foxglove_scene import frame_transform

    env = make_env("lesc/AntMaze-v0")
    obs, info = env.reset(seed=0)
    for _ in range(5):
        obs, _r, _te, _tr, info = env.step(env.action_space.sample())
    qpos = env.unwrapped.data.qpos
    tf = frame_transform(info["xy"].tolist(), obs["observation"].tolist(), "ant", 5)
    jsonschema.Draft202012Validator(load_schema("FrameTransform")).validate(tf)
    assert [tf["translation"][k] for k in "xyz"] == pytest.approx(qpos[0:3].tolist())
    w, x, y, z = (qpos[3:7] / np.linalg.norm(qpos[3:7])).tolist()
    assert [tf["rotation"][k] for k in "xyzw"] == pytest.approx([x, y, z, w])
    env.close()


def test_live_stream_over_the_foxglove_websocket(tmp_path: Path) -> None:
    """``lesc actor --foxglove-port``: the same channels through the SDK's WebSocket server, read on loopback
    by a plain WebSocket client (protocol ``foxglove.sdk.v1``) and validated against the advertised schemas."""
    import struct
    import threading
    import time

    from websockets.sync.client import connect

    from services.recording.foxglove_live import FoxgloveLive, TeeObserver

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    cfg = make_cfg()
    live = FoxgloveLive(cfg, 0, candidates=True)
    advertised: dict[int, dict[str, Any]] = {}
    received: list[tuple[int, int, bytes]] = []
    subscribed = threading.Event()

    def client() -> None:
        with connect(f"ws://127.0.0.1:{live.port}", subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
            while True:
                try:
                    frame = ws.recv(timeout=5)
                except Exception:  # noqa: BLE001 - timeout or the server closing: done
                    return
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "advertise":
                        for ch in msg["channels"]:
                            advertised[ch["id"]] = ch
                        if len(advertised) == 4 and not subscribed.is_set():
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": cid, "channelId": cid} for cid in advertised]}))
                            subscribed.set()
                elif frame[0] == 0x01:  # message data: opcode, u32 subscription id, u64 log time, payload
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    received.append((sub, log_time, frame[13:]))

    reader = threading.Thread(target=client, daemon=True)
    reader.start()
    try:
        assert subscribed.wait(10)
        deadline = time.monotonic() + 10
        while not all(ch.has_sinks() for ch in live.channels.values()) and time.monotonic() < deadline:
            time.sleep(0.02)
        tx = InMemoryTransport()
        learner = Learner(cfg, tx, serial=True)
        Planner(cfg, tx).serve()
        recorder = McapObserver(tmp_path, cfg, "actor", "0", "b00t")
        actor = Actor(cfg, tx, "actor-0", 0, boot="b00t", observer=TeeObserver(recorder, live))
        learner.publish_status()
        start = live.logged
        for _ in range(3):  # 2 pretrain, 1 train
            actor.run_episode()
            learner.pump()
        recorder.close()
        actor.close()
        expected = live.logged - start
        deadline = time.monotonic() + 10
        while len(received) < expected and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        live.close()
        torch.set_num_threads(n)
        reader.join(10)
    assert expected > 3 * 50 and len(received) == expected
    counts: collections.Counter[str] = collections.Counter()
    for sub, _t, payload in received:
        ch = advertised[sub]
        assert (ch["encoding"], ch["schemaEncoding"]) == ("json", "jsonschema")
        schema = json.loads(ch["schema"])
        assert schema == load_schema(ch["schemaName"].split(".")[1])
        jsonschema.Draft202012Validator(schema).validate(json.loads(payload))
        counts[ch["schemaName"]] += 1
    by_topic = collections.Counter(advertised[sub]["topic"] for sub, _t, _p in received)
    assert by_topic[TF_TOPIC] == 3 * 51 and by_topic[MAZE_TOPIC] >= 3  # every episode start re-sends the maze
    print(f"\nlive validated: {dict(counts)}; by topic: {dict(by_topic)}")
    assert live.want_candidates and actor.observer.want_candidates


def test_actor_cli_has_the_foxglove_port_option() -> None:
    from typer.testing import CliRunner

    from services.cli import app

    out = CliRunner().invoke(app, ["actor", "--help"], env={"COLUMNS": "200"})
    assert out.exit_code == 0 and "--foxglove-port" in out.output
