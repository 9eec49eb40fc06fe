"""TensorBoard event files (issue 11): a serial run and its resume write scalars that TensorBoard's own
reader finds at the env steps metrics.jsonl has, and the resumed curve continues the first one."""

from __future__ import annotations

from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from services.run.runio import read_metrics
from tests.test_trainer import make_cfg, train


def _scalars(log_dir: Path, tag: str) -> list[tuple[int, float]]:
    acc = EventAccumulator(str(log_dir), size_guidance={"scalars": 0})
    acc.Reload()
    return [(e.step, e.value) for e in acc.Scalars(tag)] if tag in acc.Tags()["scalars"] else []


def test_serial_run_and_resume_write_tensorboard_scalars(tmp_path: Path) -> None:
    train(tmp_path, make_cfg(steps=300))
    train(tmp_path, make_cfg(steps=500), resume="latest")
    rows = read_metrics(tmp_path / "metrics.jsonl")
    log_dir = tmp_path / "tensorboard" / "learner-0"
    evals = _scalars(log_dir, "evaluator/eval_success_rate")
    want = [(r["env_steps"], r["eval_success_rate"]) for r in rows if "eval_success_rate" in r]
    assert len(want) >= 3 and [s for s, _ in evals] == [s for s, _ in want]
    assert [round(v, 6) for _, v in evals] == [round(v, 6) for _, v in want]
    returns = _scalars(log_dir, "actor/return")
    steps = [s for s, _ in returns]
    assert steps == sorted(steps) and steps[-1] == 500 and 300 in steps  # continues after the resume
    assert len(list(log_dir.glob("events.out.tfevents.*"))) == 2  # one event file per process start
    assert _scalars(log_dir, "learner/updates")


def test_a_writer_restarted_within_a_second_sorts_after_the_one_before(tmp_path: Path) -> None:
    """TensorBoard reads event files in name order; the name's per-process counter sorts 10 before 9, so a
    second writer in the same second must take the next second."""
    from services.recording.tensorboard_sink import TensorBoardSink

    names = []
    for step in (1, 2, 3):
        sink = TensorBoardSink(tmp_path)
        sink({"role": "learner", "env_steps": step, "x": float(step)})
        sink.close()
        names.append(max(tmp_path.glob("events.out.tfevents.*"), key=lambda f: f.stat().st_mtime_ns).name)
    assert len(set(names)) == 3 and sorted(names) == names
    assert len({n.split(".")[3] for n in names}) == 3
    assert [s for s, _ in _scalars(tmp_path, "learner/x")] == [1, 2, 3]
