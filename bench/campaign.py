"""Run, continue and report the whole learning campaign (issue 8) with one command.

    python bench/campaign.py --root ~/lesc-runs --jobs 3          # start / resume every live unfinished entry
    python bench/campaign.py --root ~/lesc-runs --report-only     # only rewrite bench/results/<group>.*
    python bench/campaign.py --root ~/lesc-runs --status          # live and parked runs (--all: retired too)

Each entry of ``bench/campaign.yaml`` is one ``lesc train --serial`` run in ``<root>/<dir>``; finished
runs (a ``done`` event at the entry's ``steps`` or later in ``metrics.jsonl``) are skipped, unfinished ones
resume from their newest valid checkpoint, which holds the replay buffer; raising an entry's ``steps``
continues a finished run. An entry with ``retired: <reason>`` (an A/B whose run directory is gone, or
one stopped on purpose) is never started again; its committed results stay. An entry with ``parked: <reason>``
keeps its run directory and resumes only when ``--only`` names its ``dir`` exactly (a run set aside, not
given up). ``resume_force: <reason>`` resumes
an entry whose ``args`` were changed on purpose after it started (``lesc train --force``). Keep ``--root`` outside the
work tree so runs outlive a checkout. Every ``group`` is reported as
``bench/results/<group>.{png,csv,json}`` and ``<group>_diag.png``; a committed report is kept as it is while
any run it was made from is missing under ``--root`` (a removed A/B arm), so a report never loses a run, and
once every entry of its group is retired (the record of a closed question).

The plan file is read again whenever a trainer slot frees, so an entry added or retired meanwhile counts
without a restart. SIGTERM (or Ctrl-C) stops the campaign and its trainers as one command: each trainer gets
SIGTERM and writes its checkpoint with the buffer, and the next run of the same command resumes them.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml
from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.learn import done_at, finished, launch, summarise  # noqa: E402
from bench.machine import machine_info  # noqa: E402
from services.diagnostics import plot_training_diagnostics, summarize_diagnostics, value_at  # noqa: E402
from services.plots import plot_curves  # noqa: E402
from services.runio import read_metrics, run_dir_busy, run_dir_holder  # noqa: E402

DEFAULT_PLAN = ROOT / "bench" / "campaign.yaml"


def load_plan(path: Path) -> list[dict[str, Any]]:
    runs = yaml.safe_load(Path(path).read_text())["runs"]
    for r in runs:
        for key in ("group", "dir", "env", "preset", "seed", "steps"):
            if key not in r:
                raise SystemExit(f"{path}: entry {r} has no {key!r}")
    dirs = {r["dir"] for r in runs}
    for r in runs:
        unknown = [d for d in r.get("compare", []) if d not in dirs]
        if unknown:
            raise SystemExit(f"{path}: entry {r['dir']} compares with {unknown}, which no entry runs")
    return runs


def select_entries(plan: list[dict[str, Any]], only: list[str]) -> list[dict[str, Any]]:
    """The entries whose ``dir`` starts with one of ``only`` or whose ``group`` contains one. A dir is matched
    by prefix, not substring, so ``long/AntMaze-v0-lesc-s0`` does not also pick the ``ab/…`` branches of that
    run; a selection that matches nothing is an error rather than a silent no-op."""
    chosen = [r for r in plan if any(r["dir"].startswith(s) or s in r["group"] for s in only)]
    if not chosen:
        raise SystemExit(f"--only {' '.join(only)}: no entry's dir starts with, or group contains, these strings")
    return chosen


def progress_of(run_dir: Path, budget: int) -> tuple[int, str]:
    """(env steps reached, state) of one run directory; "finished" only at a budget of at least ``budget``."""
    m = run_dir / "metrics.jsonl"
    if not m.exists():
        return 0, "not started"
    rows = read_metrics(m)
    steps = max((int(r.get("env_steps", 0)) for r in rows), default=0)
    return steps, "finished" if done_at(rows, budget) else "unfinished"


def pending(plan: list[dict[str, Any]], root: Path, named: Sequence[str] = ()) -> list[dict[str, Any]]:
    """The entries a run would start or resume, in plan order: not retired, not parked unless ``named`` holds
    their exact ``dir``, not finished at their budget."""
    return [r for r in plan if not r.get("retired") and (not r.get("parked") or r["dir"] in named)
            and not finished(root / r["dir"], int(r["steps"]))]


STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class _StopFlag:
    """The campaign's SIGTERM / SIGINT handler: it only notes the signal (raising inside ``launch`` could leave
    a trainer started but untracked); the loop stops its trainers at its next poll."""

    def __init__(self) -> None:
        self.signal: str | None = None

    def __call__(self, signum: int, _frame: object) -> None:
        self.signal = signal.Signals(signum).name


class Adopted:
    """A trainer this campaign did not start (one left running by an earlier campaign) that holds an entry's run
    directory: it fills a slot until it releases the directory, and a stop signals it like the campaign's own."""

    def __init__(self, run_dir: Path, pid: int | None) -> None:
        self.run_dir, self.pid, self.returncode = run_dir, pid, None

    def poll(self) -> int | None:
        if self.returncode is None and not run_dir_busy(self.run_dir):
            self.returncode = 0  # its exit status is its own parent's to read
        return self.returncode

    def terminate(self) -> None:
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass

    def kill(self) -> None:
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float | None = None) -> int:
        deadline = time.monotonic() + (timeout if timeout is not None else float("inf"))
        while self.poll() is None:
            if time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f"pid {self.pid}", timeout or 0.0)
            time.sleep(0.2)
        return 0


def run_all(plan: list[dict[str, Any]], root: Path, jobs: int, console: Console, named: Sequence[str] = (),
            reload: Callable[[], list[dict[str, Any]]] | None = None, stop_timeout_s: float = 900.0,
            poll_s: float = 5.0) -> None:
    """Keep ``jobs`` trainers busy on the pending entries, in plan order, until none is left.

    ``reload`` (the plan file read again) is consulted whenever a slot is free, so entries added, parked or
    retired while the campaign runs take effect without a restart; a plan that fails to load is reported and
    the last good one kept. An entry runs at most once per campaign (a trainer that exits early is not
    restarted in a loop). A run directory that a trainer already holds (one left by an earlier campaign) is
    :class:`Adopted`: it fills a slot until it is released. SIGTERM or SIGINT stops the campaign as one command:
    each running trainer gets SIGTERM, writes its checkpoint with the buffer and is waited for
    (``stop_timeout_s`` each)."""
    started: set[str] = set()
    queue = pending(plan, root, named)
    running: list[tuple[subprocess.Popen[bytes] | Adopted, dict[str, Any]]] = []
    stop = _StopFlag()
    old = {sig: signal.signal(sig, stop) for sig in STOP_SIGNALS}
    try:
        while stop.signal is None:
            if reload is not None and len(running) < jobs:
                try:
                    plan = reload()
                except (SystemExit, OSError, yaml.YAMLError) as exc:
                    console.print(f"the plan did not load again, keeping the last one: {exc}")
                queue = [r for r in pending(plan, root, named) if r["dir"] not in started]
            while queue and len(running) < jobs and stop.signal is None:
                r = queue.pop(0)
                rd = root / r["dir"]
                started.add(r["dir"])
                if run_dir_busy(rd):  # left running by an earlier campaign: it keeps its slot, we wait for it
                    running.append((Adopted(rd, run_dir_holder(rd)), r))
                    console.print(f"wait for {r['dir']}: a trainer already holds it (pid {running[-1][0].pid})")
                    continue
                console.print(f"start {r['dir']} ({progress_of(rd, int(r['steps']))[0]:,} of {r['steps']:,} "
                              "steps so far)")
                proc = launch(rd, r["env"], r["preset"], int(r["seed"]), int(r["steps"]), list(r.get("args", [])),
                              int(r.get("eval_episodes", 50)), root / r["fork"] if r.get("fork") else None,
                              force=bool(r.get("resume_force")))
                running.append((proc, r))
            if not running:  # nothing left to start either
                break
            time.sleep(poll_s)
            for proc, r in list(running):
                if proc.poll() is not None:
                    reached = progress_of(root / r["dir"], int(r["steps"]))[0]
                    console.print(f"{r['dir']} exited {proc.returncode} at {reached:,} steps")
                    running.remove((proc, r))
        if stop.signal is not None:
            console.print(f"{stop.signal}: stopping {len(running)} trainer(s); each writes a checkpoint with its "
                          "buffer")
            for proc, _r in running:
                proc.terminate()
            for proc, r in running:
                try:
                    proc.wait(stop_timeout_s)
                except subprocess.TimeoutExpired:
                    console.print(f"{r['dir']} did not stop in {stop_timeout_s:.0f} s; killed (it resumes from its "
                                  "last checkpoint)")
                    proc.kill()
                    proc.wait()
                console.print(f"{r['dir']} stopped ({proc.returncode}) at "
                              f"{progress_of(root / r['dir'], int(r['steps']))[0]:,} steps")
            raise SystemExit(0)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _has_eval(run_dir: Path) -> bool:
    metrics = run_dir / "metrics.jsonl"
    return metrics.exists() and any("eval_success_rate" in e for e in read_metrics(metrics))


def missing_runs(report_json: Path, root: Path) -> list[str]:
    """The dirs a committed group report was made from that have no evaluation under ``root`` now."""
    if not report_json.exists():
        return []
    entries = json.loads(report_json.read_text()).get("entries", [])
    return [e["dir"] for e in entries if not _has_eval(root / e["dir"])]


def report(plan: list[dict[str, Any]], root: Path, console: Console, out: Path = ROOT / "bench" / "results",
           full_plan: list[dict[str, Any]] | None = None) -> None:
    """Rewrite each group's report. An entry's ``compare: [dir, …]`` draws those runs of ``full_plan`` (the
    whole campaign) in its group's report too: the control an ablation is measured against."""
    out.mkdir(parents=True, exist_ok=True)
    by_dir = {r["dir"]: r for r in (full_plan or plan)}
    for group in dict.fromkeys(r["group"] for r in plan):
        members = [r for r in plan if r["group"] == group]
        if (out / f"{group}.json").exists() and all(r.get("retired") for r in members):
            console.print(f"kept the committed {group} report: every run of it is retired")
            continue
        rows = [r for r in members if _has_eval(root / r["dir"])]
        if not rows:  # a run reported only once it has an evaluation
            continue
        # the controls of the runs reported so far (an entry not yet run brings no control of its own)
        compared = [by_dir[d] for d in dict.fromkeys(d for r in rows for d in r.get("compare", []))]
        rows += [r for r in compared if _has_eval(root / r["dir"]) and r not in rows]
        gone = missing_runs(out / f"{group}.json", root)
        if gone:
            console.print(f"kept the committed {group} report: {len(gone)} of its runs are not under {root} "
                          f"({', '.join(gone)})")
            continue
        dirs = [root / r["dir"] for r in rows]
        # seeds of one setting are averaged, one line per preset; the arms of an A/B whose arguments differ get a
        # line each, labelled by the run's folder (its seeds share it), or by its whole dir if folders mix
        setting = [(r["preset"], tuple(r.get("args", []))) for r in rows]
        labels = None
        if len({args for _, args in setting}) > 1:
            labels = [Path(r["dir"]).parent.name for r in rows]
            if len(set(zip(labels, setting, strict=True))) != len(set(labels)):
                labels = [r["dir"] for r in rows]
        plot_curves(dirs, out / f"{group}.png", out / f"{group}.csv", labels=labels)
        plot_training_diagnostics(dirs, out / f"{group}_diag.png")
        runs = []
        for r, d in zip(rows, dirs, strict=True):
            s = summarise(d, 0.8)
            s["at_250k"] = {f: value_at(d, f, 250_000) for f in ("max_travel", "path_found", "alpha",
                                                                 "outward_step", "subgoal_reached", "hl_action_norm")}
            s["state"] = progress_of(d, int(r["steps"]))[1]
            runs.append({"dir": r["dir"], **s})
        (out / f"{group}.json").write_text(json.dumps({
            "group": group, "entries": rows, "machine": machine_info(), "runs": runs,
            # keyed by the entry's dir: a run and its control often share a folder name (PointMaze-v0-s1)
            "phi_commits": {r["dir"]: [{k: e.get(k) for k in ("env_steps", "phi_rms_move", "phi_rms_move_rel",
                                                                "phi_scale_ratio")}
                                       for e in read_metrics(d / "metrics.jsonl") if e.get("event") == "phi_commit"]
                            for r, d in zip(rows, dirs, strict=True)},
            "diagnostics": {r["dir"]: summarize_diagnostics(d) for r, d in zip(rows, dirs, strict=True)}},
            indent=2, default=str))
        console.print(f"wrote {out / group}.{{png,csv,json}} and {group}_diag.png")


def status_table(plan: list[dict[str, Any]], root: Path) -> Table:
    table = Table(title=f"campaign in {root}")
    for col in ("group", "dir", "steps", "budget", "state", "last eval"):
        table.add_column(col)
    for r in plan:
        rd = root / r["dir"]
        steps, state = progress_of(rd, int(r["steps"]))
        for mark in ("retired", "parked"):
            state = f"{mark}: {r[mark]}" if r.get(mark) and state != "finished" else state
        evals = [e["eval_success_rate"] for e in read_metrics(rd / "metrics.jsonl")
                 if "eval_success_rate" in e] if (rd / "metrics.jsonl").exists() else []
        table.add_row(r["group"], r["dir"], f"{steps:,}", f"{int(r['steps']):,}", state,
                      f"{evals[-1]:.2f}" if evals else "-")
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=Path.home() / "lesc-runs")
    ap.add_argument("--plan", type=Path, default=DEFAULT_PLAN)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="*", help="only entries whose dir starts with, or whose group contains, one of "
                    "these strings (e.g. ab/r31/AntMaze-v0-s2, ab/r31/, learn_PointMaze_R29)")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--status", action="store_true")
    ap.add_argument("--all", action="store_true", help="--status: list retired entries too")
    args = ap.parse_args()
    full_plan = load_plan(args.plan)
    plan = select_entries(full_plan, args.only) if args.only else full_plan
    console = Console()
    if args.status:
        console.print(status_table([r for r in plan if args.all or not r.get("retired")], args.root))
        return
    if not args.report_only:
        def reload() -> list[dict[str, Any]]:
            whole = load_plan(args.plan)
            return select_entries(whole, args.only) if args.only else whole

        run_all(plan, args.root, args.jobs, console, named=args.only or (), reload=reload)
        plan, full_plan = reload(), load_plan(args.plan)
    report(plan, args.root, console, full_plan=full_plan)


if __name__ == "__main__":
    main()
