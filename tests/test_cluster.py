"""The distributed system end to end: real processes, real Zenoh sessions on loopback, free ports
(algorithm.md §5, issue 4). (Past 400 lines: the scenarios share one cluster, started once, to stay fast.)

One ``lesc train`` cluster (router, learner, planner, 2 actors, evaluator) on Point Maze with a
tiny schedule is shared by the module's first tests, which run in file order:

* a. it trains: no seq gaps, weights reach the actors, planner replies are used, ``cluster.json``;
* d. malformed / truncated / oversized / wrong-schema payloads on every subscribed key are counted
  and dropped while everything keeps working;
* b. an actor killed with SIGKILL is restarted by the launcher under the same id, fetches the
  latest weights, and its crashed ``.part`` recording holds every finished episode after
  ``lesc recover``; the recovered file is then replayed into the running learner
  (``lesc replay --publish``) and plotted;
* e. SIGTERM stops each process within 10 s with its files flushed (recordings renamed ``.mcap``, a
  final learner checkpoint), and the recordings, read back with the stock ``mcap`` reader, hold
  exactly the steps each actor took and exactly the episodes the learner inserted.

The launcher is SIGSTOPped before e, so it neither restarts nor stops the children itself while
the test signals them one by one. c (the planner absent) runs its own router + learner + actor.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from lesc_core.wire import messages as wire
from services.run.cluster import free_port, wait_for_listener
from services.transport.zenoh_transport import ZenohTransport

ROOT = Path(__file__).resolve().parents[1]
ENV = "lesc/PointMaze-v0"
T = 100
D, A = 6, 2
TINY = [
    "pretrain.episodes=2",
    "phi.round0_steps=200",
    "value.pretrain_steps=100",
    "eval.every=2000",
    "eval.episodes=2",
    "phi.round_interval=4",
    "phi.steps_per_round=100",
    "value.catchup_steps=50",
    "explore.hl_warmup_episodes=2",
    "plan.min_pool_episodes=2",
    "utd.rate_slack=1000",
    "utd.low=0.1",
    f"env_kwargs.max_episode_steps={T}",
    "plan.edges=experienced",  # R22 across processes: the planner's reach index follows the pool/new messages
]
SETS = [arg for s in TINY for arg in ("--set", s)]
GAP_COUNTERS = (
    "seq_gaps",
    "episodes_dropped_gap",
    "batches_orphaned",
    "batches_out_of_order",
    "episodes_wrong_length",
    "tx_dropped",
)


# ------------------------------------------------------------------------------------------ helpers
def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, exited but not yet reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


def sigterm_and_time(pid: int, limit: float = 10.0) -> float:
    """SIGTERM ``pid`` and return the seconds until it exited (fails past ``limit``)."""
    t0 = time.monotonic()
    os.kill(pid, signal.SIGTERM)
    while alive(pid):
        assert time.monotonic() - t0 < limit, f"pid {pid} still running {limit} s after SIGTERM"
        time.sleep(0.02)
    return time.monotonic() - t0


def kill_quietly(pid: int) -> None:
    if alive(pid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def mcap_messages(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """(topic, decoded JSON) of a finished recording, with the stock seeking reader."""
    with open(path, "rb") as f:
        return [(ch.topic, json.loads(m.data)) for _s, ch, m in make_reader(f).iter_messages(log_time_order=False)]


@dataclass
class Recorded:
    """What a set of recordings holds, per episode."""

    steps: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    summaries: dict[str, dict[str, Any]] = field(default_factory=dict)
    finals: set[str] = field(default_factory=set)
    decisions: list[dict[str, Any]] = field(default_factory=list)

    def add(self, path: Path) -> None:
        for topic, msg in mcap_messages(path):
            if topic == "/lesc/step":
                self.steps[msg["episode"]].append(int(msg["t"]))
            elif topic == "/lesc/episode":
                self.summaries[msg["episode"]] = msg
            elif topic == "/lesc/final":
                self.finals.add(msg["episode"])
            elif topic == "/lesc/planner":
                self.decisions.append(msg)

    @property
    def n_steps(self) -> int:
        return sum(len(v) for v in self.steps.values())

    def check_complete(self) -> None:
        """Every recorded episode: steps 0..T-1 once each, its summary, its final state."""
        assert set(self.steps) == set(self.summaries), "steps without summary or summary without steps"
        for eid, ts in self.steps.items():
            assert sorted(ts) == list(range(T)), f"{eid}: steps {len(ts)} recorded, not exactly 0..{T - 1}"
            assert self.summaries[eid]["length"] == T
        assert self.finals == set(self.summaries)


def read_recordings(paths: list[Path]) -> Recorded:
    rec = Recorded()
    for p in paths:
        rec.add(p)
    return rec


def actor_log_totals(run_dir: Path, name: str) -> dict[str, int]:
    """boot -> env steps the actor logged at its clean stop (``logs/<name>.log``)."""
    boots, totals = {}, {}
    for line in (run_dir / "logs" / f"{name}.log").read_text().splitlines():
        pid = re.search(r"pid=(\d+)", line)
        if pid and (m := re.search(r"up \(boot (\w+)\)", line)):
            boots[pid.group(1)] = m.group(1)
        elif pid and (m := re.search(r"stopping after (\d+) env steps", line)):
            totals[boots[pid.group(1)]] = int(m.group(1))
    return totals


class Observer:
    """The test's own Zenoh client: latest statuses per process and the ids of inserted episodes."""

    def __init__(self, run: str, endpoint: str) -> None:
        self.tx = ZenohTransport(run, endpoint)
        self._status = self.tx.subscribe("status/**", maxsize=200_000)
        self._pool = self.tx.subscribe("pool/new", maxsize=200_000)
        self.status: dict[str, dict[str, Any]] = {}
        self.inserted: list[str] = []  # learner inserts, in order (every insert is published on pool/new)
        self.pool_blob: bytes | None = None
        self.insert_seqs: set[int] = set()  # the learner's insert counter of each pool/new seen
        self.forged_boots: set[str] = set()  # learner statuses the test forged itself (test d2)

    def pump(self) -> None:
        for m in self._status.poll():  # the test's own bad statuses (test d) arrive here too: skip them
            key = m.key[len("status/") :]
            try:
                if key == "learner/0":
                    st = wire.decode_json(m.payload, wire.LearnerStatus).model_dump(by_alias=True)
                else:
                    st = json.loads(m.payload)
            except ValueError:
                continue
            if isinstance(st, dict) and "schema" in st and st.get("boot") not in self.forged_boots:
                self.status[key] = st
        for m in self._pool.poll():  # (skipping the test's own bad pool/new payloads)
            try:
                header, _arrays = wire.decode_pool(m.payload, D)
            except wire.WireError:
                continue
            self.inserted.append(header.episode)
            self.insert_seqs.add(header.insert_seq)
            self.pool_blob = self.pool_blob or m.payload

    def wait(self, what: str, pred: Callable[[], bool], timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while True:
            self.pump()
            if pred():
                return
            if time.monotonic() > deadline:
                brief = {
                    k: {
                        f: v.get(f)
                        for f in (
                            "phase",
                            "env_steps",
                            "weights_version",
                            "boot",
                            "fallbacks",
                            "counters",
                            "episodes_train",
                        )
                    }
                    for k, v in self.status.items()
                }
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}; statuses {brief}")
            time.sleep(0.1)

    def missed_inserts(self) -> list[int]:
        """Learner inserts (by their counter) this observer never saw: must stay empty, or comparisons
        of ``inserted`` with the recordings say nothing about the cluster."""
        return sorted(set(range(max(self.insert_seqs, default=-1) + 1)) - self.insert_seqs)

    def learner(self) -> dict[str, Any]:
        return self.status.get("learner/0", {})

    def counters(self, key: str) -> dict[str, int]:
        return self.status.get(key, {}).get("counters", {})

    def close(self) -> None:
        self.tx.close(timeout=3.0)


@dataclass
class Cluster:
    proc: subprocess.Popen[bytes]
    run_dir: Path
    run: str
    endpoint: str
    obs: Observer
    t_start: float
    killed: dict[str, Any] = field(default_factory=dict)  # filled by the SIGKILL test

    def pids(self) -> dict[str, int]:
        return json.loads((self.run_dir / "cluster.json").read_text())["pids"]


# ------------------------------------------------------------------------------- the shared cluster
@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    run_dir = tmp_path_factory.mktemp("cluster") / "clu"
    run_dir.mkdir()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    argv = [
        sys.executable,
        "-m",
        "services.cli",
        "train",
        "--env",
        ENV,
        "--actors",
        "2",
        "--max-env-steps",
        "1000000",
        "--seed",
        "0",
        "--run-dir",
        str(run_dir),
        "--router",
        endpoint,
        "--no-progress",
        "--insecure",  # the payload tests below publish as anyone; tests/test_auth.py runs the default, authenticated
        *SETS,
    ]
    out = open(run_dir / "launcher.out", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    # subscribe as soon as the router listens, before any role has connected and sent an episode
    # (opened earlier, the observer's own reconnect backoff of 1, 2, 4 s made it miss the first inserts)
    assert wait_for_listener(endpoint, 60.0), "the cluster's router never listened"
    obs = Observer("clu", endpoint)
    c = Cluster(proc, run_dir, "clu", endpoint, obs, time.monotonic())
    try:
        yield c
    finally:
        pids: list[int] = []
        try:
            pids = list(c.pids().values())
        except (OSError, ValueError):
            pass
        for pid in [proc.pid, *pids]:
            kill_quietly(pid)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
        proc.wait(timeout=10)
        obs.close()
        out.close()


def test_a_cluster_trains_without_gaps(cluster: Cluster) -> None:
    obs = cluster.obs
    cj = cluster.run_dir / "cluster.json"
    obs.wait("cluster.json", cj.exists, 30)
    info = json.loads(cj.read_text())
    assert info["router"] == cluster.endpoint and info["run"] == "clu"
    assert set(info["pids"]) == {"router", "learner", "planner", "actor-0", "actor-1", "evaluator"}
    assert all(alive(pid) for pid in info["pids"].values())

    def trained() -> bool:
        lrn = obs.learner()
        train_steps = lrn.get("env_steps", 0) - lrn.get("env_steps_pretrain", 0)
        return (
            lrn.get("phase") == "train"
            and train_steps >= 1500
            and all(obs.status.get(f"actor/{k}", {}).get("weights_version", -1) > 0 for k in (0, 1))
            and obs.counters("planner/0").get("ok", 0) > 0
        )

    obs.wait("a training cluster: weights at both actors, planner replies", trained, 150)
    lrn = obs.learner()
    assert lrn["env_steps"] - lrn["env_steps_pretrain"] >= 1500, (lrn["env_steps"], lrn["env_steps_pretrain"])
    for name in GAP_COUNTERS:
        assert lrn["counters"].get(name, 0) == 0, (name, lrn["counters"])
    assert lrn["versions"]["actor"] > 0 and lrn["versions"]["phi"] > 0


def _payloads(kind: str, good: bytes) -> dict[str, bytes]:
    """Four bad payloads for one key: garbage, truncated, oversized, wrong schema."""
    return {
        "garbage": b"\xff\xfe\x00garbage\x80" * 20,
        "truncated": good[: max(1, len(good) // 2)],
        "oversized": (b"\xff" * 8 + bytes(2_000_000)) if kind != "json" else b'{"x": "' + b"a" * 2_000_000 + b'"}',
        # blobs: callers pass another message type's valid blob; JSON: a future schema that would
        # stop the run if anybody trusted it
        "wrong_schema": b'{"schema": "Bogus/2", "phase": "done", "stop": true, "cmd": "stop"}',
    }


def test_d_malformed_payloads_are_counted_and_dropped(cluster: Cluster) -> None:
    obs = cluster.obs
    tx = obs.tx
    obs.wait("a pool episode seen", lambda: obs.pool_blob is not None, 30)
    weights_actor = tx.query("weights/actor/latest", b"", timeout=2.0)
    weights_planner = tx.query("weights/planner/latest", b"", timeout=2.0)
    assert weights_actor and weights_planner
    pool_blob = obs.pool_blob
    assert pool_blob is not None
    header = wire.BatchHeader(
        run="clu",
        actor="x",
        boot="b",
        seq=0,
        episode="x-b-0",
        kind="train",
        t0=0,
        n=T,
        final=False,
        weights_version=0,
        phi_version=0,
        env_id=ENV,
        sent_ns=0,
    )
    arrays = {
        k: np.zeros(
            (T, *([D] if k == "obs" else [A] if k == "action" else [2] if k in ("xy", "hl_action") else [])), np.float32
        )
        for k in wire.TRANSITION_FIELDS
        if k != "goal"
    }
    arrays["goal"] = np.zeros(2, np.float32)
    batch = wire.encode_batch(header, arrays)
    summary = wire.encode_json(
        wire.EpisodeSummary(
            run="clu", actor="x", episode="x-b-0", kind="train", length=T, ret=0.0, success=False, final_dist=1.0
        )
    )
    evalres = wire.encode_json(
        wire.EvalResult(
            run="clu",
            evaluator="x",
            env_steps=0,
            weights_version=0,
            episodes=1,
            success_rate=0.0,
            steps=[T],
            final_dist=[1.0],
        )
    )
    learner_keys = {  # FIFO subscriptions: every payload is counted
        "transitions/x": ({**_payloads("blob", batch), "wrong_schema": pool_blob}, "malformed_transitions"),
        "episode/x": ({**_payloads("json", summary), "wrong_schema": evalres}, "malformed_episode"),
        "eval/x": ({**_payloads("json", evalres), "wrong_schema": summary}, "malformed_eval"),
        "control": (_payloads("json", wire.encode_json(wire.Control(cmd="stop"))), "malformed_control"),
    }
    pool_bad = {**_payloads("blob", pool_blob), "wrong_schema": batch}
    before = obs.learner()
    for key, (bad, _counter) in learner_keys.items():
        for payload in bad.values():
            tx.publish(key, payload)
    for payload in pool_bad.values():
        tx.publish("pool/new", payload)
    # planner/select: every bad request gets an ``error`` reply and is counted
    for payload in _payloads("json", summary).values():
        raw = tx.query("planner/select", payload, timeout=5.0)
        assert raw is not None, tx.last_query_error
        assert wire.decode_json(raw, wire.SelectReply).status == "error"
    # newest-only subscriptions (weights, learner status): repeat until each receiver counted one
    newest_only = {
        "weights/actor": list({**_payloads("blob", weights_actor), "wrong_schema": weights_planner}.values()),
        "weights/planner": list({**_payloads("blob", weights_planner), "wrong_schema": weights_actor}.values()),
        "status/learner/0": list(_payloads("json", wire.encode_json(wire.Control(cmd="stop"))).values()),
    }
    expect_learner = {counter: len(bad) for bad, counter in learner_keys.values()}
    receivers = ("actor/0", "actor/1", "evaluator/0")

    def all_counted() -> bool:
        ok = all(obs.counters("learner/0").get(k, 0) >= n for k, n in expect_learner.items())
        pc = obs.counters("planner/0")
        ok &= pc.get("malformed_pool", 0) >= 4 and pc.get("malformed_select", 0) >= 4
        ok &= pc.get("malformed_weights", 0) >= 1 and pc.get("malformed_control", 0) >= 4
        for r in receivers:
            ac = obs.counters(r)
            ok &= ac.get("malformed_weights", 0) >= 1 and ac.get("malformed_control", 0) >= 4
            ok &= ac.get("malformed_status", 0) >= 1
        return bool(ok)

    # Each bad payload once (the 2 MB ones only once: every receiver copies them), then the small
    # ones again until every receiver has counted one. The learner publishes its status at every
    # pump, so a bad one is the newest only briefly: send those often.
    for key, bad in newest_only.items():
        for payload in bad:
            tx.publish(key, payload)
            time.sleep(0.1)
    small = {key: [b for b in bad if len(b) < 100_000] for key, bad in newest_only.items()}
    deadline, i = time.monotonic() + 60, 0
    while not all_counted():
        assert time.monotonic() < deadline, f"not all counted: { {k: obs.counters(k) for k in obs.status} }"
        # (only where some receiver still lacks one: a flood of bad statuses would hide the real
        # ones from the actors, which then wait on a stale rate limit)
        lacking = {
            c
            for r in (*receivers, "planner/0")
            for c in ("weights", "status")
            if obs.counters(r).get(f"malformed_{c}", 0) < 1 and not (r == "planner/0" and c == "status")
        }
        for key, bad in small.items():
            if key.split("/")[0] in lacking:
                tx.publish(key, bad[i % len(bad)])
        for j in range(25 if "status" in lacking else 0):
            tx.publish("status/learner/0", small["status/learner/0"][j % len(small["status/learner/0"])])
            time.sleep(0.008)
        i += 1
        obs.wait("statuses", lambda: True, 0.3)
    lc = obs.counters("learner/0")
    for counter, n in expect_learner.items():
        assert lc[counter] == n, (counter, lc)  # FIFO + BLOCK + RELIABLE: each one exactly once
    for name in GAP_COUNTERS:
        assert lc.get(name, 0) == 0, (name, lc)
    assert obs.counters("planner/0")["malformed_pool"] == 4
    # ... and everything keeps working
    pids = cluster.pids()
    assert all(alive(pid) for pid in pids.values()), pids
    assert cluster.proc.poll() is None
    steps0 = obs.learner()["env_steps"]
    actor_steps = {k: obs.status[f"actor/{k}"]["env_steps"] for k in (0, 1)}
    obs.wait(
        "learner and actors still making progress",
        lambda: (
            obs.learner()["env_steps"] > max(steps0, before["env_steps"])
            and all(obs.status[f"actor/{k}"]["env_steps"] > actor_steps[k] for k in (0, 1))
        ),
        60,
    )
    arrays_pool = wire.decode_pool(pool_blob, D)[1]
    req = wire.SelectRequest(
        request_id="t",
        actor="test",
        episode="test-0",
        t=0,
        obs=arrays_pool["obs"][0].tolist(),
        xy=arrays_pool["xy"][0].tolist(),
        goal=[0.0, 8.0],
        phi_version=0,
    )
    raw = tx.query("planner/select", wire.encode_json(req), timeout=5.0)
    assert raw is not None and wire.decode_json(raw, wire.SelectReply).status in ("ok", "no_candidates")
    assert obs.learner()["phase"] == "train" and not obs.learner()["stop"]


def test_d2_a_learner_status_of_another_boot_ends_nothing(cluster: Cluster) -> None:
    """issue 35: a forged LearnerStatus (phase done, stop) ended an unauthenticated run as "budget" within
    ≈ 14 s. The supervisor now hands the learner it starts its boot id and accepts only that boot's statuses."""
    obs = cluster.obs
    obs.wait("a learner status", lambda: bool(obs.learner()), 60)
    real = obs.learner()
    forged = wire.LearnerStatus.model_validate(
        {**real, "boot": "forged00", "phase": "done", "stop": True, "env_steps": 10**9})
    obs.forged_boots.add("forged00")
    for _ in range(30):  # 6 s of forgeries, then as long again for the supervisor to act on them
        obs.tx.publish("status/learner/0", wire.encode_json(forged))
        time.sleep(0.2)
    time.sleep(6)
    assert cluster.proc.poll() is None, "a forged learner status stopped the run"
    steps = obs.learner()["env_steps"]
    assert steps < 10**9 and obs.learner()["boot"] == real["boot"]
    obs.wait("the learner training on", lambda: obs.learner()["env_steps"] > steps, 60)


def test_b_sigkilled_actor_rejoins_and_its_recording_survives(cluster: Cluster) -> None:
    obs = cluster.obs
    obs.pump()
    old_pid = cluster.pids()["actor-1"]
    old_boot = obs.status["actor/1"]["boot"]
    # let it finish at least one more episode first, so the .part holds flushed episodes
    n_before = sum(e.startswith(f"actor-1-{old_boot}-") for e in obs.inserted)
    obs.wait(
        "actor-1 finishing an episode",
        lambda: sum(e.startswith(f"actor-1-{old_boot}-") for e in obs.inserted) > n_before,
        30,
    )
    time.sleep(0.05)
    v_kill = obs.learner()["versions"]["actor"]
    steps_kill = obs.learner()["env_steps"]
    os.kill(old_pid, signal.SIGKILL)
    t_kill = time.monotonic()
    obs.wait("the launcher restarting actor-1", lambda: cluster.pids()["actor-1"] != old_pid, 15)
    new_pid = cluster.pids()["actor-1"]

    def rejoined() -> bool:
        st = obs.status.get("actor/1", {})
        return st.get("boot") != old_boot and st.get("weights_version", -1) >= v_kill

    obs.wait("restarted actor-1 with the latest weights", rejoined, 60)
    assert alive(new_pid) and obs.status["actor/1"]["actor"] == "actor-1"
    obs.wait("learner going on", lambda: obs.learner()["env_steps"] > steps_kill, 30)
    assert alive(cluster.pids()["learner"])
    for name in GAP_COUNTERS:
        assert obs.counters("learner/0").get(name, 0) == 0, name

    # the crashed recording: recover every .part of the old boot, then compare with the learner
    rec_dir = cluster.run_dir / "recordings" / "actor-1"
    parts = sorted(rec_dir.glob(f"*_{old_boot}_*.mcap.part"))
    # (no .part only if the kill fell between a 50-episode rotation and the next step)
    if parts:
        r = subprocess.run(
            [sys.executable, "-m", "services.cli", "recover", *map(str, parts)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 0, r.stdout + r.stderr
    assert not list(rec_dir.glob(f"*_{old_boot}_*.mcap.part"))
    files = sorted(rec_dir.glob(f"*_{old_boot}_*.mcap"))
    rec = read_recordings(files)
    rec.check_complete()
    recorded = set(rec.summaries)
    inserted = {e for e in obs.inserted if e.startswith(f"actor-1-{old_boot}-")}
    assert recorded and inserted
    assert not obs.missed_inserts(), f"the observer missed learner inserts {obs.missed_inserts()[:10]}"
    # Every episode the learner got (all were finished) is in the recording and vice versa; the
    # only allowed difference is the one episode the kill may have cut between its last batch
    # and its flush (or between its flush and the socket), i.e. the highest index.
    last = max(int(e.rsplit("-", 1)[1]) for e in recorded | inserted)
    assert {int(e.rsplit("-", 1)[1]) for e in recorded ^ inserted} <= {last}, recorded ^ inserted
    cluster.killed.update(boot=old_boot, files=files, recorded=recorded, t_kill=t_kill)


def test_b2_replay_publish_and_plot(cluster: Cluster) -> None:
    """``lesc replay --publish`` streams the recovered recording into the running learner."""
    from services.recording.replaytools import load_episodes, plot_recordings, publish_recordings

    obs = cluster.obs
    files = cluster.killed["files"]
    episodes, meta = load_episodes(files)
    assert meta["env_id"] == ENV and meta["run"] == "clu"
    n_eps = len(episodes)
    sent = publish_recordings(files, cluster.endpoint, None)
    assert sent == n_eps  # T = 100: one batch per episode
    obs.wait("replayed episodes inserted", lambda: sum(e.startswith("replay0-") for e in obs.inserted) == n_eps, 30)
    for name in GAP_COUNTERS:
        assert obs.counters("learner/0").get(name, 0) == 0, name
    png = plot_recordings(files, cluster.run_dir / "plots" / "replay.png")
    assert png.stat().st_size > 10_000


def test_e_sigterm_each_process_flushes_and_accounts(cluster: Cluster) -> None:
    obs = cluster.obs
    run_dir = cluster.run_dir
    os.kill(cluster.proc.pid, signal.SIGSTOP)  # no restarts, no cascade: we signal each child ourselves
    pids = cluster.pids()
    timings = {}
    for name in ("actor-0", "actor-1", "evaluator"):
        timings[name] = sigterm_and_time(pids[name])
    # the learner is still up: it must end up with exactly the episodes the actors recorded
    rec_dirs = {n: run_dir / "recordings" / n for n in ("actor-0", "actor-1", "evaluator-0")}
    for d in rec_dirs.values():
        assert not list(d.glob("*.part")), sorted(p.name for p in d.iterdir())
    actor_files = sorted(rec_dirs["actor-0"].glob("*.mcap")) + sorted(rec_dirs["actor-1"].glob("*.mcap"))
    rec = read_recordings(actor_files)
    rec.check_complete()
    recorded = set(rec.summaries)
    killed = cluster.killed.get("recorded", set())
    killed_boot = cluster.killed.get("boot", "?")

    def learner_has_all() -> bool:
        got = {e for e in obs.inserted if e.startswith("actor-")}
        return recorded - killed <= got

    try:
        obs.wait("the learner inserting the actors' last episodes", learner_has_all, 30)
    except AssertionError as exc:
        missing = sorted(recorded - killed - {e for e in obs.inserted if e.startswith("actor-")})
        raise AssertionError(f"never inserted: {missing}; missed by the observer: {obs.missed_inserts()[:10]}; "
                             f"{exc}") from None
    assert not obs.missed_inserts(), f"the observer missed learner inserts {obs.missed_inserts()[:10]}"
    time.sleep(0.5)
    obs.pump()
    got = {e for e in obs.inserted if e.startswith("actor-")}
    assert len(obs.inserted) == len(set(obs.inserted)), "an episode inserted twice"
    extra = {e for e in got - recorded if f"-{killed_boot}-" not in e}
    assert not extra, f"the learner holds episodes no recording has: {sorted(extra)[:5]}"
    # the steps in the recordings are exactly the steps each (cleanly stopped) actor took
    for name in ("actor-0", "actor-1"):
        totals = actor_log_totals(run_dir, name)
        for boot, n in totals.items():
            eps = [e for e in rec.steps if e.startswith(f"{name}-{boot}-")]
            assert sum(len(rec.steps[e]) for e in eps) == n, (name, boot, n)
            assert sum(rec.summaries[e]["length"] for e in eps) == n
        assert len(totals) == 1, totals  # the SIGKILLed boot of actor-1 never logged a stop
    lrn = obs.learner()
    replayed = sum(e.startswith("replay") for e in obs.inserted)
    assert lrn["env_steps"] == T * (len(got) + replayed), (lrn["env_steps"], len(got), replayed)
    for name in GAP_COUNTERS:
        assert lrn["counters"].get(name, 0) == 0, name
    # planner replies were used, and weight versions reached the actors (recorded per step)
    assert any((d.get("reply") or {}).get("status") == "ok" for d in rec.decisions)
    assert any(s.get("sources", {}).get("explore", 0) > 0 for s in rec.summaries.values())
    assert max(s["weights_version"] for s in rec.summaries.values()) > 0

    t_sigterm = time.time()
    timings["planner"] = sigterm_and_time(pids["planner"])
    timings["learner"] = sigterm_and_time(pids["learner"])
    timings["router"] = sigterm_and_time(pids["router"])
    ckpt_root = run_dir / "checkpoints"
    latest = ckpt_root / (ckpt_root / "latest").read_text().strip()
    state = json.loads((latest / "state.json").read_text())
    assert (latest / "model.safetensors").exists() and latest.stat().st_mtime >= t_sigterm - 1
    assert state["env_steps"] == lrn["env_steps"], (state["env_steps"], lrn["env_steps"])
    for name in GAP_COUNTERS[:-1]:
        assert state["counters"].get(name, 0) == 0, name
    assert state["counters"]["malformed_transitions"] == 4
    eval_files = sorted(rec_dirs["evaluator-0"].glob("*.mcap"))
    assert eval_files and all(mcap_messages(f) is not None for f in eval_files)
    # the launcher itself: SIGTERM while stopped, then continue; it exits cleanly
    os.kill(cluster.proc.pid, signal.SIGTERM)
    os.kill(cluster.proc.pid, signal.SIGCONT)
    assert cluster.proc.wait(timeout=20) == 0
    assert all(t < 10.0 for t in timings.values()), timings
    assert not any(p.name.endswith(".part") for p in (run_dir / "recordings").rglob("*"))


# ---------------------------------------------------------------------------------- planner absent
def test_c_planner_absent_actors_fall_back(tmp_path: Path) -> None:
    """Router + learner + 1 actor, no planner: the actor keeps training on policy/random subgoals
    and counts ``no_reply`` fallbacks (status and episode summaries)."""
    run_dir = tmp_path / "nop"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--connect", endpoint, "--run-dir", str(run_dir), "--env", ENV, *SETS, "--set", "run=nop"]
    cli = [sys.executable, "-m", "services.cli"]
    logs = []
    procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(name: str, argv: list[str]) -> None:
        out = open(tmp_path / f"{name}.out", "wb")  # noqa: SIM115 - closed below
        logs.append(out)
        procs[name] = subprocess.Popen(argv, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)

    start("router", [*cli, "router", "--listen", endpoint])
    obs = Observer("nop", endpoint)
    try:
        start("learner", [*cli, "learner", *common])
        start("actor", [*cli, "actor", *common, "--actor-id", "0"])

        def fell_back() -> bool:
            st = obs.status.get("actor/0", {})
            return st.get("fallbacks", {}).get("no_reply", 0) >= 3 and obs.learner().get("episodes_train", 0) >= 3

        obs.wait("no_reply fallbacks", fell_back, 150)
        st = obs.status["actor/0"]
        steps = st["env_steps"]
        assert set(st["fallbacks"]) <= {"no_reply", "timeout"}
        obs.wait("the actor still running", lambda: obs.status["actor/0"]["env_steps"] > steps, 30)
        assert obs.status["actor/0"]["weights_version"] > 0
        for name in GAP_COUNTERS:
            assert obs.counters("learner/0").get(name, 0) == 0, name
        for name in ("actor", "learner", "router"):
            assert procs[name].poll() is None, name
            sigterm_and_time(procs[name].pid)
            assert procs[name].wait(timeout=5) == 0, name
        rec = read_recordings(sorted((run_dir / "recordings" / "actor-0").glob("*.mcap")))
        rec.check_complete()
        train = [s for s in rec.summaries.values() if s["kind"] == "train"]
        assert train and sum(s["fallbacks"].get("no_reply", 0) for s in train) >= 3
        assert all(s["sources"].get("explore", 0) == 0 for s in train)
        assert sum(Counter(s["sources"]).get("fallback", 0) for s in train) == sum(
            sum(s["fallbacks"].values()) for s in train
        )
        assert (run_dir / "checkpoints" / "latest").exists()
    finally:
        for p in procs.values():
            kill_quietly(p.pid)
            p.wait(timeout=10)
        obs.close()
        for f in logs:
            f.close()


def test_restart_budget_counts_a_window_not_a_lifetime(tmp_path: Path) -> None:
    """A learner that crashes now and then over a long run keeps being restarted; one that dies at every
    start is given up after the budget (here 3 restarts within the window)."""
    from services.run.cluster import RESTART_WINDOW_S, Child

    child = Child("learner", ["true"], tmp_path / "x.out")
    now = time.monotonic()
    child.restart_times = [now - 3 * RESTART_WINDOW_S, now - 2 * RESTART_WINDOW_S, now - 1.5 * RESTART_WINDOW_S]
    assert child.may_restart(3)  # three old crashes do not count
    child.restart_times += [now - 10, now - 5]
    assert child.may_restart(3)
    child.restart_times.append(now - 1)
    assert not child.may_restart(3)  # three in the window: a crash loop


def test_cluster_file_is_never_seen_half_written(tmp_path: Path) -> None:
    """A reader polling ``cluster.json`` while the launcher rewrites it (a role restarted) reads the old or the
    new pids, never an empty or truncated file (once seen in CI: ``JSONDecodeError`` in the SIGKILL test)."""
    import threading

    from services.run.cluster import write_cluster_file

    cluster = {"router": "tcp/127.0.0.1:1", "run": "r", "pids": {f"actor-{i}": i for i in range(64)}}
    write_cluster_file(tmp_path, cluster)
    stop, seen, bad = threading.Event(), set(), []

    def read() -> None:
        while not stop.is_set():
            text = (tmp_path / "cluster.json").read_text()
            try:
                seen.add(json.loads(text)["pids"]["actor-0"])
            except json.JSONDecodeError:
                bad.append(text)

    reader = threading.Thread(target=read)
    reader.start()
    for n in range(2000):
        cluster["pids"]["actor-0"] = n
        write_cluster_file(tmp_path, cluster)
    stop.set()
    reader.join()
    assert not bad, f"{len(bad)} partial reads, e.g. {bad[0][:40]!r}"
    assert len(seen) > 1 and not list(tmp_path.glob(".cluster.json.tmp*"))
