"""Hostile and broken input never crashes or hangs a role (issue 10, part 1): deeply nested JSON in every
decoder and on every key a role receives is counted and dropped, and a role whose loop raises exits
non-zero at once although its zenoh session is open."""

from __future__ import annotations

import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from lesc_core.roles.learner import Learner
from lesc_core.roles.planner import Planner
from lesc_core.wire import messages as wire
from lesc_core.wire.transport import InMemoryTransport
from services.run.cluster import free_port
from tests.test_roles import make_cfg

ROOT = Path(__file__).resolve().parents[1]
NESTED = b"[" * 3000 + b"]" * 3000  # 6 KB, 3000 deep


def nested_safetensors() -> bytes:
    header = b'{"__metadata__": {"run": "run", "x": "' + b"[" * 3000 + b'"}}'
    return struct.pack("<Q", len(header)) + header


def test_decoders_refuse_deep_nesting_before_parsing() -> None:
    with pytest.raises(wire.WireError, match="nested 3000 deep"):
        wire.decode_json(NESTED, wire.LearnerStatus)
    with pytest.raises(wire.WireError, match="nested"):
        wire.loads_bounded(NESTED)
    with pytest.raises(wire.WireError, match="nested"):
        wire.read_metadata(nested_safetensors())
    with pytest.raises(wire.WireError, match="exceeds"):
        wire.loads_bounded(b" " * (wire.MAX_JSON_BYTES + 1))
    assert wire.loads_bounded(b'{"a": [[1]], "s": "[[["}') == {"a": [[1]], "s": "[[["}


def test_nested_payloads_on_every_learner_and_planner_key_are_counted() -> None:
    cfg = make_cfg()
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    planner = Planner(cfg, tx)
    for key in ("transitions/actor-0", "episode/actor-0", "eval/evaluator-0"):
        tx.publish(key, NESTED)
        tx.publish(key, nested_safetensors())
    learner.pump()
    counted = {k: v for k, v in learner.counters.items() if k.startswith("malformed_")}
    assert counted == {"malformed_transitions": 2, "malformed_episode": 2, "malformed_eval": 2}
    for payload in (NESTED, nested_safetensors()):
        assert planner.add_pool_episode(payload) is False
        assert planner.load_weights(payload) is False
        reply = wire.decode_json(planner.handle(payload), wire.SelectReply)
        assert reply.status == "error"
    assert planner.counters["malformed_pool"] == 2 and planner.counters["malformed_select"] == 2


RAISES = textwrap.dedent("""
    import sys
    from services.run.processes import exit_on_error
    from services.transport.zenoh_transport import ZenohTransport

    def role() -> int:
        tx = ZenohTransport("run", sys.argv[1])
        tx.subscribe("transitions/*")
        tx.declare_alive("actor", "9")
        raise RuntimeError("boom")

    exit_on_error("actor", role)
""")


def test_a_role_that_raises_exits_nonzero_at_once() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "services.cli", "router", "--listen", endpoint], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, "-c", RAISES, endpoint], cwd=ROOT, capture_output=True, text=True,
                              timeout=30)
        assert proc.returncode == 1 and "RuntimeError: boom" in proc.stderr
        assert time.monotonic() - t0 < 15.0  # interpreter + zenoh start-up included; the exit itself is immediate
    finally:
        router.terminate()
        router.wait(timeout=10)


def _forge(arrays_update: dict, header_kw: dict | None = None) -> bytes:
    """A batch of actor-0 encoded with safetensors directly, so encode_batch's own casting is bypassed."""
    from tests.test_wire import batch_arrays, batch_header

    arrays = {**batch_arrays(), **arrays_update}
    return wire.encode_arrays(arrays, batch_header(**(header_kw or {})))


@pytest.mark.parametrize(("update", "match"), [
    ({"obs": np.full((10, 6), 1e30, np.float32)}, "absurd magnitudes in TransitionBatch field"),
    ({"reward": np.full(10, -1e6, np.float32)}, "absurd magnitudes"),
    ({"obs": np.zeros((10, 6), np.float64)}, "obs is float64"),
    ({"hl_source": np.full(10, 200, np.uint8)}, "hl_source outside"),
])
def test_batches_with_absurd_values_or_wrong_dtypes_are_refused(update: dict, match: str) -> None:
    with pytest.raises(wire.WireError, match=match):
        wire.decode_batch(_forge(update), 6, 2)


def test_a_batch_under_another_actors_key_is_counted() -> None:
    from tests.test_wire import batch_arrays, batch_header

    learner = Learner(make_cfg(), tx := InMemoryTransport(), serial=True)
    tx.publish("transitions/actor-7", wire.encode_batch(batch_header(t0=0), batch_arrays()))
    learner.pump()
    assert learner.counters["malformed_transitions"] == 1 and learner.core.env_steps_received == 0


def test_non_finite_losses_are_skipped_and_poisoned_weights_never_published() -> None:
    import torch

    from lesc_core.agent.sac import SAC, SACConfig

    sac = SAC(4, -np.ones(2), np.ones(2), SACConfig(hidden=(8,), batch_size=4))
    batch = {"obs": np.zeros((4, 4), np.float32), "action": np.zeros((4, 2), np.float32),
             "reward": np.full(4, np.nan, np.float32), "next_obs": np.zeros((4, 4), np.float32),
             "mask": np.ones(4, np.float32)}
    before = {k: v.clone() for k, v in sac.critic.state_dict().items()}
    assert sac.update(batch) == {"skipped_nonfinite": 1.0} and sac.skipped_nonfinite == 1
    for k, v in sac.critic.state_dict().items():
        assert torch.equal(v, before[k])

    cfg = make_cfg("explore.hl_warmup_episodes=0")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    sub = tx.subscribe("weights/actor")
    with torch.no_grad():
        learner.core.high.actor.net[0].weight[0, 0] = float("nan")
    learner._publish_weights(force=True)  # noqa: SLF001 - the publish path itself is under test
    assert not sub.poll() and learner.counters["nonfinite_bundle_actor"] == 1
    assert not learner.core.weights_finite()


def test_forged_or_replayed_seqs_drop_only_themselves() -> None:
    """issue 10: one forged seq per episode destroyed every real episode; now only the forgery goes."""
    from tests.test_roles import Forwarder

    cfg = make_cfg("pretrain.episodes=10", "system.batch_steps=10")  # five batches per episode
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    fwd = Forwarder(cfg, tx)
    real = []
    for _ in range(4):
        fwd.actor.run_episode()
        real.append([m.payload for m in fwd.sub.poll()])
    forged = real[0][1]  # a genuine batch of the same stream, its seq rewritten far ahead
    h, arrays = wire.decode_batch(forged, 6, 2)
    far = wire.encode_batch(h.model_copy(update={"seq": 10_000}), {**arrays})
    for k, episode in enumerate(real):
        for j, payload in enumerate(episode):
            tx.publish("transitions/actor-0", payload)
            if j == 2:
                tx.publish("transitions/actor-0", far if k % 2 == 0 else real[0][0])  # ahead, or a replay
        learner.pump()
    assert learner.replay.n_episodes == 4 and learner.counters["seq_gaps"] == 0
    assert learner.counters["batches_out_of_line"] == 2 and learner.counters["batches_replayed"] == 2
    # issue 35: a replayed copy adds nothing to what the actor is told arrived (a flood of copies inflated it)
    # (the two out-of-line batches did arrive and count; the two copies do not)
    assert learner.core.env_steps_received == learner.env_steps + 2 * h.n


def test_a_held_batch_of_a_quiet_stream_is_taken_as_a_gap() -> None:
    """The jump-ahead hold must not wait forever: a rate-limited actor sends no next batch to confirm it."""
    from collections import Counter

    from lesc_core.roles.assembly import EpisodeAssembler
    from tests.test_wire import batch_arrays, batch_header

    counters: Counter[str] = Counter()
    asm = EpisodeAssembler(10, counters, hold_s=1.0)
    assert asm.feed(batch_header(seq=0, t0=0, final=True, episode="e0"), batch_arrays(final=True), 0.0)
    assert asm.feed(batch_header(seq=2, t0=0, final=True, episode="e2"), batch_arrays(final=True), 0.1) == []
    assert asm.drop_stale(0.5) == []  # still held
    done = asm.drop_stale(1.2)
    assert [eid for eid, _ep in done] == ["e2"] and counters["seq_gaps"] == 1 and counters["batches_lost"] == 1


def test_one_streams_batches_never_touch_another_streams_episode() -> None:
    """issue 35: an episode belongs to the stream (actor, boot) that began it. A second sender using the same
    episode id (a forger, or an old process of the same actor) with batches out of order for the real episode
    used to delete it (``batches_out_of_order``); now each stream assembles only its own."""
    from collections import Counter

    from lesc_core.roles.assembly import EpisodeAssembler
    from tests.test_wire import batch_arrays, batch_header

    counters: Counter[str] = Counter()
    asm = EpisodeAssembler(20, counters)
    real = dict(boot="real", episode="actor-0-real-0", n=10)
    other = dict(boot="forged", episode="actor-0-real-0", n=10)
    first, last = batch_arrays(seed=1), batch_arrays(final=True, seed=2)
    assert asm.feed(batch_header(seq=0, t0=0, **real), first, 0.0) == []
    assert asm.feed(batch_header(seq=0, t0=0, **other), batch_arrays(seed=3), 0.1) == []  # its own episode
    assert asm.feed(batch_header(seq=1, t0=0, **other), batch_arrays(seed=4), 0.2) == []  # out of order: its own
    done = asm.feed(batch_header(seq=1, t0=10, final=True, **real), last, 0.3)
    assert [eid for eid, _ep in done] == ["actor-0-real-0"]
    np.testing.assert_array_equal(done[0][1].action, np.concatenate([first["action"], last["action"]]))
    assert counters["batches_out_of_order"] == 1 and counters["seq_gaps"] == 0


def test_a_weights_version_no_learner_announced_is_refused_and_counted() -> None:
    """issue 35: a bundle with the learner's real boot and hash at version 10⁹ pinned the actors to it (genuine
    bundles were then old by comparison). An actor now refuses a version far past the one its learner's status
    names, counts it, and goes on taking the genuine ones."""
    from lesc_core.roles.actor import MAX_UNANNOUNCED_VERSIONS, Actor

    cfg = make_cfg()
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=False)
    actor = Actor(cfg, tx, "actor-0", 0)
    genuine = learner.pack_bundle("actor")
    assert genuine is not None
    actor.status = learner.status()  # announces the bundle just packed
    header, tensors = wire.decode_weights(genuine)
    forged = wire.encode_weights(header.model_copy(update={"version": 10**9}), tensors)
    assert not actor.load_weights(forged) and actor.counters["unannounced_weights"] == 1
    assert actor.load_weights(genuine) and actor.weights_version == header.version
    near = wire.encode_weights(header.model_copy(update={"version": header.version + MAX_UNANNOUNCED_VERSIONS}),
                               tensors)  # within what a status at 10 Hz can lag behind
    assert actor.load_weights(near) and actor.counters["unannounced_weights"] == 1
    other_boot = wire.encode_weights(header.model_copy(update={"version": 10**9, "boot": "new"}), tensors)
    assert actor.load_weights(other_boot)  # a learner no status has named yet (a restart) is not refused


def test_the_supervisor_takes_only_its_learners_boot() -> None:
    """issue 35: the supervisor's view of the run (which decides its stop) takes the learner's status only from the
    boot it handed the learner it started; another boot's status, a forged "done" among them, is counted."""
    from services.run.board import StatusBoard

    tx = InMemoryTransport()
    learner = Learner(make_cfg(), tx, serial=False, boot="b00t0001")
    real = learner.status()
    forged = real.model_copy(update={"boot": "forged00", "phase": "done", "stop": True, "env_steps": 10**9})
    board = StatusBoard(tx.subscribe("status/**"), learner_boot=lambda: "b00t0001")
    unchecked = StatusBoard(tx.subscribe("status/**"))  # a supervisor that started no learner checks nothing
    for msg in (real, forged, forged):
        tx.publish("status/learner/0", wire.encode_json(msg))
    assert board.poll()["phase"] == real.phase != "done" and board.refused["learner_status_other_boot"] == 2
    assert unchecked.poll()["phase"] == "done"


def test_an_actor_obeys_a_stop_only_from_the_learner_whose_weights_it_runs() -> None:
    """issue 35: a forged status with ``stop`` ended the actors of an unauthenticated run."""
    from lesc_core.roles.actor import Actor

    cfg = make_cfg()
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=False, boot="b00t0001")
    actor = Actor(cfg, tx, "actor-0", 0)
    stop = learner.status().model_copy(update={"stop": True, "phase": "done"})
    actor.status = stop.model_copy(update={"boot": "forged00"})
    assert actor.told_to_stop()  # no weights yet: any status of this run may end it (as before)
    genuine = learner.pack_bundle("actor")
    assert genuine is not None and actor.load_weights(genuine)
    assert not actor.told_to_stop()
    actor.status = stop
    assert actor.told_to_stop()


def test_a_low_learner_obeys_a_stop_only_from_the_learner_whose_phi_it_follows() -> None:
    """issue 35: the split learner's low learner ended on any status with ``stop``, a forged one too."""
    from lesc_core.roles.low_learner import LowLearner

    cfg = make_cfg("system.learner_split=true")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=False, boot="b00t0001")
    low = LowLearner(cfg, tx)
    stop = learner.status().model_copy(update={"stop": True, "phase": "done"})
    low.main = stop.model_copy(update={"boot": "forged00"})
    assert low.told_to_stop()  # following no learner yet: any status of this run may end it (as before)
    bundle = learner.pack_bundle("planner")
    assert bundle is not None
    low._follow_phi(bundle)  # noqa: SLF001 - the bundle a planner subscription would hand it
    assert not low.told_to_stop()
    low.main = stop
    assert low.told_to_stop()
