"""Wire formats (docs/algorithm.md §5.4, §5.6): every message round-trips, every malformed payload raises
WireError, batches stay under the message cap, and safetensors headers are readable by tools
that know nothing of lesc."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import safetensors.numpy
from pydantic import BaseModel
from safetensors import safe_open

from lesc_core.wire import messages as wire

D, A = 6, 2


def batch_header(n: int = 10, final: bool = False, **kw: Any) -> wire.BatchHeader:
    base = dict(run="r", actor="actor-0", boot="b00t", seq=3, episode="actor-0-b00t-0", kind="train", t0=40, n=n,
                final=final, weights_version=5, phi_version=2, env_id="lesc/PointMaze-v0", sent_ns=123_456_789)
    base.update(kw)
    return wire.BatchHeader(**base)


def batch_arrays(n: int = 10, d: int = D, a: int = A, final: bool = False, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out = {
        "obs": rng.normal(size=(n, d)).astype(np.float32), "xy": rng.normal(size=(n, 2)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, a)).astype(np.float32), "reward": -np.ones(n, np.float32),
        "success": (rng.random(n) < 0.3).astype(np.uint8), "hl_action": rng.uniform(-20, 20, (n, 2)).astype(np.float32),
        "hl_t0": (np.arange(n) // 20 * 20).astype(np.int32), "hl_source": rng.integers(0, 5, n).astype(np.uint8),
        "goal": np.array([1.5, -2.5], np.float32),
    }
    if final:
        out["final_obs"] = rng.normal(size=(1, d)).astype(np.float32)
        out["final_xy"] = rng.normal(size=(1, 2)).astype(np.float32)
    return out


def weights_blob(bundle: str = "actor", version: int = 4) -> tuple[wire.WeightsHeader, dict[str, np.ndarray], bytes]:
    header = wire.WeightsHeader(run="r", bundle=bundle, version=version, phi_version=2, rnd_version=7, v_version=8,
                                env_steps=12_345, updates=999, created_ns=1, config_hash="0123456789ab",
                                obs_dim=D, act_dim=A)
    rng = np.random.default_rng(1)
    tensors = {"phi.0.weight": rng.normal(size=(100, D)).astype(np.float32),
               "phi.0.bias": rng.normal(size=100).astype(np.float32),
               "lo_actor.net.0.weight": rng.normal(size=(64, D + 4)).astype(np.float32)}
    return header, tensors, wire.encode_weights(header, tensors)


def pool_blob(T: int = 50) -> bytes:
    rng = np.random.default_rng(2)
    header = wire.PoolHeader(run="r", episode="actor-0-b00t-3", kind="pretrain", insert_seq=3)
    return wire.encode_arrays({"obs": rng.normal(size=(T + 1, D)).astype(np.float32),
                               "xy": rng.normal(size=(T + 1, 2)).astype(np.float32)}, header)


def json_messages() -> list[BaseModel]:
    return [
        wire.EpisodeSummary(run="r", actor="actor-0", episode="e-1", kind="train", length=500, ret=-412.5,
                            success=True, first_success_t=88, final_dist=0.4,
                            sources={"explore": 3, "policy": 20, "fallback": 2}, fallbacks={"no_reply": 2},
                            planner_ms_p50=1.5, planner_ms_p99=9.0, env_steps_per_s=850.0, weights_version=4,
                            alpha_mean=0.25, landmark_reachable=0.5),
        wire.EpisodeSummary(run="r", actor="actor-1", episode="e-2", kind="pretrain", length=500, ret=-500.0,
                            success=False, final_dist=12.0),
        wire.EvalResult(run="r", evaluator="evaluator-0", env_steps=25_000, weights_version=9, episodes=2,
                        success_rate=0.5, steps=[120, 500], final_dist=[0.3, 9.5]),
        wire.SelectRequest(request_id="q-1", actor="actor-0", episode="e-1", t=40, obs=[0.1] * D, xy=[1.0, 2.0],
                           goal=[0.0, 16.0], phi_version=2, want_candidates=True),
        wire.SelectReply(request_id="q-1", status="ok", path_found=True, l_sel=[1.0, 2.0], alpha=0.3, v_sel=-12.0,
                         path=[{"kind": "landmark", "phi": [1.0, 2.0], "xy": [3.0, 4.0], "v_from_s": -5.0}],
                         subgoal=[4.0, 5.0], action=[3.0, -1.0],
                         chosen={"P": -3.0, "N": 2.0, "P_norm": 0.4, "N_norm": 1.0, "score": 0.7},
                         n_candidates=900, n_landmarks=20, versions={"phi": 2, "v": 8, "rnd": 7, "pool_episodes": 40},
                         timings_ms={"fps": 1.0, "total": 4.0}, candidates={"phi": [[1.0, 2.0]], "P": [0.1]}),
        wire.SelectReply(request_id="q-2", status="warming", versions={"bundle": -1}),
        wire.SelectReply(request_id="", status="error", message="bad SelectRequest"),
        wire.LearnerStatus(run="r", phase="train", env_steps=1000, env_steps_pretrain=500, env_steps_received=1100,
                           env_steps_allowed=6000, episodes_train=3, p=0.73, p_mode="adaptive",
                           updates={"low": 200}, versions={"actor": 3}, buffer_transitions=1000,
                           counters={"seq_gaps": 1}, stop=False),
        wire.Control(cmd="stop", reason="budget"),
        wire.ActorStatus(run="r", actor="actor-0", boot="b", env_steps=10, episodes=1, env_steps_per_s=100.0,
                         weights_version=2, version_lag=1, fallbacks={"warming": 3}),
    ]


# --------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("final", [False, True])
def test_batch_round_trip(final: bool) -> None:
    header, arrays = batch_header(final=final), batch_arrays(final=final)
    buf = wire.encode_batch(header, arrays)
    assert isinstance(buf, bytes) and len(buf) <= wire.MAX_BATCH_BYTES
    got_h, got = wire.decode_batch(buf, D, A)
    assert got_h == header
    assert got_h.model_dump()["schema"] == "TransitionBatch/1"
    assert set(got) == set(arrays)
    for k, v in arrays.items():
        np.testing.assert_array_equal(got[k], v.reshape(got[k].shape))
        assert got[k].dtype == {"success": np.uint8, "hl_source": np.uint8, "hl_t0": np.int32}.get(k, np.float32)


def test_batch_metadata_is_strings() -> None:
    meta = wire.read_metadata(wire.encode_batch(batch_header(final=True), batch_arrays(final=True)))
    assert all(isinstance(v, str) for v in meta.values())
    assert meta["schema"] == "TransitionBatch/1" and meta["actor"] == "actor-0" and meta["seq"] == "3"
    assert meta["episode"] == "actor-0-b00t-0" and meta["kind"] == "train" and meta["t0"] == "40"
    assert meta["final"] == "true"


def test_weights_round_trip() -> None:
    header, tensors, buf = weights_blob()
    got_h, got = wire.decode_weights(buf)
    assert got_h == header
    assert set(got) == set(tensors)
    for k, v in tensors.items():
        np.testing.assert_array_equal(got[k], v)


def test_pool_round_trip() -> None:
    header, arrays = wire.decode_pool(pool_blob(T=50), D)
    assert header.episode == "actor-0-b00t-3" and header.kind == "pretrain" and header.insert_seq == 3
    assert arrays["obs"].shape == (51, D) and arrays["xy"].shape == (51, 2)


@pytest.mark.parametrize("msg", json_messages(), ids=lambda m: f"{type(m).__name__}")
def test_json_round_trip(msg: BaseModel) -> None:
    buf = wire.encode_json(msg)
    doc = json.loads(buf)  # plain JSON
    assert doc["schema"] == f"{type(msg).__name__}/1"
    assert wire.decode_json(buf, type(msg)) == msg


def test_episode_summary_has_spec_content() -> None:
    fields = set(wire.EpisodeSummary.model_fields)
    assert {"episode", "kind", "length", "ret", "success", "first_success_t", "final_dist", "sources", "fallbacks",
            "planner_ms_p50", "planner_ms_p99", "env_steps_per_s", "weights_version"} <= fields
    assert {"request_id", "actor", "episode", "t", "obs", "xy", "goal", "phi_version",
            "want_candidates"} <= set(wire.SelectRequest.model_fields)


# --------------------------------------------------------------------------- size cap
def test_images_batch_fits_the_cap() -> None:
    """AntMazeImages: D = 104, A = 8, a full final batch of 100 steps."""
    buf = wire.encode_batch(batch_header(n=100, final=True, env_id="lesc/AntMazeImages-v0"),
                            batch_arrays(n=100, d=104, a=8, final=True))
    assert len(buf) <= 65_000
    h, arrays = wire.decode_batch(buf, 104, 8)
    assert h.n == 100 and arrays["obs"].shape == (100, 104)


def test_oversized_batch_is_refused() -> None:
    header, arrays = batch_header(n=100), batch_arrays(n=100, d=200)
    with pytest.raises(wire.WireError, match="exceeds"):
        wire.encode_batch(header, arrays)
    big = wire.encode_arrays({k: np.asarray(v) for k, v in arrays.items()}, header)  # bypass the encoder check
    assert len(big) > 65_000
    with pytest.raises(wire.WireError, match="oversized"):
        wire.decode_batch(big, 200, A)
    with pytest.raises(wire.WireError):
        wire.decode_batch(b"\0" * 70_000, D, A)


def test_batch_header_limits() -> None:
    with pytest.raises(ValueError):
        batch_header(n=101)
    with pytest.raises(ValueError):
        batch_header(seq=-1)


# --------------------------------------------------------------------------- malformed payloads
def _good_batch(final: bool = True) -> bytes:
    return wire.encode_batch(batch_header(final=final), batch_arrays(final=final))


@pytest.mark.parametrize("cut", [0, 3, 7, 8, 20, "half", -1, -40])
def test_truncated_batch(cut: int | str) -> None:
    buf = _good_batch()
    part = buf[: len(buf) // 2] if cut == "half" else buf[:cut]
    with pytest.raises(wire.WireError):
        wire.decode_batch(part, D, A)


@pytest.mark.parametrize(
    "payload",
    [b"", b"garbage", b"\xff" * 64, struct.pack("<Q", 2**40) + b"{}", struct.pack("<Q", 4) + b"[1,2]",
     struct.pack("<Q", 5) + b"\xff\xfe\xfd\xfc\xfb", struct.pack("<Q", 2) + b"{}",
     struct.pack("<Q", 27) + b'{"__metadata__": "nope"}   '],
    ids=["empty", "ascii", "ff", "huge-header", "list-header", "not-utf8", "no-metadata", "bad-metadata"],
)
def test_garbage_bytes(payload: bytes) -> None:
    for decode in (lambda b: wire.decode_batch(b, D, A), wire.decode_weights, lambda b: wire.decode_pool(b, D)):
        with pytest.raises(wire.WireError):
            decode(payload)


def test_wrong_schema_bulk() -> None:
    _h, _t, weights = weights_blob()
    batch, pool = _good_batch(), pool_blob()
    with pytest.raises(wire.WireError, match="BatchHeader"):
        wire.decode_batch(weights, D, A)  # a WeightsBundle is not a batch
    with pytest.raises(wire.WireError, match="BatchHeader"):
        wire.decode_batch(pool, D, A)
    with pytest.raises(wire.WireError, match="WeightsHeader"):
        wire.decode_weights(batch)
    with pytest.raises(wire.WireError, match="WeightsHeader"):
        wire.decode_weights(pool)
    with pytest.raises(wire.WireError, match="PoolHeader"):
        wire.decode_pool(weights, D)
    # same fields, another schema version
    meta = wire.read_metadata(batch)
    arrays = safetensors.numpy.load(batch)
    for key, value in [("schema", "TransitionBatch/2"), ("kind", "eval"), ("seq", "-1"), ("n", "0"),
                       ("final", "maybe"), ("extra", "1")]:
        bad = safetensors.numpy.save(arrays, metadata={**meta, key: value})
        with pytest.raises(wire.WireError):
            wire.decode_batch(bad, D, A)
    missing = {k: v for k, v in meta.items() if k != "episode"}
    with pytest.raises(wire.WireError, match="episode"):
        wire.decode_batch(safetensors.numpy.save(arrays, metadata=missing), D, A)


def _with(arrays: dict[str, np.ndarray], **changes: np.ndarray | None) -> dict[str, np.ndarray]:
    out = dict(arrays)
    for k, v in changes.items():
        if v is None:
            out.pop(k)
        else:
            out[k] = v
    return out


def _raw_batch(header: wire.BatchHeader, arrays: dict[str, np.ndarray]) -> bytes:
    """Encode without the encoder's coercions, as a foreign or buggy sender might."""
    return wire.encode_arrays(arrays, header)


@pytest.mark.parametrize(
    "change",
    [
        {"obs": np.zeros((10, D + 1), np.float32)},
        {"obs": np.zeros((9, D), np.float32)},  # n says 10
        {"obs": np.zeros((10 * D,), np.float32)},
        {"action": np.zeros((10, A + 1), np.float32)},
        {"xy": np.zeros((10, 3), np.float32)},
        {"reward": np.zeros((10, 1), np.float32)},
        {"success": np.zeros(11, np.uint8)},
        {"hl_action": np.zeros((10,), np.float32)},
        {"hl_t0": np.zeros(9, np.int32)},
        {"goal": np.zeros(3, np.float32)},
        {"obs": None},
        {"hl_source": None},
        {"final_obs": None},
        {"final_xy": None},
        {"final_obs": np.zeros((1, D + 2), np.float32)},
        {"final_xy": np.zeros((2,), np.float32)},
    ],
    ids=lambda c: "-".join(f"{k}={'missing' if v is None else v.shape}" for k, v in c.items()),
)
def test_wrong_shape(change: dict[str, np.ndarray | None]) -> None:
    buf = _raw_batch(batch_header(final=True), _with(batch_arrays(final=True), **change))
    with pytest.raises(wire.WireError):
        wire.decode_batch(buf, D, A)


def test_wrong_dims_for_the_receiver() -> None:
    buf = _good_batch()
    with pytest.raises(wire.WireError, match="obs"):
        wire.decode_batch(buf, D + 1, A)  # a batch from another env
    with pytest.raises(wire.WireError, match="action"):
        wire.decode_batch(buf, D, A + 6)


@pytest.mark.parametrize("field", ["obs", "xy", "action", "reward", "hl_action", "goal", "final_obs", "final_xy"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_batch(field: str, value: float) -> None:
    arrays = batch_arrays(final=True)
    arrays[field] = arrays[field].copy()
    arrays[field].reshape(-1)[0] = value
    buf = wire.encode_batch(batch_header(final=True), arrays)
    with pytest.raises(wire.WireError, match="non-finite"):
        wire.decode_batch(buf, D, A)


def _summary_doc() -> dict[str, Any]:
    return json.loads(wire.encode_json(json_messages()[0]))


@pytest.mark.parametrize("missing", ["run", "actor", "episode", "kind", "length", "ret", "success", "final_dist"])
def test_episode_summary_missing_field(missing: str) -> None:
    doc = _summary_doc()
    del doc[missing]
    with pytest.raises(wire.WireError, match=missing):
        wire.decode_json(json.dumps(doc).encode(), wire.EpisodeSummary)


@pytest.mark.parametrize(
    ("model", "payload"),
    [
        (wire.EpisodeSummary, b""),
        (wire.EpisodeSummary, b"not json"),
        (wire.EpisodeSummary, b"\xff\xfe\x00"),
        (wire.EpisodeSummary, b"[1, 2]"),
        (wire.EpisodeSummary, b"null"),
        (wire.EpisodeSummary, lambda: wire.encode_json(json_messages()[0])[:-5]),  # truncated
        (wire.EpisodeSummary, lambda: json.dumps({**_summary_doc(), "schema": "EpisodeSummary/2"}).encode()),
        (wire.EpisodeSummary, lambda: json.dumps({**_summary_doc(), "kind": "eval"}).encode()),
        (wire.EpisodeSummary, lambda: json.dumps({**_summary_doc(), "length": "long"}).encode()),
        (wire.EpisodeSummary, lambda: json.dumps({**_summary_doc(), "surprise": 1}).encode()),
        (wire.EvalResult, lambda: wire.encode_json(json_messages()[0])),  # an EpisodeSummary is not an EvalResult
        (wire.EpisodeSummary, lambda: wire.encode_json(json_messages()[2])),
        (wire.SelectRequest, lambda: wire.encode_json(json_messages()[4])),
        (wire.SelectReply, lambda: json.dumps({"schema": "SelectReply/1", "request_id": "x",
                                               "status": "maybe"}).encode()),
        (wire.SelectRequest, lambda: json.dumps({**json.loads(wire.encode_json(json_messages()[3])),
                                                 "xy": [1.0, 2.0, 3.0]}).encode()),
        (wire.LearnerStatus, lambda: json.dumps({**json.loads(wire.encode_json(json_messages()[7])),
                                                 "phase": "sleeping"}).encode()),
        (wire.Control, b'{"schema": "Control/1", "cmd": "explode"}'),
        (wire.EvalResult, lambda: json.dumps({**json.loads(wire.encode_json(json_messages()[2])),
                                              "steps": [], "final_dist": []}).encode()),  # mean of nothing
        (wire.EvalResult, lambda: json.dumps({**json.loads(wire.encode_json(json_messages()[2])),
                                              "success_rate": 1.5}).encode()),
        (wire.EpisodeSummary, lambda: _good_batch()),  # safetensors bytes on a JSON key
    ],
)
def test_malformed_json(model: type[BaseModel], payload: bytes | Any) -> None:
    buf = payload() if callable(payload) else payload
    with pytest.raises(wire.WireError):
        wire.decode_json(buf, model)


@pytest.mark.parametrize("field", ["obs", "xy", "goal"])
@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_select_request(field: str, token: str) -> None:
    """The planner computes on these numbers: NaN/Infinity (accepted by lenient JSON) are refused."""
    doc = json.loads(wire.encode_json(json_messages()[3]))
    doc[field] = [0.0] * len(doc[field])
    text = json.dumps(doc).replace(f'"{field}": [0.0', f'"{field}": [{token}', 1)
    assert token in text
    with pytest.raises(wire.WireError):
        wire.decode_json(text.encode(), wire.SelectRequest)


# --------------------------------------------------------------------------- foreign readers
def _parse_header_by_hand(buf: bytes) -> dict[str, Any]:
    (n,) = struct.unpack("<Q", buf[:8])
    return json.loads(buf[8 : 8 + n].decode("utf-8"))


@pytest.mark.parametrize("kind", ["batch", "weights", "pool"])
def test_metadata_readable_without_lesc(tmp_path: Path, kind: str) -> None:
    buf = {"batch": _good_batch, "weights": lambda: weights_blob()[2], "pool": pool_blob}[kind]()
    header = _parse_header_by_hand(buf)
    meta = header["__metadata__"]
    assert meta == wire.read_metadata(buf)
    assert meta["schema"] == {"batch": "TransitionBatch/1", "weights": "WeightsBundle/1", "pool": "PoolEpisode/1"}[kind]
    tensors = {k: v for k, v in header.items() if k != "__metadata__"}
    assert all(v["dtype"] in ("F32", "I32", "U8") for v in tensors.values())  # little-endian f32/i32/u8
    path = tmp_path / "blob.safetensors"
    path.write_bytes(buf)
    with safe_open(str(path), framework="numpy") as f:
        assert f.metadata() == meta
        assert set(f.keys()) == set(tensors)


def test_weights_metadata_from_a_clean_interpreter(tmp_path: Path) -> None:
    """A process that never imports lesc reads a bundle's header (docs/algorithm.md §5.6 fields)."""
    path = tmp_path / "actor.safetensors"
    path.write_bytes(weights_blob(version=4)[2])
    code = (
        "import json, struct, sys\n"
        "from safetensors import safe_open\n"
        "raw = open(sys.argv[1], 'rb').read()\n"
        "n = struct.unpack('<Q', raw[:8])[0]\n"
        "by_hand = json.loads(raw[8:8 + n])['__metadata__']\n"
        "with safe_open(sys.argv[1], framework='numpy') as f:\n"
        "    meta = f.metadata(); shape = list(f.get_tensor('phi.0.weight').shape)\n"
        "assert meta == by_hand\n"
        "assert not [m for m in sys.modules if m.startswith('lesc')]\n"
        "print(json.dumps({'meta': meta, 'shape': shape}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path, check=True)
    got = json.loads(out.stdout)
    meta = got["meta"]
    assert got["shape"] == [100, D]
    assert meta["bundle"] == "actor" and meta["version"] == "4" and meta["phi_version"] == "2"
    assert meta["env_steps"] == "12345" and meta["updates"] == "999" and meta["config_hash"] == "0123456789ab"
    assert meta["obs_dim"] == str(D) and meta["act_dim"] == str(A) and meta["created_ns"] == "1"
