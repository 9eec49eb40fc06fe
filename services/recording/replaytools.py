"""``lesc replay --plot`` and ``lesc replay --publish`` (algorithm.md §5.12).

* :func:`plot_recordings` draws every recorded episode's xy trajectory over the maze, with the
  exploratory subgoals' ``l_sel`` from ``/lesc/planner`` decisions when the recording has them.
* :func:`publish_recordings` rebuilds TransitionBatches from the ``/lesc/step`` messages and sends
  them to a running learner as actor ``replay<k>`` (one k per recorded (actor, boot) stream, each
  with its own boot nonce and ``seq``), so the learner ingests them exactly like live batches.

A TransitionBatch's final batch must carry s_T (``final_obs``/``final_xy``), which no step message
holds: actors record it on ``/lesc/final`` ({episode, t = T, obs, xy}) right before the episode
summary. An episode without its ``/lesc/final`` record (an older recording, or one cut by a
crash) or with missing steps cannot be rebuilt; it is skipped and reported, never half-sent.
"""

from __future__ import annotations

import logging
import math
import sys
import time
import uuid
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.recording.recorder import EPISODE_TOPIC, STEP_TOPIC, _expand, read_messages

log = logging.getLogger(__name__)

FINAL_TOPIC = "/lesc/final"
PLANNER_TOPIC = "/lesc/planner"
MAX_BATCH_STEPS = 100


@dataclass
class RecordedEpisode:
    """One episode as read back from MCAP."""

    episode: str
    actor: str
    steps: dict[int, dict[str, Any]] = field(default_factory=dict)
    final: dict[str, Any] | None = None
    summary: dict[str, Any] | None = None
    decisions: list[dict[str, Any]] = field(default_factory=list)
    source: str = ""  # "<actor>/<boot>" stream the episode came from

    @property
    def length(self) -> int:
        return len(self.steps)

    def missing(self) -> str:
        """Why this episode cannot be rebuilt ('' when it can)."""
        n = self.length
        if n == 0:
            return "no steps"
        if sorted(self.steps) != list(range(n)):
            return "missing steps"
        if self.summary is not None and int(self.summary.get("length", n)) != n:
            return f"{n} steps recorded, summary says {self.summary.get('length')}"
        if self.final is None:
            return "no final state s_T (/lesc/final)"
        return ""


def _boot_of(episode: str, actor: str) -> str:
    """``<actor>-<boot>-<k>`` -> boot ('' when the id has another form)."""
    rest = episode[len(actor) + 1 :] if episode.startswith(actor + "-") else episode
    return rest.rsplit("-", 1)[0] if "-" in rest else ""


def load_episodes(files: Iterable[Path]) -> tuple[list[RecordedEpisode], dict[str, str]]:
    """Every episode in ``files`` (files or directories), in recording order, and the first
    ``lesc`` metadata record found (run, role, id, boot, env_id, …; empty if none)."""
    episodes: OrderedDict[str, RecordedEpisode] = OrderedDict()
    meta: dict[str, str] = {}
    for path in _expand(files):
        if not meta:
            meta = read_lesc_metadata(path)
        for topic, msg, _t in read_messages(path):
            if topic.startswith("/foxglove/"):  # scene channels (recording/foxglove_scene.py): nothing to rebuild
                continue
            eid = str(msg.get("episode", msg.get("request", {}).get("episode", "")))
            if not eid:
                continue
            actor = str(msg.get("actor", msg.get("request", {}).get("actor", "?")))
            ep = episodes.get(eid)
            if ep is None:
                ep = episodes[eid] = RecordedEpisode(eid, actor, source=f"{actor}/{_boot_of(eid, actor)}")
            if topic == STEP_TOPIC:
                ep.steps[int(msg["t"])] = msg
            elif topic == FINAL_TOPIC:
                ep.final = msg
            elif topic == EPISODE_TOPIC:
                ep.summary = msg
            elif topic == PLANNER_TOPIC:
                ep.decisions.append(msg)
    return list(episodes.values()), meta


def read_lesc_metadata(path: Path) -> dict[str, str]:
    """The ``lesc`` metadata record of one recording ({} when absent or unreadable)."""
    from mcap.reader import make_reader
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    path = Path(path)
    try:
        with open(path, "rb") as f:
            if not path.name.endswith(".part"):
                for rec in make_reader(f).iter_metadata():
                    if rec.name == "lesc":
                        return dict(rec.metadata)
                return {}
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Metadata) and record.name == "lesc":
                    return dict(record.metadata)
    except Exception:  # noqa: BLE001 - a truncated .part ends here
        return {}
    return {}


def env_id_of(episodes: list[RecordedEpisode], meta: dict[str, str]) -> str | None:
    """The env id of the recordings: their metadata, else the first step that names one."""
    if meta.get("env_id"):
        return meta["env_id"]
    for ep in episodes:
        for step in ep.steps.values():
            if step.get("env_id"):
                return str(step["env_id"])
    return None


# ------------------------------------------------------------------------------------------- plot
def plot_recordings(files: list[Path], output: Path, max_episodes: int = 200) -> Path:
    """Trajectories (``/lesc/step`` xy, one line per episode) over the maze, with start and end
    points, and the ``l_sel`` / chosen subgoal xy of planner decisions when recorded."""
    import matplotlib
    from matplotlib.figure import Figure

    from lesc_core.envs import ENV_SPECS, ROBOTICS_SPECS
    from services.envtools import draw_maze

    episodes, meta = load_episodes(files)
    env_id = env_id_of(episodes, meta)
    fig = Figure(figsize=(7, 7))
    ax = fig.subplots()
    if env_id in ENV_SPECS or env_id in ROBOTICS_SPECS:
        draw_maze(ax, env_id, title=f"{env_id} · {len(episodes)} episodes")
    else:
        ax.set_aspect("equal")
        ax.set_title(f"{len(episodes)} episodes (env unknown)")
    shown = [ep for ep in episodes if ep.steps][-max_episodes:]
    cmap = matplotlib.colormaps["viridis"]
    chosen_xy: list[list[float]] = []
    for k, ep in enumerate(shown):
        ts = sorted(ep.steps)
        xy = np.array([ep.steps[t]["xy"] for t in ts], dtype=float)
        if ep.final is not None:
            xy = np.vstack([xy, np.asarray(ep.final["xy"], float)[None]])
        colour = cmap(k / max(1, len(shown) - 1))
        ax.plot(xy[:, 0], xy[:, 1], color=colour, linewidth=0.8, alpha=0.7, zorder=5)
        ax.plot(xy[-1, 0], xy[-1, 1], marker=".", color=colour, markersize=5, zorder=6)
        for d in ep.decisions:
            reply = d.get("reply") or {}
            ch = reply.get("chosen") or {}
            if reply.get("status") == "ok" and "x" in ch and "y" in ch:
                chosen_xy.append([float(ch["x"]), float(ch["y"])])
    if chosen_xy:
        pts = np.asarray(chosen_xy)
        ax.scatter(
            pts[:, 0], pts[:, 1], marker="x", s=14, color="tab:orange", zorder=7, label=f"explore subgoals ({len(pts)})"
        )
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(output, dpi=110)
    return output


# ---------------------------------------------------------------------------------------- publish
def episode_batches(ep: RecordedEpisode, max_steps: int = MAX_BATCH_STEPS) -> list[dict[str, np.ndarray]]:
    """The arrays of ``ep``'s TransitionBatches: consecutive slices of at most ``max_steps`` steps,
    never spanning episodes; the last one carries ``final_obs``/``final_xy`` (s_T)."""
    from lesc_core.wire import messages as wire

    if ep.missing():
        raise ValueError(f"episode {ep.episode}: {ep.missing()}")
    n = ep.length
    steps = [ep.steps[t] for t in range(n)]
    hl_t0 = _segment_starts(steps)
    full = {
        "obs": np.asarray([s["obs"] for s in steps], np.float32),
        "xy": np.asarray([s["xy"] for s in steps], np.float32),
        "action": np.asarray([s["action"] for s in steps], np.float32),
        "reward": np.asarray([s["reward"] for s in steps], np.float32),
        "success": np.asarray([bool(s["success"]) for s in steps], np.uint8),
        "hl_action": np.asarray([s.get("hl_action", [0.0, 0.0]) for s in steps], np.float32).reshape(n, 2),
        "hl_t0": hl_t0,
        "hl_source": np.asarray([wire.SOURCE_CODES.get(str(s.get("hl_source", "none")), 4) for s in steps], np.uint8),
    }
    goal = np.asarray(steps[0]["goal"], np.float32)
    assert ep.final is not None
    out = []
    for lo in range(0, n, max_steps):
        hi = min(n, lo + max_steps)
        arrays = {k: v[lo:hi] for k, v in full.items()}
        arrays["goal"] = goal
        if hi == n:
            arrays["final_obs"] = np.asarray(ep.final["obs"], np.float32)[None]
            arrays["final_xy"] = np.asarray(ep.final["xy"], np.float32)[None]
        out.append(arrays)
    return out


def _segment_starts(steps: list[dict[str, Any]]) -> np.ndarray:
    """``hl_t0`` per step: the decision step of the subgoal segment in force.

    Step messages do not carry it; actors decide at every ``t % c == 0``, so c is recovered as the
    gcd of the steps where ``hl_action`` or ``hl_source`` changes (episodes with no high level,
    e.g. pretrain, have none: their ``hl_t0`` is then ``t - t % 20``, unused by the learner).
    """
    changes = [
        t
        for t in range(1, len(steps))
        if steps[t].get("hl_action") != steps[t - 1].get("hl_action")
        or steps[t].get("hl_source") != steps[t - 1].get("hl_source")
    ]
    c = 0
    for t in changes:
        c = math.gcd(c, t)
    c = c or 20
    t = np.arange(len(steps), dtype=np.int32)
    return (t - t % c).astype(np.int32)


def publish_recordings(
    files: list[Path],
    connect: str,
    run: str | None = None,
    max_batches_per_s: float = 100.0,
    wait_subscriber_s: float = 10.0,
) -> int:
    """Rebuild TransitionBatches from ``/lesc/step`` and publish them on ``transitions/replay<k>``.

    ``run`` defaults to the recording's run id. Returns the number of batches sent. Episodes that
    cannot be rebuilt (no s_T, missing steps) are skipped and reported on stderr. Sending is paced
    at ``max_batches_per_s`` so the learner's bounded queue (1024 batches) does not overflow while
    it runs a long slice.
    """
    from services.transport.zenoh_transport import ZenohTransport

    episodes, meta = load_episodes(files)
    run = run or meta.get("run")
    if not run:
        raise ValueError("no run id: pass --run R (the recording has no lesc metadata)")
    env_id = env_id_of(episodes, meta) or ""
    good = _complete_episodes(episodes)
    streams: dict[str, int] = {}
    for ep in good:
        streams.setdefault(ep.source, len(streams))
    replay = _ReplayStreams(run, env_id, uuid.uuid4().hex[:8], streams)
    tx = ZenohTransport(run, connect)
    sent = 0
    try:
        deadline = time.monotonic() + wait_subscriber_s
        while good and not tx.has_subscribers("transitions/replay0") and time.monotonic() < deadline:
            time.sleep(0.05)
        pacer = _Pacer(1.0 / max_batches_per_s if max_batches_per_s > 0 else 0.0, time.monotonic())
        for ep in good:
            sent += replay.publish(tx, ep, pacer)
    finally:
        tx.close(timeout=3.0, linger=0.5)
    log.info("replay: published %d batches of %d episodes from %d streams", sent, len(good), len(streams))
    return sent


def _complete_episodes(episodes: list[RecordedEpisode]) -> list[RecordedEpisode]:
    """The episodes that can be rebuilt; the others are reported on stderr (how many, why, the first five ids)."""
    good = [ep for ep in episodes if not ep.missing()]
    bad = [ep for ep in episodes if ep.missing()]
    if bad:
        reasons: dict[str, int] = {}
        for ep in bad:
            reasons[ep.missing()] = reasons.get(ep.missing(), 0) + 1
        print(
            f"replay: skipped {len(bad)} incomplete episode(s): "
            + ", ".join(f"{n} × {r}" for r, n in reasons.items())
            + f" ({', '.join(ep.episode for ep in bad[:5])}{' …' if len(bad) > 5 else ''})",
            file=sys.stderr,
        )
    return good


@dataclass
class _Pacer:
    """Spaces publishes ``period`` seconds apart (0: no pacing); after a stall it catches up by at most 1 s."""

    period: float
    t_next: float  # time.monotonic() of the next publish

    def wait(self) -> None:
        if self.period:
            delay = self.t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.t_next = max(self.t_next, time.monotonic() - 1.0) + self.period


@dataclass
class _ReplayStreams:
    """The actors a publish sends as: ``replay<k>`` for the k-th recorded (actor, boot) stream (``streams``:
    ``"<actor>/<boot>"`` → k), all with one boot nonce, each with its own episode count and batch ``seq``."""

    run: str
    env_id: str
    boot: str
    streams: dict[str, int]
    seqs: dict[int, int] = field(init=False)
    counts: dict[int, int] = field(init=False)

    def __post_init__(self) -> None:
        self.seqs = {k: 0 for k in self.streams.values()}
        self.counts = {k: 0 for k in self.streams.values()}

    def publish(self, tx: Any, ep: RecordedEpisode, pacer: _Pacer) -> int:
        """Send ``ep``'s batches (:func:`episode_batches`) as the next episode of its stream; the number sent."""
        from lesc_core.wire import messages as wire

        k = self.streams[ep.source]
        actor = f"replay{k}"
        episode_id = f"{actor}-{self.boot}-{self.counts[k]}"
        self.counts[k] += 1
        step0 = ep.steps[0]
        kind = str(step0.get("kind", "train"))
        batches = episode_batches(ep)
        t0 = 0
        for j, arrays in enumerate(batches):
            n = len(arrays["obs"])
            header = wire.BatchHeader(
                run=self.run,
                actor=actor,
                boot=self.boot,
                seq=self.seqs[k],
                episode=episode_id,
                kind=kind if kind in ("pretrain", "train") else "train",
                t0=t0,
                n=n,
                final=j == len(batches) - 1,
                weights_version=int(step0.get("weights_version", 0)),
                phi_version=-1,
                env_id=self.env_id,
                sent_ns=time.time_ns(),
            )
            payload = wire.encode_batch(header, arrays)
            pacer.wait()
            tx.publish(f"transitions/{actor}", payload)
            self.seqs[k] += 1
            t0 += n
        return len(batches)
