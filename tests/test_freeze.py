"""HESS's early stop as an option (``freeze``, docs/algorithm.md §4 pitfall 20).

Once the mean of the last ``freeze.window`` evaluations reaches ``freeze.success``: no more φ rounds and no
more π_l updates (in the learner, and in a split low learner), π_h, V and RND go on, the rate limit follows
π_h, actors act with π_l's mean in training, and a checkpoint keeps the state. Off by default."""

from __future__ import annotations

import numpy as np
import pytest

from lesc_core.config import RunConfig
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.roles.low_learner import LowLearner
from lesc_core.wire import messages as wire
from lesc_core.wire.transport import InMemoryTransport
from tests.test_roles import make_cfg

FREEZE = ["freeze.success=0.9", "freeze.window=2", "utd.profile=paper", "high.min_transitions=1"]


def publish_eval(tx: InMemoryTransport, cfg: RunConfig, rate: float, env_steps: int, run: str | None = None,
                 purpose: str = "validation") -> None:
    result = wire.EvalResult(run=run or cfg.run, evaluator="evaluator-0", env_steps=env_steps, weights_version=1,
                             episodes=2, success_rate=rate, steps=[10, 10], final_dist=[0.1, 0.1], purpose=purpose)
    tx.publish("eval/evaluator-0", wire.encode_json(result))


def to_training(cfg: RunConfig, episodes: int = 4, lines: list[dict] | None = None
                ) -> tuple[InMemoryTransport, Learner, Actor]:
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True, metrics=None if lines is None else lines.append)
    actor = Actor(cfg, tx, "actor-0", 0)
    while learner.core.episodes_train < episodes:
        actor.run_episode()
        learner.pump()
    return tx, learner, actor


def test_the_window_mean_freezes_phi_and_the_low_level_and_the_rest_goes_on() -> None:
    cfg = make_cfg(*FREEZE)
    lines: list[dict] = []
    tx, learner, actor = to_training(cfg, lines=lines)
    publish_eval(tx, cfg, 0.8, learner.env_steps)
    publish_eval(tx, cfg, 0.9, learner.env_steps)  # mean 0.85 < 0.9
    learner.pump()
    assert not learner.core.low_frozen and not learner.status().low_frozen
    publish_eval(tx, cfg, 1.0, learner.env_steps)  # the last two: mean 0.95
    learner.pump()
    assert learner.core.low_frozen and learner.status().low_frozen
    assert [e["validation"] for e in lines if e.get("event") == "freeze"] == [[0.9, 1.0]]
    before, n_lines = dict(learner.updates), len(lines)
    phi_version = learner.core.versions["phi"]
    deterministic: list[bool] = []
    act = actor.lo_pi.act

    def spy(x: np.ndarray, det: bool, rng: np.random.Generator | None = None) -> np.ndarray:
        deterministic.append(det)
        return act(x, det, rng)

    actor.lo_pi.act = spy  # type: ignore[method-assign]
    for _ in range(4):  # phi.round_interval = 2: two rounds would have been due
        actor.run_episode()
        learner.pump()
    assert learner.updates["low"] == before["low"] and learner.updates["phi"] == before["phi"]
    assert learner.core.versions["phi"] == phi_version
    assert learner.updates["high"] > before.get("high", 0) and learner.updates["v"] > before["v"]
    assert learner.updates["rnd"] > before["rnd"]
    assert deterministic and all(deterministic)  # π_l's mean in training once frozen
    for _ in range(40):  # the learner's lines go on, paced by π_h (about one per 1,000 env steps)
        if any("high_q_loss" in e for e in lines[n_lines:]):
            break
        actor.run_episode()
        learner.pump()
    assert any("high_q_loss" in e and "updates_high" in e for e in lines[n_lines:])
    st = learner.status()  # paced by π_h now: the low level's frozen count must not hold actors back
    assert st.env_steps_allowed > st.env_steps
    assert st.idle_reason == "waiting for env steps (no update owed)"


def test_reported_evaluations_never_freeze_and_are_logged_apart() -> None:
    cfg = make_cfg(*FREEZE)
    lines: list[dict] = []
    tx, learner, _actor = to_training(cfg, episodes=1, lines=lines)
    for _ in range(4):
        publish_eval(tx, cfg, 1.0, learner.env_steps, purpose="report")
    learner.pump()
    assert not learner.core.low_frozen and list(learner.core.evals) == [] and learner.core.wants_validation
    assert [e["eval"] for e in lines if e.get("role") == "evaluator"] == ["report"] * 4
    assert all("eval_success_rate" in e and "validation_success_rate" not in e for e in lines if e.get("eval"))
    publish_eval(tx, cfg, 1.0, learner.env_steps)
    publish_eval(tx, cfg, 1.0, learner.env_steps)
    learner.pump()
    assert learner.core.low_frozen and not learner.core.wants_validation
    assert [e["eval"] for e in lines if e.get("role") == "evaluator"][-2:] == ["validation"] * 2


def test_validation_and_reported_episodes_use_disjoint_seeds() -> None:
    with pytest.raises(ValueError, match="overlap the reported"):
        make_cfg(*FREEZE, "eval.episodes=50", "freeze.seed_offset=100040")
    cfg = make_cfg(*FREEZE, "eval.episodes=50")
    assert cfg.freeze.seed_offset >= cfg.eval.seed_offset + cfg.eval.episodes


def test_off_by_default_and_foreign_evaluations_do_not_count() -> None:
    cfg = make_cfg("utd.profile=paper")
    assert cfg.freeze.success is None
    tx, learner, _actor = to_training(cfg, episodes=1)
    for _ in range(6):
        publish_eval(tx, cfg, 1.0, learner.env_steps)
    learner.pump()
    assert not learner.core.low_frozen
    cfg = make_cfg(*FREEZE)
    tx, learner, _actor = to_training(cfg, episodes=1)
    publish_eval(tx, cfg, 1.0, learner.env_steps, run="another-run")
    publish_eval(tx, cfg, 1.0, learner.env_steps, run="another-run")
    learner.pump()
    assert not learner.core.low_frozen and learner.counters["malformed_eval"] == 2


def test_evaluations_before_the_train_phase_stay_out_of_the_window() -> None:
    cfg = make_cfg(*FREEZE)
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    assert learner.phase == "collect"
    publish_eval(tx, cfg, 1.0, 0)  # an evaluation of the untrained policies, during pretraining
    learner.pump()
    assert list(learner.core.evals) == []
    actor = Actor(cfg, tx, "actor-0", 0)
    while learner.core.episodes_train < 1:
        actor.run_episode()
        learner.pump()
    publish_eval(tx, cfg, 1.0, learner.env_steps)  # one train-phase evaluation: the window (2) is not full
    learner.pump()
    assert list(learner.core.evals) == [1.0] and not learner.core.low_frozen
    publish_eval(tx, cfg, 0.9, learner.env_steps)
    learner.pump()
    assert learner.core.low_frozen


def test_an_evaluation_from_before_a_resume_is_counted_and_dropped() -> None:
    """An evaluator that measured the weights of a learner that died after its newest checkpoint reports more env
    steps than the resumed learner has: neither the metrics nor the freeze window take it."""
    cfg = make_cfg(*FREEZE)
    lines: list[dict] = []
    tx, learner, _actor = to_training(cfg, episodes=1, lines=lines)
    publish_eval(tx, cfg, 1.0, learner.env_steps + 5000)
    publish_eval(tx, cfg, 1.0, learner.env_steps + 5000)
    learner.pump()
    assert learner.counters["eval_from_before_resume"] == 2
    assert list(learner.core.evals) == [] and not any("validation_success_rate" in e for e in lines)
    publish_eval(tx, cfg, 0.5, learner.env_steps)
    learner.pump()
    assert list(learner.core.evals) == [0.5]
    assert [e["validation_success_rate"] for e in lines if "validation_success_rate" in e] == [0.5]


def test_a_checkpoint_keeps_the_freeze_and_the_evaluations_seen() -> None:
    cfg = make_cfg(*FREEZE)
    tx, learner, _actor = to_training(cfg, episodes=1)
    publish_eval(tx, cfg, 0.95, learner.env_steps)
    learner.pump()
    tensors, state = learner.state_dict()
    again = Learner(cfg, InMemoryTransport(), serial=True)
    again.load_state_dict(tensors, state, with_buffer=False)
    assert list(again.core.evals) == [0.95] and not again.core.low_frozen
    publish_eval(tx, cfg, 0.95, learner.env_steps)
    learner.pump()
    tensors, state = learner.state_dict()
    again = Learner(cfg, InMemoryTransport(), serial=True)
    again.load_state_dict(tensors, state, with_buffer=False)
    assert again.core.low_frozen and again.status().low_frozen
    del state["freeze"]  # a checkpoint from before the option
    older = Learner(cfg, InMemoryTransport(), serial=True)
    older.load_state_dict(tensors, state, with_buffer=False)
    assert not older.core.low_frozen and not older.core.evals


def test_a_resume_under_a_smaller_window_freezes_at_once_if_it_is_met() -> None:
    """A fork with ``freeze.window`` lowered (``--force``) freezes at the resume when the newest evaluations
    already meet it, as the run would have at that evaluation; a window not met stays unfrozen."""
    cfg = make_cfg(*FREEZE)
    lines: list[dict] = []
    tx, learner, _actor = to_training(cfg, episodes=1, lines=lines)
    for rate in (0.6, 1.0):  # mean 0.8 over the window of 2: not frozen
        publish_eval(tx, cfg, rate, learner.env_steps)
    learner.pump()
    assert not learner.core.low_frozen
    tensors, state = learner.state_dict()
    again = Learner(cfg, InMemoryTransport(), serial=True)
    again.load_state_dict(tensors, state, with_buffer=False)
    assert not again.core.low_frozen  # the same window: nothing new
    forked: list[dict] = []
    one = make_cfg(*FREEZE, "freeze.window=1")
    fork = Learner(one, InMemoryTransport(), serial=True, metrics=forked.append)
    fork.load_state_dict(tensors, state, with_buffer=False)
    assert fork.core.low_frozen and list(fork.core.evals) == [1.0]
    assert [e["validation"] for e in forked if e.get("event") == "freeze"] == [[1.0]]
    strict = make_cfg("freeze.success=0.95", "freeze.window=1", *FREEZE[2:])
    kept = Learner(strict, InMemoryTransport(), serial=True)
    state["freeze"]["validation"] = [0.9]
    kept.load_state_dict(tensors, state, with_buffer=False)
    assert not kept.core.low_frozen


def test_a_split_low_learner_stops_when_the_main_learner_freezes() -> None:
    cfg = make_cfg(*FREEZE, "system.learner_split=true", "system.actor_weights_every_s=0",
                   "system.planner_weights_every_s=0")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=False)
    low = LowLearner(cfg, tx)
    actor = Actor(cfg, tx, "actor-0", 0)
    while learner.core.episodes_train < 2 or low.updates_low == 0:
        actor.run_episode()
        learner.pump(max_slices=1000)
        for _ in range(20):
            low.pump()
    publish_eval(tx, cfg, 1.0, learner.env_steps)
    publish_eval(tx, cfg, 1.0, learner.env_steps)
    learner.pump(max_slices=1000)
    assert learner.core.low_frozen
    low.pump()
    paid = low.updates_low
    for _ in range(3):
        actor.run_episode()
        learner.pump(max_slices=1000)
        for _ in range(20):
            low.pump()
    assert low.updates_low == paid and low.owed() == 0
    st = learner.status()  # no longer waits on the low learner's covered steps
    assert st.env_steps_allowed > st.env_steps


@pytest.mark.parametrize("bad", ["freeze.success=0", "freeze.success=1.5", "freeze.window=0"])
def test_bad_freeze_settings_fail_at_start_up(bad: str) -> None:
    with pytest.raises(Exception, match="freeze"):
        make_cfg(bad)
