"""lesc_lab/campaign.py: the committed plan loads, --only picks entries by dir prefix or group, and a run is
finished only at its entry's budget."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rich.console import Console

from lesc_core.config import resolve_config
from lesc_lab import runner
from lesc_lab.campaign import ARCHIVE, DEFAULT_PLAN, add_earlier_runs, load_plan, missing_runs, report, select_entries
from lesc_lab.learn import summarise
from lesc_lab.runner import finished, pending, progress_of
from services.run.runio import run_dir_busy, run_dir_holder, write_config

ROOT = Path(__file__).resolve().parents[1]


def test_committed_plans_load_with_unique_dirs() -> None:
    dirs = [r["dir"] for r in load_plan(ARCHIVE)]
    assert len(dirs) == len(set(dirs))
    assert all(d.startswith(("long/", "ab/")) for d in dirs)
    live = [r["dir"] for r in load_plan(DEFAULT_PLAN)]
    assert live and all(d.startswith("heldout/") for d in live) and not set(live) & set(dirs)


def test_only_matches_dirs_by_prefix_and_groups_by_substring() -> None:
    plan = load_plan(ARCHIVE)
    assert [r["dir"] for r in select_entries(plan, ["long/AntMaze-v0-lesc-s0"])] == ["long/AntMaze-v0-lesc-s0"]
    point = select_entries(plan, ["long/PointMaze-v0-lesc-s"])
    assert sorted(r["seed"] for r in point) == [0, 1, 2]
    assert {r["group"] for r in select_entries(plan, ["learn_PointMaze_R10_R4"])} == {"learn_PointMaze_R10_R4"}
    with pytest.raises(SystemExit, match="no entry"):
        select_entries(plan, ["AntMaze-v0-lesc-s0"])  # a bare run name is neither a dir prefix nor a group


def test_a_raised_budget_makes_a_finished_run_unfinished(tmp_path: Path) -> None:
    run = tmp_path / "long" / "AntMaze-v0-lesc-s0"
    assert progress_of(run, 1000) == (0, "not started")
    run.mkdir(parents=True)
    rows = [{"role": "actor", "env_steps": 400}, {"role": "learner", "event": "done", "env_steps": 1000}]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert finished(run, 1000) and progress_of(run, 1000) == (1000, "finished")
    # the issue's "2M if not solved by 1M": the same run under a larger budget resumes
    assert not finished(run, 2000) and progress_of(run, 2000) == (1000, "unfinished")

    # a retired entry is never started again, whatever its run directory holds
    plan = [{"dir": "long/AntMaze-v0-lesc-s0", "steps": 2000}, {"dir": "ab/gone", "steps": 10, "retired": "why"},
            {"dir": "long/new", "steps": 10}]
    assert [r["dir"] for r in pending(plan, tmp_path)] == ["long/AntMaze-v0-lesc-s0", "long/new"]


def test_summarise_finds_the_dip_after_the_first_high_and_the_freeze(tmp_path: Path) -> None:
    lines = [{"time": float(i), "role": "evaluator", "env_steps": s, "eval_success_rate": v}
             for i, (s, v) in enumerate(((25_000, 0.1), (50_000, 0.9), (75_000, 0.4), (100_000, 1.0)))]
    lines.insert(3, {"time": 2.5, "role": "learner", "event": "freeze", "env_steps": 75_000})
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    rec = summarise(tmp_path, 0.8)
    assert rec["evals"][0] == [25_000, 0.1] and len(rec["evals"]) == 4 and rec["first_step_at_0.8"] == 50_000
    assert rec["min_after_first_0.8"] == 0.4 and rec["freeze_at"] == 75_000


def test_a_parked_entry_resumes_only_when_named_by_its_dir(tmp_path: Path) -> None:
    plan = [{"dir": "ab/r9/Ant-s0", "steps": 10, "parked": "set aside"}, {"dir": "ab/r9/Ant-s1", "steps": 10}]
    assert [r["dir"] for r in pending(plan, tmp_path)] == ["ab/r9/Ant-s1"]
    assert [r["dir"] for r in pending(plan, tmp_path, named=["ab/r9/"])] == ["ab/r9/Ant-s1"]  # a prefix is not a name
    assert [r["dir"] for r in pending(plan, tmp_path, named=["ab/r9/Ant-s0"])] == ["ab/r9/Ant-s0", "ab/r9/Ant-s1"]


def test_the_live_plan_holds_only_live_entries() -> None:
    """The live plan runs the current settings files and nothing retired or parked: those live in the archive."""
    live = load_plan(DEFAULT_PLAN)
    assert live and not any(r.get("retired") or r.get("parked") for r in live)
    robot = {True: "configs/ant-maze.yaml", False: "configs/point-maze.yaml"}
    assert all(r["args"][:2] == ["--config", robot["Ant" in r["env"]]] for r in live)


def test_a_report_is_kept_while_a_run_it_was_made_from_is_gone(tmp_path: Path) -> None:
    root, out = tmp_path / "runs", tmp_path / "results"
    (root / "ab" / "a").mkdir(parents=True)
    evaluation = {"role": "evaluator", "env_steps": 1000, "eval_success_rate": 0.5}
    (root / "ab" / "a" / "metrics.jsonl").write_text(json.dumps(evaluation) + "\n")
    out.mkdir()
    committed = json.dumps({"group": "g", "entries": [{"dir": "ab/a"}, {"dir": "ab/b"}]})
    (out / "g.json").write_text(committed)
    assert missing_runs(out / "g.json", root) == ["ab/b"]
    plan = [{"group": "g", "dir": d, "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": 0, "steps": 10}
            for d in ("ab/a", "ab/b")]
    report(plan, root, Console(quiet=True), out=out)
    assert (out / "g.json").read_text() == committed and not (out / "g.png").exists()
    (out / "g.json").write_text(json.dumps({"group": "g", "entries": [{"dir": "ab/a"}]}))
    retired = [{**plan[0], "retired": "closed"}]  # every run there, but the group's question is closed
    report(retired, root, Console(quiet=True), out=out)
    assert not (out / "g.png").exists()


def _evaluated_run(run_dir: Path, evals: list[tuple[int, float]], preset: str = "lesc", t0: float = 0.0) -> None:
    write_config(run_dir, resolve_config({}, [], env="lesc/PointMaze-v0", preset=preset, seed=0))
    rows = [{"time": t0 + s, "role": "evaluator", "env_steps": s, "eval_success_rate": v} for s, v in evals]
    rows += [{"time": t0 + s, "role": "actor", "kind": "train", "env_steps": s, "success": float(v > 0.3),
              "max_travel": 10 * v} for s, v in evals]  # one training episode per evaluation
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in rows))


def test_a_lost_run_is_carried_and_a_restarted_one_replaces_its_record_once_ahead(tmp_path: Path) -> None:
    """Seed 0's directory is lost and seed 1 starts again from zero: the report keeps both committed records
    until seed 1 has evaluated past its own, then draws seed 1 from its directory and seed 0 as committed."""
    root, out = tmp_path / "runs", tmp_path / "results"
    plan = [{"group": "g", "dir": f"ab/s{s}", "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": s, "steps": 3000}
            for s in (0, 1)]
    for r, ev in zip(plan, ([(1000, 0.2), (2000, 0.6)], [(1000, 0.0), (2000, 0.4)]), strict=True):
        _evaluated_run(root / r["dir"], ev)
    report(plan, root, Console(quiet=True), out=out)
    series = json.loads((out / "g_series.json").read_text())
    assert series["ab/s0"]["train"]["max_travel"] == [[1000, 2.0], [2000, 4.0]]  # rolling means over 50 episodes
    shutil.rmtree(root / "ab")  # the root is lost; seed 1 starts again
    _evaluated_run(root / "ab/s1", [(1000, 0.0)])
    committed = (out / "g.json").read_text()
    report(plan, root, Console(quiet=True), out=out)
    assert (out / "g.json").read_text() == committed  # seed 1 is behind its record: nothing to draw anew
    _evaluated_run(root / "ab/s1", [(1000, 0.0), (2000, 0.4), (3000, 1.0)])
    report(plan, root, Console(quiet=True), out=out)
    rep = json.loads((out / "g.json").read_text())
    assert [r["dir"] for r in rep["runs"]] == ["ab/s0", "ab/s1"]
    assert "carried" in rep["runs"][0] and "carried" not in rep["runs"][1]
    assert rep["runs"][1]["evals"][-1] == [3000, 1.0] and rep["runs"][1]["eval_episodes"] == 10
    mean = {int(r["env_steps"]): (float(r["mean"]), int(r["n_runs"])) for r in csv.DictReader((out / "g.csv").open())}
    assert mean == {1000: (0.1, 2), 2000: (0.5, 2), 3000: (1.0, 1)}
    assert json.loads((out / "g_series.json").read_text())["ab/s0"] == series["ab/s0"]  # its figure lines too
    assert (out / "g_diag.png").exists()
    report(plan, root, Console(quiet=True), out=out)  # carried again from the report just written
    assert json.loads((out / "g.json").read_text())["runs"] == rep["runs"]


def _one_entry_reported(tmp_path: Path, evals: list[tuple[int, float]]) -> tuple[list[dict], Path, Path]:
    root, out = tmp_path / "runs", tmp_path / "results"
    plan = [{"group": "g", "dir": "ab/s0", "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": 0, "steps": 3000}]
    _evaluated_run(root / "ab/s0", evals)
    report(plan, root, Console(quiet=True), out=out)
    return plan, root, out


def test_a_resumed_run_or_a_repeat_from_zero_is_no_earlier_run(tmp_path: Path) -> None:
    plan, root, out = _one_entry_reported(tmp_path, [(1000, 0.2), (2000, 0.9)])
    _evaluated_run(root / "ab/s0", [(1000, 0.2), (2000, 0.9), (3000, 1.0)])  # resumed: the same first line
    report(plan, root, Console(quiet=True), out=out)
    assert json.loads((out / "g.json").read_text())["earlier_runs"] == {}
    shutil.rmtree(root / "ab")  # lost; from zero on a host that repeats it evaluation for evaluation
    _evaluated_run(root / "ab/s0", [(1000, 0.2), (2000, 0.9), (3000, 1.0), (4000, 1.0)], t0=1e5)
    report(plan, root, Console(quiet=True), out=out)
    rep = json.loads((out / "g.json").read_text())
    assert rep["earlier_runs"] == {} and rep["runs"][0]["evals"][-1] == [4000, 1.0]


def test_a_run_started_again_keeps_the_run_it_replaces_as_an_earlier_run(tmp_path: Path) -> None:
    """The directory is lost and the entry runs again from zero with other evaluations: once the new run is ahead,
    the report draws it and keeps the replaced record under ``earlier_runs``, through later reports too."""
    plan, root, out = _one_entry_reported(tmp_path, [(1000, 0.2), (2000, 0.9), (3000, 1.0)])
    shutil.rmtree(root / "ab")
    _evaluated_run(root / "ab/s0", [(1000, 0.0), (2000, 0.0), (3000, 0.1), (4000, 0.5)], t0=1e6)
    report(plan, root, Console(quiet=True), out=out)
    rep = json.loads((out / "g.json").read_text())
    assert rep["runs"][0]["evals"][-1] == [4000, 0.5] and rep["runs"][0]["started"] == 1e6 + 1000
    (old,) = rep["earlier_runs"]["ab/s0"]
    assert old["evals"] == [[1000, 0.2], [2000, 0.9], [3000, 1.0]] and "superseded" in old
    mean = {int(r["env_steps"]): float(r["mean"]) for r in csv.DictReader((out / "g.csv").open())}
    assert mean == {1000: 0.0, 2000: 0.0, 3000: 0.1, 4000: 0.5}  # an earlier run is drawn, never averaged in
    _evaluated_run(root / "ab/s0", [(1000, 0.0), (2000, 0.0), (3000, 0.1), (4000, 0.5), (5000, 0.7)], t0=1e6)
    report(plan, root, Console(quiet=True), out=out)
    assert json.loads((out / "g.json").read_text())["earlier_runs"] == rep["earlier_runs"]


def test_earlier_runs_are_adopted_from_an_older_report_that_holds_another_run(tmp_path: Path) -> None:
    """``--earlier-from REV``: of the older report's records, the one a different run replaced is adopted once;
    an older record that is the current run's beginning is not."""
    cur = {"entries": [{"dir": d} for d in ("a", "b")], "phi_commits": {},
           "runs": [{"dir": "a", "evals": [[1, 0.0], [2, 0.1], [3, 0.2]]}, {"dir": "b", "evals": [[1, 0.0], [2, 0.5]]}]}
    older = {"runs": [{"dir": "a", "evals": [[1, 0.0], [2, 0.88]], "carried": "x"}, {"dir": "b", "evals": [[1, 0.0]]}]}
    path = tmp_path / "g.json"
    path.write_text(json.dumps(cur))
    assert add_earlier_runs(path, older) == ["a"]
    assert add_earlier_runs(path, older) == []  # adopted once
    kept = json.loads(path.read_text())["earlier_runs"]
    assert list(kept) == ["a"] and kept["a"][0]["evals"] == [[1, 0.0], [2, 0.88]] and "carried" not in kept["a"][0]


def test_an_ablation_report_draws_its_control_as_a_preset_line(tmp_path: Path) -> None:
    """``compare`` brings the `lesc` run of another group into the ablation's report, one line per preset."""
    root, out = tmp_path / "runs", tmp_path / "results"
    plan = [{"group": "ctl", "dir": "ab/x/s0", "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": 0, "steps": 10},
            {"group": "abl", "dir": "ab/y/no-explore-s0", "env": "lesc/PointMaze-v0", "preset": "no-explore",
             "seed": 0, "steps": 10, "compare": ["ab/x/s0"]}]
    for r, rates in zip(plan, ((0.2, 0.6), (0.0, 0.1)), strict=True):
        rd = root / r["dir"]
        write_config(rd, resolve_config({}, [], env=r["env"], preset=r["preset"], seed=0))
        rows = [{"time": float(s), "role": "evaluator", "env_steps": s, "eval_success_rate": v}
                for s, v in zip((500, 1000), rates, strict=True)]
        (rd / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in rows))
    report([plan[1]], root, Console(quiet=True), out=out, full_plan=plan)  # as `--only ab/y/` selects it
    lines = {(r["preset"], int(r["env_steps"])): float(r["mean"]) for r in csv.DictReader((out / "abl.csv").open())}
    assert lines == {("no-explore", 500): 0.0, ("no-explore", 1000): 0.1, ("lesc", 500): 0.2, ("lesc", 1000): 0.6}
    assert [e["dir"] for e in json.loads((out / "abl.json").read_text())["entries"]] == ["ab/y/no-explore-s0",
                                                                                        "ab/x/s0"]
    assert not (out / "ctl.json").exists()  # the control's own group is not reported from an --only selection


def test_an_entry_not_yet_run_brings_no_control_into_the_report(tmp_path: Path) -> None:
    """Seed 1 of a new setting has run, seed 2 not yet: the report draws seed 1's control, not seed 2's, so one
    new run is not set against a mean over controls it has no partner for."""
    root, out = tmp_path / "runs", tmp_path / "results"
    new = {"group": "new", "env": "lesc/PointMaze-v0", "preset": "lesc", "steps": 10, "args": ["--set", "x=1"]}
    plan = [{"group": "old", "dir": f"ab/old/s{s}", "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": s,
             "steps": 10} for s in (1, 2)]
    plan += [{**new, "dir": f"ab/new/s{s}", "seed": s, "compare": [f"ab/old/s{s}"]} for s in (1, 2)]
    for d in ("ab/old/s1", "ab/old/s2", "ab/new/s1"):
        rd = root / d
        write_config(rd, resolve_config({}, [], env="lesc/PointMaze-v0", preset="lesc", seed=0))
        (rd / "metrics.jsonl").write_text(json.dumps({"time": 1.0, "role": "evaluator", "env_steps": 500,
                                                      "eval_success_rate": 0.5}) + "\n")
    report([r for r in plan if r["group"] == "new"], root, Console(quiet=True), out=out, full_plan=plan)
    got = json.loads((out / "new.json").read_text())
    assert [e["dir"] for e in got["entries"]] == ["ab/new/s1", "ab/old/s1"]
    # the run and its control share the folder name s1: the report keeps them apart by dir
    assert [r["dir"] for r in got["runs"]] == list(got["diagnostics"]) == list(got["phi_commits"]) == ["ab/new/s1",
                                                                                                    "ab/old/s1"]


def test_a_compare_with_no_entry_fails_at_load(tmp_path: Path) -> None:
    entry = {"group": "g", "dir": "ab/a", "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": 0, "steps": 10,
             "compare": ["ab/gone"]}
    (tmp_path / "plan.yaml").write_text(json.dumps({"runs": [entry]}))  # JSON is YAML
    with pytest.raises(SystemExit, match="ab/gone"):
        load_plan(tmp_path / "plan.yaml")


@pytest.mark.parametrize("nice", [-1, 20, "low", True])
def test_a_bad_nice_fails_at_load(tmp_path: Path, nice: object) -> None:
    entry = {"group": "g", "dir": "ab/a", "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": 0, "steps": 1000,
             "nice": nice}
    (tmp_path / "plan.yaml").write_text(json.dumps({"runs": [entry]}))
    with pytest.raises(SystemExit, match="entry ab/a: nice"):
        load_plan(tmp_path / "plan.yaml")
    entry["nice"] = 19
    (tmp_path / "plan.yaml").write_text(json.dumps({"runs": [entry]}))
    assert load_plan(tmp_path / "plan.yaml")[0]["nice"] == 19


def _plan_file(path: Path, dirs: list[str], steps: int = 300000) -> None:
    runs = [{"group": "g", "dir": d, "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": 0, "steps": steps}
            for d in dirs]
    path.write_text(yaml.safe_dump({"runs": runs}))


def test_the_campaign_reads_its_plan_again_when_a_slot_frees(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An entry added while the campaign runs is started without a restart; one that already ran (and exited
    short of its budget) is not started again in the same campaign."""
    plan_path = tmp_path / "plan.yaml"
    _plan_file(plan_path, ["ab/x/a"])
    launched: list[str] = []

    def fake_launch(run_dir: Path, *_args: object, **_kw: object) -> subprocess.Popen[bytes]:
        launched.append(run_dir.name)
        if run_dir.name == "a":  # while `a` runs, someone adds `b` to the plan
            _plan_file(plan_path, ["ab/x/a", "ab/x/b"])
        return subprocess.Popen([sys.executable, "-c", "pass"])

    monkeypatch.setattr(runner, "launch", fake_launch)
    runner.run_all(load_plan(plan_path), tmp_path / "root", 1, Console(quiet=True),
                     reload=lambda: load_plan(plan_path), poll_s=0.05)
    assert launched == ["a", "b"]


def test_sigterm_stops_the_campaign_and_its_trainer_with_a_checkpoint(tmp_path: Path) -> None:
    """One signal stops the whole campaign: the real trainer it started gets SIGTERM, writes its checkpoint and
    releases its run directory, and the campaign exits 0 without restarting anything."""
    plan_path, root = tmp_path / "plan.yaml", tmp_path / "root"
    _plan_file(plan_path, ["ab/x/PointMaze-v0-s0"])
    proc = subprocess.Popen([sys.executable, str(ROOT / "lesc_lab" / "campaign.py"), "--root", str(root), "--plan",
                             str(plan_path), "--jobs", "1"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    run_dir = root / "ab" / "x" / "PointMaze-v0-s0"
    metrics = run_dir / "metrics.jsonl"
    deadline = time.monotonic() + 240
    while not (metrics.exists() and '"role": "actor"' in metrics.read_text()):  # the trainer is stepping
        assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read() if proc.stdout else ""
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, out
    assert "SIGTERM: stopping 1 trainer(s)" in out and "stopped (0)" in out, out
    assert (run_dir / "checkpoints" / "latest").is_file()
    assert not run_dir_busy(run_dir)


def test_a_run_dir_held_by_a_trainer_fills_a_slot_until_released(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """A campaign started beside a trainer of an earlier one waits for it instead of starting more runs than
    ``--jobs``: the held entry keeps its slot, and the next entry starts once the directory is released."""
    plan_path, root = tmp_path / "plan.yaml", tmp_path / "root"
    _plan_file(plan_path, ["ab/x/a", "ab/x/b"])
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from pathlib import Path; "
                               "from services.run.runio import run_dir_lock\nwith run_dir_lock(Path(sys.argv[1])):\n"
                               "    print('held', flush=True); time.sleep(1.5)", str(root / "ab/x/a")],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    assert run_dir_holder(root / "ab/x/a") == holder.pid
    launched: list[tuple[str, bool]] = []

    def fake_launch(run_dir: Path, *_args: object, **_kw: object) -> subprocess.Popen[bytes]:
        launched.append((run_dir.name, run_dir_busy(root / "ab/x/a")))
        return subprocess.Popen([sys.executable, "-c", "pass"])

    monkeypatch.setattr(runner, "launch", fake_launch)
    runner.run_all(load_plan(plan_path), root, 1, Console(quiet=True), reload=lambda: load_plan(plan_path),
                     poll_s=0.05)
    assert launched == [("b", False)]  # `a` was not started a second time, `b` only once `a` was released
    holder.wait(10)
    assert run_dir_holder(root / "ab/x/a") is None


def test_the_recent_rate_reads_the_last_half_hour_of_the_run() -> None:
    from lesc_lab.runner import recent_rate

    rows = [{"time": 0.0, "env_steps": 0}, {"time": 1000.0, "env_steps": 100_000},  # fast pretraining
            {"time": 2000.0, "env_steps": 120_000}, {"role": "learner", "event": "freeze"},
            {"time": 2900.0, "env_steps": 195_000}]
    assert recent_rate(rows) == pytest.approx((195_000 - 120_000) / 900)  # the lines of the last 1800 s
    assert recent_rate(rows, window_s=2000) == pytest.approx((195_000 - 100_000) / 1900)
    assert recent_rate(rows[:1]) is None and recent_rate([]) is None


def _nice_of(pid: int) -> int:
    """The nice value of a process (field 19 of /proc/PID/stat, after the parenthesised command name)."""
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[16])


def test_a_trainer_can_run_at_a_lower_priority(tmp_path: Path) -> None:
    """``nice`` reaches the trainer's threads and, where the kernel groups processes by session, its group."""
    from lesc_lab.runner import spawn

    procs = [spawn([sys.executable, "-c", "import time; time.sleep(30)"], tmp_path / f"{n}.log", nice=n)
             for n in (0, 7)]
    try:
        base = os.nice(0)  # the test's own (a child inherits it; `nice -n` adds to it)
        deadline = time.monotonic() + 10
        # `nice` runs first and execs python: wait for python (an exec in progress reads as an empty cmdline)
        while Path(f"/proc/{procs[1].pid}/cmdline").read_bytes().split(b"\0")[0] != sys.executable.encode():
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert [_nice_of(p.pid) for p in procs] == [base, min(base + 7, 19)]
        assert all(os.getsid(p.pid) == p.pid for p in procs)  # each its own session
        group = Path(f"/proc/{procs[1].pid}/autogroup")
        if group.exists():
            assert group.read_text().split()[-1] == "7", group.read_text()
    finally:
        for p in procs:
            p.kill()
            p.wait()
    with pytest.raises(ValueError, match="lower priorities"):
        spawn(["true"], tmp_path / "x.log", nice=-1)


def test_a_plan_is_validated_at_load_with_the_entry_and_the_reason(tmp_path: Path) -> None:
    from lesc_lab.plan import PlanError, read_plan

    good = ("{group: g, dir: x/a, env: lesc/PointMaze-v0, seed: 0, steps: 1000, config: configs/point-maze.yaml, "
            "overrides: [freeze.window=2], priority: 1}")
    cases = {
        "overrides: [freeze.windw=2]": "entry x/b: .*freeze.windw",  # an unknown key, caught by RunConfig
        "overrides: [eval.every=-1]": "entry x/b: .*eval.every",
        "config: configs/nowhere.yaml": "entry x/b: settings file configs/nowhere.yaml does not exist",
        "nice: true": "entry x/b: nice",
        "sede: 1": "entry x/b: sede",
        "args: [--preset, lesc]": "entry x/b: .*--config and --set only",
    }
    for extra, message in cases.items():
        (tmp_path / "p.yaml").write_text(f"runs:\n  - {good}\n  - {{group: g, dir: x/b, env: lesc/PointMaze-v0, "
                                         f"seed: 1, steps: 1000, {extra}}}\n")
        with pytest.raises(PlanError, match=f"(?s){message}"):
            read_plan(tmp_path / "p.yaml")
    other = "{group: g, dir: x/b, env: lesc/PointMaze-v0, seed: 1, steps: 1000}"
    (tmp_path / "p.yaml").write_text(f"runs:\n  - {other}\n  - {good}\n")
    plan = read_plan(tmp_path / "p.yaml")
    assert [r.dir for r in plan.ordered()] == ["x/a", "x/b"]  # priority first
    cfg = plan.runs[1].run_config()
    assert cfg.freeze.window == 2 and cfg.freeze.success == 0.9 and cfg.run == "a"
    assert plan.runs[1].train_args() == ["--config", "configs/point-maze.yaml", "--set", "freeze.window=2"]


def test_an_entry_resolves_to_the_configuration_lesc_train_writes(tmp_path: Path) -> None:
    """The same RunConfig, hash for hash, as `lesc train` with the entry's arguments writes into config.yaml."""
    from lesc_lab.plan import read_plan
    from services.run.runio import read_run_config

    entry = read_plan(DEFAULT_PLAN).runs[2]  # a Point entry: a short start is enough
    run_dir = tmp_path / Path(entry.dir).name
    argv = [sys.executable, "-m", "services.cli", "train", "--serial", "--env", entry.env, "--preset", entry.preset,
            "--seed", str(entry.seed), "--max-env-steps", str(entry.steps), "--run-dir", str(run_dir), "--no-progress",
            "--eval-episodes", str(entry.eval_episodes), *entry.train_args()]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (run_dir / "config.yaml").exists() and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        proc.terminate()
        proc.wait(60)
    assert read_run_config(run_dir).config_hash() == entry.run_config().config_hash()


def test_a_report_refuses_to_pool_seeds_of_different_settings(tmp_path: Path) -> None:
    """Two seeds of one entry line whose run.json setting hashes differ (a settings file edited between them) are
    not averaged unless asked; each run's record carries its hashes, revision, machine and command line."""
    from services.run.provenance import record_start

    root, out = tmp_path / "runs", tmp_path / "results"
    plan = [{"group": "g", "dir": f"ab/s{s}", "env": "lesc/PointMaze-v0", "preset": "lesc", "seed": s,
             "steps": 10, "args": ["--config", "configs/point-maze.yaml"]} for s in (0, 1)]
    for r, window in zip(plan, (5, 2), strict=True):
        cfg = resolve_config({}, [f"freeze.window={window}"], env=r["env"], preset="lesc", seed=r["seed"])
        rd = root / r["dir"]
        write_config(rd, cfg)
        record_start(rd, cfg, None, argv=["lesc", "train", "--seed", str(r["seed"])])
        (rd / "metrics.jsonl").write_text(json.dumps({"time": 1.0, "role": "evaluator", "env_steps": 500,
                                                      "eval_success_rate": 0.5}) + "\n")
    with pytest.raises(SystemExit, match="different settings"):
        report(plan, root, Console(quiet=True), out=out)
    report(plan, root, Console(quiet=True), out=out, allow_mixed=True)
    runs = json.loads((out / "g.json").read_text())["runs"]
    assert runs[0]["setting_hash"] != runs[1]["setting_hash"]
    assert runs[1]["starts"][0]["argv"] == ["lesc", "train", "--seed", "1"]
    assert {"cpu", "cpu_capability", "cores_visible"} <= runs[0]["starts"][0]["machine"].keys()
    assert runs[0]["starts"][0]["git"] is None or len(runs[0]["starts"][0]["git"]["commit"]) == 40
