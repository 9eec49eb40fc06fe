"""The roles through the in-memory transport (algorithm.md §5.4, §5.5, §5.7, §5.8): the learner survives
malformed payloads and sequence gaps, the planner's warming / error / ok answers, and the actor's
fallbacks when the planner cannot help."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from lesc_core.config import RunConfig, resolve_config
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.roles.planner import Planner
from lesc_core.wire import messages as wire
from lesc_core.wire.transport import InMemoryTransport

T = 50
FAST = [
    f"env_kwargs.max_episode_steps={T}", "pretrain.episodes=2", "phi.round0_steps=20", "value.pretrain_steps=20",
    "phi.round_interval=2", "phi.steps_per_round=20", "value.catchup_steps=10", "explore.hl_warmup_episodes=2",
    "plan.min_pool_episodes=2", "buffer_transitions=10000", "low.hidden=[32,32]", "high.hidden=[32,32]",
    "value.hidden=[32,32]", "rnd.hidden=[32,32]", "plan.n_draw=100", "plan.n_candidates=100",
    "low.batch_size=16", "high.batch_size=16", "value.batch_size=16", "rnd.batch_size=16",
]
ENV = "lesc/PointMaze-v0"
D, A = 6, 2


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """As the trainer does (``torch_threads=1``): tiny nets are slower with more threads."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def make_cfg(*extra: str, env: str = ENV) -> RunConfig:
    return resolve_config({}, [*FAST, *extra], env=env, seed=0)


def request(obs: np.ndarray | None = None, goal: tuple[float, float] = (0.0, 16.0), **kw: Any) -> bytes:
    obs = np.zeros(D, np.float32) if obs is None else obs
    req = wire.SelectRequest(request_id="q-1", actor="test", episode="test-0", t=0, obs=[float(x) for x in obs],
                             xy=[float(obs[0]), float(obs[1])], goal=list(goal), phi_version=0, **kw)
    return wire.encode_json(req)


def reply_of(planner: Planner, payload: bytes) -> wire.SelectReply:
    return wire.decode_json(planner.handle(payload), wire.SelectReply)


class Forwarder:
    """An actor on its own transport; its batches reach the learner only when forwarded."""

    def __init__(self, cfg: RunConfig, target: InMemoryTransport, actor_id: str = "actor-0") -> None:
        self.tx = InMemoryTransport()
        self.sub = self.tx.subscribe("transitions/*")
        self.actor = Actor(cfg, self.tx, actor_id, 0)
        self.target = target

    def episode(self, drop_seqs: frozenset[int] = frozenset()) -> list[int]:
        self.actor.run_episode()
        sent = []
        for msg in self.sub.poll():
            seq = int(wire.read_metadata(msg.payload)["seq"])
            if seq not in drop_seqs:
                self.target.publish(msg.key, msg.payload)
                sent.append(seq)
        return sent


# --------------------------------------------------------------------------- learner: malformed input
def test_learner_counts_and_drops_malformed_payloads() -> None:
    cfg = make_cfg("pretrain.episodes=5")
    tx = InMemoryTransport()
    records: list[dict[str, Any]] = []
    learner = Learner(cfg, tx, metrics=records.append, serial=True)

    # payloads that are valid somewhere else
    ant = Forwarder(make_cfg(env="lesc/AntMaze-v0"), InMemoryTransport())
    ant.actor.run_episode()
    ant_batch = ant.sub.poll()[0].payload  # a batch of another env: D = 29, A = 8
    summary = wire.encode_json(wire.EpisodeSummary(run="r", actor="a", episode="e", kind="train", length=T,
                                                   ret=-1.0, success=False, final_dist=1.0))
    eval_result = wire.encode_json(wire.EvalResult(run="r", evaluator="ev", env_steps=0, weights_version=0,
                                                   episodes=1, success_rate=0.0, steps=[T], final_dist=[1.0]))
    weights = learner._latest.get("actor") or wire.encode_weights(
        wire.WeightsHeader(run="r", bundle="actor", version=1, phi_version=0, env_steps=0, updates=0, created_ns=0,
                           config_hash="x", obs_dim=D, act_dim=A), {"w": np.zeros(3, np.float32)})
    garbage = [b"", b"\x00" * 7, b"garbage", b"\xff" * 300, b"{}", b"null", weights]
    empty_eval = eval_result.replace(b'"steps":[50]', b'"steps":[]').replace(b'"final_dist":[1.0]', b'"final_dist":[]')
    assert empty_eval != eval_result
    per_key = {
        "transitions/actor-0": [*garbage, summary, ant_batch],
        "episode/actor-0": [*garbage, eval_result, ant_batch],
        "eval/evaluator-0": [*garbage, summary, ant_batch, empty_eval],
    }
    for key, payloads in per_key.items():
        for p in payloads:
            tx.publish(key, p)
    learner.pump()  # must not raise
    assert learner.counters["malformed_transitions"] == len(per_key["transitions/actor-0"])
    assert learner.counters["malformed_episode"] == len(per_key["episode/actor-0"])
    assert learner.counters["malformed_eval"] == len(per_key["eval/evaluator-0"])
    assert learner.env_steps == 0 and learner.core.env_steps_received == 0 and learner.replay.n_episodes == 0
    events = [r for r in records if r.get("event") == "malformed"]
    assert sorted(r["key"] for r in events) == sorted(per_key)  # reported once per kind, with the key
    assert all(r["reason"] for r in events)
    # the counters are published, and the learner still works
    st = learner.status()
    assert st.counters["malformed_transitions"] == len(per_key["transitions/actor-0"])
    good = Forwarder(cfg, tx)
    good.episode()
    learner.pump()
    assert learner.replay.n_episodes == 1 and learner.env_steps == T


# --------------------------------------------------------------------------- learner: seq gaps, staleness
def test_seq_gap_drops_the_episode_in_progress() -> None:
    cfg = make_cfg("pretrain.episodes=10", "system.batch_steps=10")  # five batches per episode
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    fwd = Forwarder(cfg, tx)

    assert fwd.episode(drop_seqs=frozenset({2})) == [0, 1, 3, 4]  # a batch lost mid-episode
    learner.pump()
    assert learner.counters["seq_gaps"] == 1 and learner.counters["batches_lost"] == 1
    assert learner.counters["episodes_dropped_gap"] == 1
    assert learner.counters["batches_orphaned"] == 1  # the final batch of the dropped episode
    assert learner.replay.n_episodes == 0 and learner.env_steps == 0
    # every decoded batch counts as received (the rate limit's view of the actor), dropped or not
    assert learner.core.env_steps_received == 40 and learner.core.received_by_actor[fwd.actor.id] == 40

    assert fwd.episode() == [5, 6, 7, 8, 9]  # the next episode is intact
    learner.pump()
    assert learner.replay.n_episodes == 1 and learner.env_steps == T
    assert learner.counters["seq_gaps"] == 1

    assert fwd.episode(drop_seqs=frozenset({14})) == [10, 11, 12, 13]  # the final batch lost
    learner.pump()
    assert learner.replay.n_episodes == 1 and learner.counters["seq_gaps"] == 1  # not yet visible
    assert fwd.episode() == [15, 16, 17, 18, 19]  # the gap shows on the next batch, which starts an episode
    learner.pump()
    assert learner.counters["seq_gaps"] == 2
    assert learner.counters["episodes_dropped_gap"] == 2
    assert learner.replay.n_episodes == 2 and learner.env_steps == 2 * T  # the new episode was kept
    assert learner.status().counters["episodes_dropped_gap"] == 2

    # a restarted actor (new boot, seq from 0) is a new stream, not a gap
    fwd2 = Forwarder(cfg, tx)
    assert fwd2.actor.boot != fwd.actor.boot
    assert fwd2.episode() == [0, 1, 2, 3, 4]
    learner.pump()
    assert learner.counters["seq_gaps"] == 2 and learner.replay.n_episodes == 3


def test_stale_partial_episode_is_dropped() -> None:
    cfg = make_cfg("pretrain.episodes=10", "system.batch_steps=10")
    tx = InMemoryTransport()
    now = [1000.0]
    learner = Learner(cfg, tx, serial=True, clock=lambda: now[0])
    fwd = Forwarder(cfg, tx)
    fwd.episode(drop_seqs=frozenset({2, 3, 4}))  # the actor died after two batches
    learner.pump()
    now[0] += 60.0
    learner.pump()
    assert learner.counters["episodes_dropped_stale"] == 0
    now[0] += 61.0
    learner.pump()
    assert learner.counters["episodes_dropped_stale"] == 1
    assert learner.replay.n_episodes == 0


def test_wrong_length_episode_is_not_stored() -> None:
    cfg = make_cfg("pretrain.episodes=10")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    fwd = Forwarder(make_cfg("pretrain.episodes=10", "env_kwargs.max_episode_steps=40"), tx)  # T = 40 ≠ 50
    fwd.episode()
    learner.pump()
    assert learner.counters["episodes_wrong_length"] == 1 and learner.replay.n_episodes == 0


# --------------------------------------------------------------------------- planner
def test_planner_warming_then_ok() -> None:
    cfg = make_cfg()
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    planner = Planner(cfg, tx)
    planner.serve()
    actor = Actor(cfg, tx, "actor-0", 0)
    learner.publish_status()

    r = reply_of(planner, request())  # no bundle, no pool
    assert r.status == "warming" and r.request_id == "q-1" and r.subgoal is None and r.action is None
    assert r.versions["pool_episodes"] == 0
    assert wire.decode_json(tx.query("planner/select", request()), wire.SelectReply).status == "warming"

    for _ in range(2):  # collect, then fit at the second pump
        assert actor.run_episode().kind == "pretrain"
        learner.pump()
    assert learner.phase == "train" and learner.core.versions["planner"] >= 1

    start = learner.replay.episode(int(learner.replay.all_slots()[0])).obs[0].astype(np.float32)  # a real start
    r = reply_of(planner, request(start, want_candidates=True))
    assert r.status == "ok", r.message
    assert r.request_id == "q-1"
    assert r.subgoal is not None and len(r.subgoal) == 2 and np.isfinite(r.subgoal).all()
    assert r.action is not None and len(r.action) == 2 and np.isfinite(r.action).all()
    phi_s = planner.phi.phi_numpy(start[None])[0]
    np.testing.assert_allclose(np.asarray(r.subgoal), phi_s + np.asarray(r.action), atol=1e-4)
    assert r.alpha is not None and 0.0 <= r.alpha <= 1.0
    assert r.l_sel is not None and len(r.l_sel) == 2
    assert r.n_landmarks >= 1 and r.n_candidates >= 1
    assert r.versions["phi"] == learner.core.versions["phi"] >= 1
    assert r.versions["pool_episodes"] == 2
    assert r.path and r.path[-1]["kind"] == "goal" or not r.path_found
    assert r.candidates is not None and len(r.candidates["phi"]) == r.n_candidates
    assert {"P", "N", "score"} <= set(r.chosen)
    assert planner.counters["warming"] == 2 and planner.counters["ok"] >= 1

    # the actor now explores through the planner without fallbacks
    s = actor.run_episode()
    assert s.kind == "train" and s.sources.get("explore", 0) > 0
    assert sum(s.sources.values()) == 3 and s.fallbacks == {}
    assert s.alpha_mean is not None

    # a planner process that starts late is warming until it catches up (algorithm.md §5.8) ...
    late = Planner(cfg, tx)
    late.refresh_on_query = False
    assert reply_of(late, request(start)).status == "warming"
    late.catch_up()
    late.refresh()
    assert reply_of(late, request(start)).status == "ok"
    # ... while an in-process (serial) planner catches up by itself on its first query
    assert reply_of(Planner(cfg, tx), request(start)).status == "ok"


def test_planner_answers_from_the_old_bundle_while_a_new_one_is_staged() -> None:
    """refresh() builds the caches for a new bundle off the query lock (double buffering): a query that
    arrives meanwhile is answered at once with the previous, consistent (φ, V, N, pool); then the swap."""
    import threading

    cfg = make_cfg()
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    actor = Actor(cfg, tx, "actor-0", 0)
    learner.publish_status()
    for _ in range(2):
        actor.run_episode()
        learner.pump()
    planner = Planner(cfg, tx)
    planner.refresh_on_query = False
    planner.catch_up()
    planner.refresh()
    start = learner.replay.episode(int(learner.replay.all_slots()[0])).obs[0].astype(np.float32)
    old = reply_of(planner, request(start))
    assert old.status == "ok"
    header, tensors = wire.decode_weights(tx.query("weights/planner/latest", b"", timeout=1.0))
    tensors = {k: (v * 1.5 if k.startswith("phi.") else v) for k, v in tensors.items()}  # a different φ
    newer = header.model_copy(update={"version": header.version + 1, "phi_version": header.phi_version + 1})
    tx.publish("weights/planner", wire.encode_weights(newer, tensors))

    entered, release = threading.Event(), threading.Event()
    build = planner._build_arrays

    def slow_build(*args: Any) -> Any:
        entered.set()
        assert release.wait(10.0)
        return build(*args)

    planner._build_arrays = slow_build  # type: ignore[method-assign]
    worker = threading.Thread(target=planner.refresh)
    worker.start()
    assert entered.wait(10.0)
    during = reply_of(planner, request(start))  # would deadlock / time out if the rebuild held the lock
    assert during.status == "ok" and during.versions == old.versions
    release.set()
    worker.join(10.0)
    after = reply_of(planner, request(start))
    assert after.status == "ok" and after.versions["bundle"] == header.version + 1
    assert after.versions["phi"] == header.phi_version + 1
    np.testing.assert_allclose(planner._pool_phi, planner.phi.phi_numpy(planner._pool_obs), atol=1e-5)


def test_planner_warming_with_weights_but_no_pool() -> None:
    cfg = make_cfg("pretrain.episodes=0")  # the learner starts in train and publishes both bundles
    tx = InMemoryTransport()
    planner = Planner(cfg, tx)
    learner = Learner(cfg, tx, serial=True)
    assert learner.phase == "train"
    r = reply_of(planner, request())
    assert r.status == "warming"
    assert r.versions["bundle"] >= 1 and r.versions["pool_episodes"] == 0


@pytest.mark.parametrize(
    "payload",
    [b"", b"garbage", b"\xff\xfe", b"{}", b"[]",
     wire.encode_json(wire.EpisodeSummary(run="r", actor="a", episode="e", kind="train", length=1, ret=0.0,
                                          success=False, final_dist=0.0)),
     b'{"schema": "SelectRequest/1", "request_id": "x"}',
     request().replace(b'"obs":[0.0', b'"obs":[NaN', 1)],
    ids=["empty", "ascii", "not-utf8", "empty-object", "list", "other-message", "missing-fields", "nan-obs"],
)
def test_planner_answers_error_for_garbage(payload: bytes) -> None:
    planner = Planner(make_cfg(), InMemoryTransport())
    r = reply_of(planner, payload)  # never raises
    assert r.status == "error" and r.request_id == "" and r.message
    assert planner.counters["malformed_select"] == 1


def test_planner_answers_error_for_a_wrong_obs_size() -> None:
    cfg = make_cfg()
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    planner = Planner(cfg, tx)
    actor = Actor(cfg, tx, "actor-0", 0)
    learner.publish_status()
    for _ in range(2):
        actor.run_episode()
        learner.pump()
    r = reply_of(planner, request(np.zeros(D + 3, np.float32)))  # decodes, but cannot be planned on
    assert r.status == "error" and r.request_id == "q-1" and "obs" in r.message
    assert planner.counters["errors"] == 1
    assert reply_of(planner, request()).status == "ok"  # and the planner keeps serving


# --------------------------------------------------------------------------- actor fallbacks
@pytest.mark.parametrize(
    ("planner_kind", "reason"),
    [("absent", "no_reply"), ("silent", "no_reply"), ("garbage", "malformed"), ("warming", "warming")],
)
def test_actor_falls_back_and_counts_the_reason(planner_kind: str, reason: str) -> None:
    cfg = make_cfg("pretrain.episodes=0", "explore.p_mode=fixed", "explore.p_fixed=1.0",
                   "explore.hl_warmup_episodes=300")
    tx = InMemoryTransport()
    records: list[dict[str, Any]] = []
    learner = Learner(cfg, tx, metrics=records.append, serial=True)
    if planner_kind == "silent":
        tx.serve("planner/select", lambda _payload: None)
    elif planner_kind == "garbage":
        tx.serve("planner/select", lambda _payload: b"\x00not a reply")
    elif planner_kind == "warming":
        Planner(cfg, tx).serve()  # weights, but no pool
    batches = tx.subscribe("transitions/*")
    actor = Actor(cfg, tx, "actor-0", 0)
    learner.publish_status()

    s = actor.run_episode()
    assert s is not None and s.kind == "train" and learner.core.p == 1.0
    n_decisions = -(-T // cfg.task.c)
    assert s.sources == {"fallback": n_decisions}  # every decision asked (p = 1), none got a subgoal
    assert s.fallbacks == {reason: n_decisions}
    assert actor.fallbacks_total[reason] == n_decisions
    assert s.alpha_mean is None and s.planner_ms_p50 is not None
    hl_source = np.concatenate([wire.decode_batch(m.payload, D, A)[1]["hl_source"] for m in batches.poll()])
    assert hl_source.shape == (T,) and (hl_source == wire.SOURCE_CODES["fallback"]).all()

    learner.pump()
    line = [r for r in records if r.get("role") == "actor"][-1]
    assert line["fallbacks"] == n_decisions and line["explore"] == 0 and line["p"] == 1.0
    # low-level diagnostics: random subgoals in the ±20 box start ≤ 20√2 away; the Point moved from its start
    assert 0 < line["subgoal_dist_start"] <= 20 * np.sqrt(2) + 1e-4 and line["subgoal_dist_end"] >= 0
    assert 0.0 <= line["subgoal_reached"] <= 1.0 and line["max_travel"] > 0
    # progress along the maze: the start's geodesic distance minus the least reached, recomputed here
    field = actor.geodesic_to(learner.replay.episode(0).goal)
    along = field.many(learner.replay.episode(0).xy)
    assert line["maze_progress"] == pytest.approx(along[0] - along.min(), abs=1e-6) and line["maze_progress"] >= 0
    assert learner.replay.n_episodes == 1
