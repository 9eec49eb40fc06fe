"""Messages that cross role boundaries and their byte encodings (docs/algorithm.md §5.4, docs/protocol.md).

(Past 400 lines on purpose: this is the one module that names every message, field and bound on the wire,
so that a wire change touches this file and the node adapters only.)

Bulk payloads (transition batches, weight bundles, pool episodes) are safetensors buffers whose
``__metadata__`` carries a pydantic-validated header; control-plane messages are pydantic JSON.
Nothing is pickled. Every ``decode_*`` raises :class:`WireError` on any malformed input, so a
receiver can count and drop it.
"""

from __future__ import annotations

import json
import struct
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
import safetensors.numpy
from pydantic import BaseModel, ConfigDict, Field, ValidationError

SCHEMA_VERSION = "1"
MAX_BATCH_BYTES = 65_000
SOURCE_CODES = {"policy": 0, "random": 1, "explore": 2, "fallback": 3, "none": 4}
"""``hl_source`` codes stored per step (docs/algorithm.md §5.4)."""


class WireError(ValueError):
    """A payload that cannot be decoded or fails validation."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _Header(_Model):
    """A safetensors ``__metadata__`` header; dumps under the wire name ``schema``."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    def model_dump(self, **kw: Any) -> dict[str, Any]:
        kw.setdefault("by_alias", True)
        return super().model_dump(**kw)


RunId = Annotated[str, Field(max_length=64, pattern=r"^[A-Za-z0-9_-]*$")]
"""A run id on the wire (``lesc/<run>/…`` keys): what ``lesc train`` makes of a run directory's name, at most 64
characters (issue 35: a 60 KB ``run`` string was accepted)."""
Name = Annotated[str, Field(max_length=128)]
"""An actor, evaluator or episode id: bounded, so no message can carry an unbounded string in it."""
MAX_JSON_BYTES = 4_000_000  # a JSON payload or header larger than this is refused unparsed
MAX_JSON_DEPTH = 32  # deeper nesting is refused before parsing (issue 10: a 6 KB nested header was fatal)
_OPEN = np.zeros(256, np.int8)
_OPEN[[ord("["), ord("{")]] = 1
_OPEN[[ord("]"), ord("}")]] = -1


def check_json_bounds(buf: bytes | str, what: str = "JSON") -> None:
    """Refuse a JSON text that is too large or nested deeper than :data:`MAX_JSON_DEPTH`, before any parser
    recurses into it. Brackets inside strings count too: no message of ours nests them that deep."""
    raw = buf.encode() if isinstance(buf, str) else bytes(buf)
    if len(raw) > MAX_JSON_BYTES:
        raise WireError(f"{what} of {len(raw)} B exceeds {MAX_JSON_BYTES} B")
    if raw.count(b"[") + raw.count(b"{") <= MAX_JSON_DEPTH:
        return
    depth = np.cumsum(_OPEN[np.frombuffer(raw, np.uint8)], dtype=np.int64)
    if depth.size and int(depth.max()) > MAX_JSON_DEPTH:
        raise WireError(f"{what} nested {int(depth.max())} deep (at most {MAX_JSON_DEPTH})")


def loads_bounded(buf: bytes | str, what: str = "JSON") -> Any:
    """``json.loads`` after :func:`check_json_bounds`; every failure is a :class:`WireError`."""
    check_json_bounds(buf, what)
    try:
        return json.loads(buf)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise WireError(f"bad {what}: {exc}") from None


# --------------------------------------------------------------------------- safetensors helpers
def _read_header(buf: bytes) -> dict[str, Any]:
    if len(buf) < 8:
        raise WireError("truncated safetensors buffer (no header length)")
    (n,) = struct.unpack("<Q", buf[:8])
    if n > len(buf) - 8 or n > 10_000_000:
        raise WireError(f"truncated safetensors buffer (header length {n} > {len(buf) - 8})")
    header = loads_bounded(buf[8 : 8 + n], "safetensors header")
    if not isinstance(header, dict):
        raise WireError("bad safetensors header: not an object")
    return header


def read_metadata(buf: bytes) -> dict[str, str]:
    """The ``__metadata__`` of a safetensors buffer, without decoding tensors."""
    meta = _read_header(buf).get("__metadata__") or {}
    if not isinstance(meta, dict):
        raise WireError("bad __metadata__")
    return meta


def encode_arrays(arrays: dict[str, np.ndarray], meta: BaseModel) -> bytes:
    """safetensors bytes of ``arrays`` with ``meta`` flattened to string metadata."""
    md = {k: (v if isinstance(v, str) else json.dumps(v)) for k, v in meta.model_dump(mode="json").items()}
    return safetensors.numpy.save({k: np.ascontiguousarray(v) for k, v in arrays.items()}, metadata=md)


M = TypeVar("M", bound=BaseModel)


def _parse_meta(model: type[M], raw: dict[str, str]) -> M:
    by_wire = {(f.alias or name): f for name, f in model.model_fields.items()}
    values: dict[str, Any] = {}
    for k, v in raw.items():
        field = by_wire.get(k)
        keep_str = field is not None and (
            field.annotation is str or getattr(field.annotation, "__origin__", None) is Literal
        )
        values[k] = v if keep_str else _j(v)
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        e = exc.errors()[0]
        raise WireError(f"bad {model.__name__} header: {'.'.join(map(str, e['loc']))} {e['msg']}") from None


def _j(v: str) -> Any:
    try:
        return loads_bounded(v, "header value")
    except WireError:
        check_json_bounds(v, "header value")  # a plain string is kept; a too-deep one is refused
        return v


def decode_arrays(buf: bytes, model: type[M]) -> tuple[M, dict[str, np.ndarray]]:
    """Validate the header with ``model``, then decode the tensors."""
    meta = _parse_meta(model, read_metadata(buf))
    try:
        arrays = safetensors.numpy.load(bytes(buf))
    except Exception as exc:  # safetensors raises its own error types
        raise WireError(f"bad safetensors body: {exc}") from None
    return meta, arrays


# --------------------------------------------------------------------------- transition batches
class BatchHeader(_Header):
    schema_: Literal["TransitionBatch/1"] = Field("TransitionBatch/1", alias="schema")
    run: RunId
    actor: Name
    boot: str
    seq: int = Field(ge=0)
    episode: Name
    kind: Literal["pretrain", "train"]
    t0: int = Field(ge=0)
    n: int = Field(ge=1, le=100)
    final: bool
    weights_version: int
    phi_version: int
    env_id: str
    sent_ns: int


TRANSITION_FIELDS: dict[str, tuple[str, ...]] = {
    "obs": ("n", "D"),
    "xy": ("n", "2"),
    "action": ("n", "A"),
    "reward": ("n",),
    "success": ("n",),
    "hl_action": ("n", "2"),
    "hl_t0": ("n",),
    "hl_source": ("n",),
    "goal": ("2",),
}
_DTYPES = {"success": np.uint8, "hl_source": np.uint8, "hl_t0": np.int32}
MAX_ABS_VALUE = 1e4  # |obs|, |xy|, |action|, |hl_action|, |goal| beyond this is refused (issue 10: 1e30 poisoned V)
MAX_ABS_REWARD = 100.0  # rewards are −1 per step and −10 for an Ant fall


def encode_batch(header: BatchHeader, arrays: dict[str, np.ndarray]) -> bytes:
    """Encode one TransitionBatch; ``final`` batches also carry ``final_obs``/``final_xy``."""
    out = {k: np.asarray(arrays[k], dtype=_DTYPES.get(k, np.float32)) for k in TRANSITION_FIELDS}
    if header.final:
        out["final_obs"] = np.asarray(arrays["final_obs"], np.float32).reshape(1, -1)
        out["final_xy"] = np.asarray(arrays["final_xy"], np.float32).reshape(1, 2)
    buf = encode_arrays(out, header)
    if len(buf) > MAX_BATCH_BYTES:
        raise WireError(f"batch of {len(buf)} B exceeds {MAX_BATCH_BYTES} B; lower system.batch_steps")
    return buf


def decode_batch(buf: bytes, obs_dim: int, act_dim: int) -> tuple[BatchHeader, dict[str, np.ndarray]]:
    """Decode and shape-check a TransitionBatch."""
    if len(buf) > MAX_BATCH_BYTES:
        raise WireError(f"oversized batch: {len(buf)} B")
    header, arrays = decode_arrays(buf, BatchHeader)
    dims = {"n": header.n, "D": obs_dim, "A": act_dim, "2": 2}
    for name, shape in TRANSITION_FIELDS.items():
        want = tuple(dims[s] for s in shape)
        if name not in arrays or arrays[name].shape != want:
            got = arrays[name].shape if name in arrays else None
            raise WireError(f"TransitionBatch field {name}: shape {got}, expected {want}")
    if header.final:
        if arrays.get("final_obs", np.zeros(0)).shape != (1, obs_dim):
            raise WireError("final batch without final_obs [1, D]")
        if arrays.get("final_xy", np.zeros(0)).shape != (1, 2):
            raise WireError("final batch without final_xy [1, 2]")
    wrong = [f"{k} is {v.dtype}" for k, v in arrays.items() if v.dtype != _DTYPES.get(k, np.float32)]
    if wrong:
        raise WireError(f"TransitionBatch dtypes: {', '.join(sorted(wrong))}")
    # every float field: xy feeds the pool, hl_action the high-level SAC, goal every relabel
    bad = [k for k, v in arrays.items() if v.dtype.kind == "f" and not np.isfinite(v).all()]
    if bad:
        raise WireError(f"non-finite values in TransitionBatch field(s) {', '.join(sorted(bad))}")
    big = [k for k, v in arrays.items()
           if v.dtype.kind == "f" and v.size and np.abs(v).max() > (MAX_ABS_REWARD if k == "reward" else MAX_ABS_VALUE)]
    if big:
        raise WireError(f"absurd magnitudes in TransitionBatch field(s) {', '.join(sorted(big))}")
    if arrays["hl_source"].size and int(arrays["hl_source"].max()) >= len(SOURCE_CODES):
        raise WireError("TransitionBatch hl_source outside the known codes")
    return header, arrays


# --------------------------------------------------------------------------- weights and pool
class WeightsHeader(_Header):
    schema_: Literal["WeightsBundle/1"] = Field("WeightsBundle/1", alias="schema")
    run: RunId
    bundle: Literal["actor", "planner", "low"]
    version: int = Field(ge=0)
    boot: str = ""  # the publishing learner process: versions only compare within one boot
    phi_version: int
    rnd_version: int = 0
    v_version: int = 0
    env_steps: int
    updates: int
    created_ns: int
    config_hash: str
    obs_dim: int
    act_dim: int


def encode_weights(header: WeightsHeader, tensors: dict[str, np.ndarray]) -> bytes:
    return encode_arrays(tensors, header)


def decode_weights(buf: bytes) -> tuple[WeightsHeader, dict[str, np.ndarray]]:
    return decode_arrays(buf, WeightsHeader)


def of_this_run(header: WeightsHeader, bundle: str, obs_dim: int, run: str, config_hash: str) -> bool:
    """Whether a decoded bundle is this run's and configuration's (False: another's, to count and ignore);
    raises :class:`WireError` when it is not a ``bundle`` bundle for ``obs_dim`` (malformed for this reader)."""
    if header.bundle != bundle or header.obs_dim != obs_dim:
        raise WireError(f"wrong bundle {header.bundle}/{header.obs_dim}")
    return (header.run, header.config_hash) == (run, config_hash)


def stops_the_run(status: LearnerStatus | None, followed_boot: str | None) -> bool:
    """Whether a learner status ends the run for a role that follows the learner process ``followed_boot`` (the
    boot of the bundle it holds; None before its first): only that process's ``stop`` counts (issue 35: a forged
    status of another boot ended every role of an unauthenticated run)."""
    return status is not None and status.stop and followed_boot in (None, status.boot)


class PoolHeader(_Header):
    schema_: Literal["PoolEpisode/1"] = Field("PoolEpisode/1", alias="schema")
    run: RunId
    episode: Name
    kind: Literal["pretrain", "train"]
    insert_seq: int = Field(ge=0)


def decode_pool(buf: bytes, obs_dim: int) -> tuple[PoolHeader, dict[str, np.ndarray]]:
    header, arrays = decode_arrays(buf, PoolHeader)
    obs, xy = arrays.get("obs"), arrays.get("xy")
    if obs is None or xy is None or obs.ndim != 2 or obs.shape[1] != obs_dim or xy.shape != (len(obs), 2):
        raise WireError("PoolEpisode needs obs [T+1, D] and xy [T+1, 2]")
    return header, arrays


# --------------------------------------------------------------------------- JSON messages
class EpisodeSummary(_Model):
    schema_: Literal["EpisodeSummary/1"] = Field("EpisodeSummary/1", alias="schema")
    run: RunId
    actor: Name
    episode: Name
    kind: Literal["pretrain", "train"]
    length: int
    ret: float
    success: bool
    first_success_t: int | None = None
    final_dist: float
    sources: dict[str, int] = Field(default_factory=dict)
    fallbacks: dict[str, int] = Field(default_factory=dict)
    planner_ms_p50: float | None = None
    planner_ms_p99: float | None = None
    env_steps_per_s: float = 0.0
    weights_version: int = 0
    alpha_mean: float | None = None
    landmark_reachable: float | None = None
    subgoal_dist_start: float | None = None  # mean ‖g − φ(s_t0)‖ over the episode's decisions
    subgoal_dist_end: float | None = None  # mean ‖g − φ(s_t0+c)‖: what the low level left of it
    subgoal_reached: float | None = None  # fraction of segments ending within δ of g
    max_travel: float | None = None  # max ‖xy_t − xy_0‖ (m): how far the episode got from its start
    maze_progress: float | None = None  # start's distance to g along the maze minus the least reached (m)
    outward_step: float | None = None  # mean over explore decisions of ‖xy_cand − xy_0‖ − ‖xy_t − xy_0‖ (m)
    hl_action_norm: float | None = None  # mean ‖a‖ of π_h's own decisions (box saturation shows here)

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class EvalResult(_Model):
    schema_: Literal["EvalResult/1"] = Field("EvalResult/1", alias="schema")
    run: RunId
    evaluator: Name
    env_steps: int
    weights_version: int
    episodes: int
    success_rate: float = Field(ge=0, le=1)
    steps: list[int] = Field(min_length=1)
    purpose: Literal["report", "validation"] = "report"  # validation episodes decide the freeze; reported ones nothing
    final_dist: list[float] = Field(min_length=1)

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class SelectRequest(_Model):
    schema_: Literal["SelectRequest/1"] = Field("SelectRequest/1", alias="schema")
    request_id: str
    actor: Name
    episode: Name
    t: int
    obs: list[float]
    xy: list[float] = Field(min_length=2, max_length=2)
    goal: list[float] = Field(min_length=2, max_length=2)
    phi_version: int
    want_candidates: bool = False

    # the planner computes on obs/xy/goal: refuse NaN/Infinity (lenient JSON parsers accept them)
    model_config = ConfigDict(extra="forbid", populate_by_name=True, allow_inf_nan=False)


class SelectReply(_Model):
    schema_: Literal["SelectReply/1"] = Field("SelectReply/1", alias="schema")
    request_id: str
    status: Literal["ok", "warming", "no_candidates", "error"]
    path_found: bool = False
    l_sel: list[float] | None = None
    alpha: float | None = None
    v_sel: float | None = None
    path: list[dict[str, Any]] = Field(default_factory=list)
    subgoal: list[float] | None = None
    action: list[float] | None = None
    chosen: dict[str, float] = Field(default_factory=dict)
    n_candidates: int = 0
    n_landmarks: int = 0
    versions: dict[str, int] = Field(default_factory=dict)
    timings_ms: dict[str, float] = Field(default_factory=dict)
    candidates: dict[str, list[Any]] | None = None
    message: str = ""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class LearnerStatus(_Model):
    """Published by the learner (1 Hz distributed; after every ingest in serial mode)."""

    schema_: Literal["LearnerStatus/1"] = Field("LearnerStatus/1", alias="schema")
    run: RunId
    boot: str = ""  # the learner process's boot id: a restarted learner has a new one
    phase: Literal["collect", "fit", "train", "done"]
    env_steps: int
    env_steps_pretrain: int = 0
    env_steps_received: int = 0
    received_by_actor: dict[str, int] = Field(default_factory=dict)
    env_steps_allowed: int
    episodes_train: int
    p: float
    p_mode: str
    updates: dict[str, int] = Field(default_factory=dict)
    versions: dict[str, int] = Field(default_factory=dict)
    buffer_transitions: int = 0
    counters: dict[str, int] = Field(default_factory=dict)
    stop: bool = False
    idle_reason: str | None = None  # why the learner cannot progress on its own (None: it is working)
    train_start: int = 0  # env steps stored when the train phase began (the UTD base)
    low_frozen: bool = False  # freeze.success reached: φ and π_l train no more, π_l acts on its mean

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class LowLearnerStatus(_Model):
    """Published by the low learner of a split learner (issue 9) at 10 Hz on ``status/lowlearner/0``."""

    schema_: Literal["LowLearnerStatus/1"] = Field("LowLearnerStatus/1", alias="schema")
    run: RunId
    boot: str
    env_steps: int  # steps of complete episodes in its replay (counted as the main learner counts them)
    updates_low: int
    env_steps_covered: int = 0  # the env steps its updates pay for at utd.low (the rate limit's base)
    phi_version: int
    weights_version: int
    buffer_transitions: int = 0
    counters: dict[str, int] = Field(default_factory=dict)

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class Control(_Model):
    schema_: Literal["Control/1"] = Field("Control/1", alias="schema")
    cmd: Literal["stop"]
    reason: str = ""
    run: RunId = ""  # receivers ignore a stop from another run or configuration (issue 10)
    config_hash: str = ""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


J = TypeVar("J", bound=_Model)


def encode_json(msg: BaseModel) -> bytes:
    return msg.model_dump_json(by_alias=True).encode()


def decode_json(buf: bytes, model: type[J]) -> J:
    """Validate a JSON control-plane payload; :class:`WireError` on any problem."""
    check_json_bounds(buf, model.__name__)
    try:
        return model.model_validate_json(buf)
    except RecursionError:
        raise WireError(f"bad {model.__name__}: nested too deep") from None
    except ValidationError as exc:
        e = exc.errors()[0]
        raise WireError(f"bad {model.__name__}: {'.'.join(map(str, e['loc']))} {e['msg']}") from None


class ActorStatus(_Model):
    """Published by actors and the evaluator at 1 Hz on ``status/actor/<id>``."""

    schema_: Literal["ActorStatus/1"] = Field("ActorStatus/1", alias="schema")
    run: RunId
    actor: Name
    boot: str
    env_steps: int
    episodes: int
    env_steps_per_s: float
    weights_version: int
    version_lag: int
    planner_ms_p50: float | None = None
    planner_ms_p99: float | None = None
    fallbacks: dict[str, int] = Field(default_factory=dict)
    rate_limited_s: float = 0.0
    counters: dict[str, int] = Field(default_factory=dict)
    last_eval_success: float | None = None

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class StepRecord(_Model):
    """One env step as recorded on ``/lesc/step`` (flat, so Foxglove plots can index it)."""

    run: RunId
    actor: Name
    episode: Name
    t: int
    kind: str
    env_step: int
    xy: list[float]
    obs: list[float]
    action: list[float]
    reward: float
    success: bool
    subgoal: list[float]
    hl_action: list[float]
    hl_source: str
    goal: list[float]
    weights_version: int


class PlannerDecision(_Model):
    """A planner decision as recorded on ``/lesc/planner``: the request (without obs) and reply."""

    request: dict[str, Any]
    reply: dict[str, Any] | None = None
