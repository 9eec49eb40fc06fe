"""A resumed serial run repeats the uninterrupted one: the same episodes, decisions and final
weights, whether it stopped at its budget or at a SIGTERM in the middle of an episode.

The learner's own state was always checkpointed; these tests hold the rest to it: the actor's and the
environment's random streams, the planner's networks, versions and stream, the learner's publish cadence,
the φ round's permutation stream, and the next evaluation's step (`services.run.serial._save_roles`).
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest
import torch

from lesc_core.roles.actor import Actor
from services.run.checkpoints import MANIFEST
from services.run.runio import find_checkpoint, load_checkpoint, read_metrics
from services.run.serial import StopRequest, Terminated
from tests.test_trainer import fingerprint, make_cfg, train

# the Ant case runs the campaign's R23 setting: relative egocentric goals, travelled edges (R22), r_min (R23;
# φ spans a fraction of a unit after these runs' 20 round-0 steps, so r_min is scaled down with it)
R23 = ["low.relative_goal=true", "low.egocentric=true", "plan.edges=experienced", "task.r_min=0.05"]


def after(run_dir: Path, steps: int) -> list[tuple[Any, ...]]:
    """Actor and evaluator lines past ``steps``: what the continued run must repeat."""
    return [r for r in fingerprint(read_metrics(run_dir / "metrics.jsonl")) if r[0] != "learner" and r[1] > steps]


def final_tensors(run_dir: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(find_checkpoint(run_dir, "latest"))[0]


def assert_same_tensors(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert a.keys() == b.keys()
    differ = [k for k in a if a[k].shape != b[k].shape or not torch.equal(a[k], b[k])]
    assert not differ, differ


@pytest.mark.parametrize(("env", "extra"), [("lesc/PointMaze-v0", []), ("lesc/AntMaze-v0", R23),
                                            ("PointMaze_UMaze-v3", [])])  # its inner envs' own reset streams
def test_a_run_continued_past_its_budget_repeats_the_uninterrupted_run(tmp_path: Path, env: str,
                                                                       extra: list[str]) -> None:
    full, split = tmp_path / "full", tmp_path / "split"
    train(full, make_cfg(env, steps=600, extra=extra), save_buffer=True)
    train(split, make_cfg(env, steps=300, extra=extra), save_buffer=True)
    train(split, make_cfg(env, steps=600, extra=extra), save_buffer=True, resume="latest")
    lines = after(full, 300)
    assert len([r for r in lines if r[0] == "actor"]) == 6 and any(r[6] > 0 for r in lines if r[0] == "actor")
    assert after(split, 300) == lines  # returns, successes, update counts, exploratory decisions, α, evaluations
    assert_same_tensors(final_tensors(full), final_tensors(split))


def test_a_sigterm_mid_episode_stops_at_its_end_and_the_resume_is_exact(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    full, split = tmp_path / "full", tmp_path / "split"
    train(full, make_cfg(steps=600), save_buffer=True)

    run_episode, calls = Actor.run_episode, []

    def signalled(self: Actor) -> Any:
        calls.append(self.id)
        if calls.count("actor-0") == 5:  # the third training episode: SIGTERM lands while it is being run
            os.kill(os.getpid(), signal.SIGTERM)
        return run_episode(self)

    monkeypatch.setattr(Actor, "run_episode", signalled)
    out = train(split, make_cfg(steps=600), save_buffer=True)
    monkeypatch.undo()
    assert out["interrupted"] and out["env_steps"] == 250  # that episode ended, then the run stopped
    assert load_checkpoint(find_checkpoint(split, "latest"))[1]["serial"]["next_eval"] == 400

    train(split, make_cfg(steps=600), save_buffer=True, resume="latest")
    assert after(split, 250) == after(full, 250)
    assert_same_tensors(final_tensors(full), final_tensors(split))


def test_an_older_checkpoint_still_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A checkpoint without the roles' state (written before checkpoints held them) resumes as before, with a note."""
    train(tmp_path, make_cfg(steps=300), save_buffer=True)
    ckpt = find_checkpoint(tmp_path, "latest")
    state_file = ckpt / "state.json"
    state = json.loads(state_file.read_text())
    del state["serial"], state["phi_rng"]
    state_file.write_text(json.dumps(state))
    (ckpt / MANIFEST).unlink()  # as such a checkpoint would have been verified: its files parse
    out = train(tmp_path, make_cfg(steps=400), save_buffer=True, resume="latest")
    assert out["env_steps"] == 400 and out["phase"] == "done"
    assert "will not repeat the uninterrupted one" in " ".join(capsys.readouterr().err.split())


def test_stop_request_defers_one_signal_inside_a_safe_section_only() -> None:
    stop = StopRequest()
    with pytest.raises(Terminated):
        stop(signal.SIGTERM, None)  # outside: at once
    stop.defer = True
    stop(signal.SIGTERM, None)
    assert stop.requested
    with pytest.raises(Terminated):
        stop(signal.SIGTERM, None)  # a second signal does not wait


def test_checkpoints_do_not_change_the_run(tmp_path: Path) -> None:
    """Writing the roles' state (a planner refresh included) after every episode leaves the run as it was."""
    train(tmp_path / "once", make_cfg(steps=400))
    train(tmp_path / "often", make_cfg(steps=400), checkpoint_every_s=0)
    assert after(tmp_path / "often", 0) == after(tmp_path / "once", 0)
    assert_same_tensors(final_tensors(tmp_path / "once"), final_tensors(tmp_path / "often"))


def test_a_resume_from_an_older_checkpoint_counts_the_replayed_steps_once(tmp_path: Path) -> None:
    """A run killed after its newest checkpoint logs the steps past it twice; ``read_metrics`` keeps the replay."""
    train(tmp_path / "once", make_cfg(steps=400))
    run = tmp_path / "killed"
    train(run, make_cfg(steps=400), checkpoint_every_s=0, save_buffer=True)
    ckpts = sorted((run / "checkpoints").glob("ckpt-*"))
    for newest in ckpts[1:]:  # as if killed after the older checkpoint, before the newer one was written
        for f in newest.iterdir():
            f.unlink()
        newest.rmdir()
    (run / "checkpoints" / "latest").write_text(ckpts[0].name + "\n")
    train(run, make_cfg(steps=400), save_buffer=True, resume="latest")

    raw = read_metrics(run / "metrics.jsonl", replayed=True)
    resumed_at = next(r["env_steps"] for r in raw if r.get("event") == "resume")
    assert resumed_at < 400
    assert len([r for r in raw if r["role"] == "actor"]) > len(
        [r for r in read_metrics(tmp_path / "once" / "metrics.jsonl") if r["role"] == "actor"])
    assert after(run, 0) == after(tmp_path / "once", 0)  # each episode and evaluation once, as uninterrupted
    assert sum(r.get("event") == "done" for r in read_metrics(run / "metrics.jsonl")) == 1


def test_read_metrics_drops_only_what_a_resume_replays(tmp_path: Path) -> None:
    lines = [{"role": "actor", "env_steps": s} for s in (100, 200, 300)] + [
        {"role": "learner", "event": "resume", "env_steps": 200}, {"role": "actor", "env_steps": 300},
        {"role": "evaluator", "time": 1.0}]
    m = tmp_path / "metrics.jsonl"
    m.write_text("".join(json.dumps(x) + "\n" for x in lines) + '{"torn')
    assert [r.get("env_steps") for r in read_metrics(m)] == [100, 200, 200, 300, None]
    assert len(read_metrics(m, replayed=True)) == 6
