"""Run, continue and report the whole learning campaign (issue 8) with one command.

    python lesc_lab/campaign.py --root ~/lesc-runs --jobs 3          # start / resume every live unfinished entry
    python lesc_lab/campaign.py --root ~/lesc-runs --report-only     # only rewrite bench/results/learning/<group>.*
    python lesc_lab/campaign.py --root ~/lesc-runs --status          # live and parked runs (--all: retired too)

Each entry of ``lesc_lab/campaign.yaml`` is one ``lesc train --serial`` run in ``<root>/<dir>``; finished
runs (a ``done`` event at the entry's ``steps`` or later in ``metrics.jsonl``) are skipped, unfinished ones
resume from their newest valid checkpoint, which holds the replay buffer; raising an entry's ``steps``
continues a finished run. An entry with ``retired: <reason>`` (an A/B whose run directory is gone, or
one stopped on purpose) is never started again; its committed results stay. An entry with ``parked: <reason>``
keeps its run directory and resumes only when ``--only`` names its ``dir`` exactly (a run set aside, not
given up). ``resume_force: <reason>`` resumes
an entry whose ``args`` were changed on purpose after it started (``lesc train --force``). ``nice: N`` (or
``--nice N`` for every entry without one) runs its trainer at a lower priority, e.g. an ablation that should
leave a core to the main runs or to interactive work on the same machine. Keep ``--root`` outside the
work tree so runs outlive a checkout. Every ``group`` is reported as
``bench/results/learning/<group>.{png,csv,json}``, ``<group>_diag.png`` and ``<group>_series.json`` (the figure's
diagnostic series, thinned). A report never loses a run or an evaluation:
a run the committed report holds evaluations of is carried over from it while ``--root`` has no run of that
entry evaluated as far (its directory lost, or the run started again from zero), and a report whose runs are all
carried, or whose lost runs it holds no evaluations of, is kept as it is. A committed report is also kept once
every entry of its group is retired (the record of a closed question).

The plan file is read again whenever a trainer slot frees, so an entry added or retired meanwhile counts
without a restart. SIGTERM (or Ctrl-C) stops the campaign and its trainers as one command: each trainer gets
SIGTERM and writes its checkpoint with the buffer, and the next run of the same command resumes them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from lesc_lab.learn import summarise
from lesc_lab.plan import load_plan
from lesc_lab.repeat_check import committed_report, compare_records, compare_run
from lesc_lab.runner import progress_of, recent_rate, run_all
from services.analysis.diagnostics import (
    RunDiagnostics,
    plot_training_diagnostics,
    summarize_diagnostics,
    value_at,
)
from services.analysis.plots import EvalCurve, plot_curves
from services.run.provenance import machine_info, read_starts
from services.run.runio import home_relative, read_metrics

ROOT = Path(__file__).resolve().parents[1]
LEARNING = ROOT / "bench" / "results" / "learning"
"""Where every group's report lives (``<group>.{png,csv,json}``)."""

DEFAULT_PLAN = Path(__file__).with_name("heldout.yaml")
ARCHIVE = Path(__file__).with_name("archive.yaml")


def select_entries(plan: list[dict[str, Any]], only: list[str]) -> list[dict[str, Any]]:
    """The entries whose ``dir`` starts with one of ``only`` or whose ``group`` contains one. A dir is matched
    by prefix, not substring, so ``long/AntMaze-v0-lesc-s0`` does not also pick the ``ab/…`` branches of that
    run; a selection that matches nothing is an error rather than a silent no-op."""
    chosen = [r for r in plan if any(r["dir"].startswith(s) or s in r["group"] for s in only)]
    if not chosen:
        raise SystemExit(f"--only {' '.join(only)}: no entry's dir starts with, or group contains, these strings")
    return chosen


def _has_eval(run_dir: Path) -> bool:
    metrics = run_dir / "metrics.jsonl"
    return metrics.exists() and any("eval_success_rate" in e for e in read_metrics(metrics))


def _last_eval(run_dir: Path) -> int:
    """The step of the run's last evaluation under its directory (-1 without one)."""
    metrics = run_dir / "metrics.jsonl"
    steps = [int(e["env_steps"]) for e in read_metrics(metrics) if "eval_success_rate" in e] if metrics.exists() else []
    return max(steps, default=-1)


def missing_runs(report_json: Path, root: Path) -> list[str]:
    """The dirs a committed group report was made from that have no evaluation under ``root`` now."""
    if not report_json.exists():
        return []
    entries = json.loads(report_json.read_text()).get("entries", [])
    return [e["dir"] for e in entries if not _has_eval(root / e["dir"])]


def committed_records(report_json: Path) -> dict[str, dict[str, Any]]:
    """``{dir: {"entry", "run", "phi_commits", "diagnostics", "series"}}`` of a committed report, for every run it
    holds evaluations of (older reports hold none: their runs cannot be carried; the oldest reports hold no
    diagnostic ``series``: those runs' curves are carried, their diagnostics figure lines are not)."""
    if not report_json.exists():
        return {}
    rep = json.loads(report_json.read_text())
    series_json = report_json.with_name(f"{report_json.stem}_series.json")
    rep["series"] = json.loads(series_json.read_text()) if series_json.exists() else {}
    entries = {e["dir"]: e for e in rep.get("entries", [])}
    return {r["dir"]: {"entry": entries[r["dir"]], "run": r, "earlier": rep.get("earlier_runs", {}).get(r["dir"], []),
                       **{k: rep.get(k, {}).get(r["dir"]) for k in ("phi_commits", "diagnostics", "series")}}
            for r in rep.get("runs", []) if r.get("dir") in entries and r.get("evals")}


EARLIER = "an earlier run of this entry from zero (its directory lost), replaced once a later run evaluated further"


def _as_earlier(run: dict[str, Any]) -> dict[str, Any]:
    """A replaced run's summary as the report keeps it among ``earlier_runs``."""
    return {**{k: v for k, v in run.items() if k != "carried"}, "superseded": EARLIER}


def same_run(record: dict[str, Any], run_dir: Path) -> bool:
    """Whether the run under ``run_dir`` holds nothing the committed record does not: the record's run continued
    (the same first metrics line, ``started``), or a run from zero that repeats it, with the same evaluations and
    φ commits at every step both have. A run on another host differs by the first φ commit at 150k."""
    started = record["run"].get("started")
    if started is not None and started == read_metrics(run_dir / "metrics.jsonl")[0]["time"]:
        return True
    return compare_run(run_dir, record["run"]["evals"], record.get("phi_commits"))["repeats"]


def earlier_runs(rows: list[dict[str, Any]], records: dict[str, dict[str, Any]], keep: set[str],
                 root: Path) -> dict[str, list[dict[str, Any]]]:
    """Each row's earlier runs: those its committed record keeps, plus the record itself when the run under
    ``root`` replaces it and is another run. A run started again is another sample, so the report keeps it."""
    out = {}
    for r in rows:
        rec = records.get(r["dir"])
        if rec is None:
            continue
        earlier = list(rec["earlier"])
        if r["dir"] not in keep and not same_run(rec, root / r["dir"]):
            earlier.append(_as_earlier(rec["run"]))
        if earlier:
            out[r["dir"]] = earlier
    return out


def _earlier_label(entry: dict[str, Any], run: dict[str, Any]) -> str:
    return f"{entry['preset']} s{entry['seed']}, an earlier run (evals to {int(run['evals'][-1][0]) // 1000}k)"


def add_earlier_runs(report_json: Path, older: dict[str, Any]) -> list[str]:
    """Adopt the runs of an older version of a report (``git show REV:…``) that its current records replaced
    with another run of the same entry, as earlier runs: for reports written before earlier runs were kept.
    Returns the dirs adopted; rewrites ``report_json`` only if there are any."""
    rep = json.loads(report_json.read_text())
    current = {r["dir"]: r for r in rep.get("runs", [])}
    kept = rep.setdefault("earlier_runs", {})
    adopted = []
    for run in older.get("runs", []):
        d, now = run.get("dir"), current.get(run.get("dir"))
        if now is None or not run.get("evals") or any(e["evals"] == run["evals"] for e in kept.get(d, [])):
            continue
        same = compare_records(now["evals"], rep.get("phi_commits", {}).get(d), run["evals"],
                               older.get("phi_commits", {}).get(d))
        if not same["repeats"]:
            kept.setdefault(d, []).append(_as_earlier(run))
            adopted.append(d)
    if adopted:
        report_json.write_text(json.dumps(rep, indent=2, default=str))
    return adopted


def carried(rows: list[dict[str, Any]], records: dict[str, dict[str, Any]], root: Path) -> set[str]:
    """The dirs whose committed record the report keeps instead of the run under ``root``: a run whose directory
    is gone, and a run started again that has not yet evaluated as far as the record did (a report never loses an
    evaluation, so a restarted run replaces its record only once it is ahead)."""
    return {r["dir"] for r in rows if r["dir"] in records
            and _last_eval(root / r["dir"]) < max(int(s) for s, _ in records[r["dir"]]["run"]["evals"])}


def _carried_curve(rec: dict[str, Any]) -> EvalCurve:
    e, run = rec["entry"], rec["run"]
    return EvalCurve.from_evals(e["env"], e["preset"], int(run.get("eval_episodes", e.get("eval_episodes", 50))),
                                run["evals"], T=run.get("T"))


CARRIED = "from the committed report: no run under the root as far"


def run_record(entry: dict[str, Any], run_dir: Path, curve: EvalCurve) -> dict[str, Any]:
    """One run's part of its group report, as :func:`committed_records` reads it back: the summary (``run``),
    its φ commits, the diagnostics summary and the thinned diagnostic series."""
    s, starts = summarise(run_dir, 0.8), read_starts(run_dir)
    host = starts[-1]["machine"] if starts else machine_info()  # a run from before run.json: the reporting host
    s["at_250k"] = {f: value_at(run_dir, f, 250_000) for f in ("max_travel", "path_found", "alpha", "outward_step",
                                                               "subgoal_reached", "hl_action_norm")}
    s["state"] = progress_of(run_dir, int(entry["steps"]))[1]
    commits = [{k: e.get(k) for k in ("env_steps", "phi_rms_move", "phi_rms_move_rel", "phi_scale_ratio")}
               for e in read_metrics(run_dir / "metrics.jsonl") if e.get("event") == "phi_commit"]
    record = {"config_hash": starts[-1]["config_hash"], "setting_hash": starts[-1]["setting_hash"],
              "starts": [{**{k: st.get(k) for k in ("time", "resume", "config_hash", "git", "machine")},
                          "argv": [home_relative(a) for a in st.get("argv") or []]} for st in starts]} if starts else {}
    return {"entry": entry, "run": {"dir": entry["dir"], **s, "eval_episodes": curve.episodes, "T": curve.T,
                                    **{k: host[k] for k in ("cpu", "cpu_capability")}, **record},
            "phi_commits": commits, "diagnostics": summarize_diagnostics(run_dir),
            "series": RunDiagnostics.from_run(run_dir, label=entry["dir"]).to_json()}


def draw_curves(rows: list[dict[str, Any]], curves: list[EvalCurve], earlier: dict[str, list[dict[str, Any]]],
                stem: Path) -> None:
    """``<stem>.png`` and ``.csv``: seeds of one setting are averaged, one line per preset; the arms of an A/B whose
    arguments differ get a line each, labelled by the run's folder (its seeds share it), or by its whole dir if
    folders mix. Earlier runs of an entry are dotted lines of their own."""
    setting = [(r["preset"], tuple(r.get("args", []))) for r in rows]
    labels = None
    if len({args for _, args in setting}) > 1:
        labels = [Path(r["dir"]).parent.name for r in rows]
        if len(set(zip(labels, setting, strict=True))) != len(set(labels)):
            labels = [r["dir"] for r in rows]
    plot_curves(curves, stem.with_suffix(".png"), stem.with_suffix(".csv"), labels=labels,
                earlier=[(_earlier_label(r, e), _carried_curve({"entry": r, "run": e}))
                         for r in rows for e in earlier.get(r["dir"], [])])


def redraw_curves(report_json: Path) -> None:
    """Draw a committed report's curves again from its records alone (after :func:`add_earlier_runs`)."""
    rep = json.loads(report_json.read_text())
    runs = {r["dir"]: r for r in rep["runs"]}
    rows = [e for e in rep["entries"] if e["dir"] in runs]
    draw_curves(rows, [_carried_curve({"entry": e, "run": runs[e["dir"]]}) for e in rows], rep.get("earlier_runs", {}),
                report_json.with_suffix(""))


def check_pooled_settings(rows: list[dict[str, Any]], records: dict[str, dict[str, Any]], keep: set[str],
                          root: Path) -> None:
    """Runs drawn as one mean (the same preset and arguments) must share their setting hash (the resolved
    configuration less seed, run id and budget, from ``run.json`` or the committed record); a run whose hash is
    not recorded is not checked. Raises ``SystemExit`` naming the runs that differ."""
    lines: dict[tuple[str, tuple[str, ...]], dict[str, str]] = {}
    for r in rows:
        if r["dir"] in keep:
            h = records[r["dir"]]["run"].get("setting_hash")
        else:
            starts = read_starts(root / r["dir"])
            h = starts[-1]["setting_hash"] if starts else None
        if h is not None:
            lines.setdefault((r["preset"], tuple(r.get("args", []))), {})[r["dir"]] = h
    for (preset, _args), hashes in lines.items():
        if len(set(hashes.values())) > 1:
            raise SystemExit(f"{preset}: runs drawn as one mean have different settings "
                             f"({', '.join(f'{d} {h}' for d, h in hashes.items())}); pass allow_mixed (--allow-mixed) "
                             "to pool them anyway")


def report(plan: list[dict[str, Any]], root: Path, console: Console, out: Path = LEARNING,
           full_plan: list[dict[str, Any]] | None = None, allow_mixed: bool = False) -> None:
    """Rewrite each group's report. An entry's ``compare: [dir, …]`` draws those runs of ``full_plan`` (the
    whole campaign) in its group's report too: the control an ablation is measured against. A run the committed
    report holds evaluations of but ``root`` does not (its directory gone, or started again and not yet as far)
    is carried over from that report: its curve, summary, φ commits and diagnostics as committed."""
    out.mkdir(parents=True, exist_ok=True)
    by_dir = {r["dir"]: r for r in (full_plan or plan)}
    for group in dict.fromkeys(r["group"] for r in plan):
        members = [r for r in plan if r["group"] == group]
        if (out / f"{group}.json").exists() and all(r.get("retired") for r in members):
            console.print(f"kept the committed {group} report: every run of it is retired")
            continue
        records = committed_records(out / f"{group}.json")
        rows = [r for r in members if _has_eval(root / r["dir"]) or r["dir"] in records]
        if not any(_has_eval(root / r["dir"]) for r in rows):  # a run reported only once it has an evaluation
            continue
        # the controls of the runs reported so far (an entry not yet run brings no control of its own)
        compared = [by_dir[d] for d in dict.fromkeys(d for r in rows for d in r.get("compare", []))]
        rows += [r for r in compared if (_has_eval(root / r["dir"]) or r["dir"] in records) and r not in rows]
        gone = [d for d in missing_runs(out / f"{group}.json", root) if d not in records]
        keep = carried(rows, records, root)
        if gone or keep == {r["dir"] for r in rows}:
            why = f"{len(gone)} of its runs are not under {root} ({', '.join(gone)})" if gone else \
                "no run under the root has evaluated past it"
            console.print(f"kept the committed {group} report: {why}")
            continue
        if keep:
            console.print(f"{group}: carried from the committed report: {', '.join(sorted(keep))}")
        if not allow_mixed:
            check_pooled_settings(rows, records, keep, root)
        dirs = {r["dir"]: root / r["dir"] for r in rows if r["dir"] not in keep}
        curves = [_carried_curve(records[r["dir"]]) if r["dir"] in keep else EvalCurve.from_run(dirs[r["dir"]])
                  for r in rows]
        earlier = earlier_runs(rows, records, keep, root)
        draw_curves(rows, curves, earlier, out / group)
        recs = [{**records[r["dir"]], "run": {**records[r["dir"]]["run"], "carried": CARRIED}} if r["dir"] in keep
                else run_record(r, dirs[r["dir"]], c) for r, c in zip(rows, curves, strict=True)]
        (out / f"{group}.json").write_text(json.dumps({
            "group": group, "entries": rows, "machine": machine_info(), "runs": [x["run"] for x in recs],
            # keyed by the entry's dir: a run and its control often share a folder name (PointMaze-v0-s1)
            **{k: {r["dir"]: x[k] for r, x in zip(rows, recs, strict=True)} for k in ("phi_commits", "diagnostics")},
            "earlier_runs": earlier}, indent=2, default=str))
        # what the diagnostics figure draws, thinned, so a lost run's lines can be drawn again (one line, a few kB
        # per run)
        series = {r["dir"]: x["series"] for r, x in zip(rows, recs, strict=True) if x["series"]}
        (out / f"{group}_series.json").write_text(json.dumps(series, separators=(",", ":")) + "\n")
        undrawn = [r["dir"] for r in rows if r["dir"] not in series]
        plot_training_diagnostics([RunDiagnostics.from_json(series[r["dir"]]) for r in rows if r["dir"] in series],
                                  out / f"{group}_diag.png", note=f"not drawn (carried from a committed report that "
                                  f"kept no series): {', '.join(undrawn)}" if undrawn else None)
        console.print(f"wrote {out / group}.{{png,csv,json}}, {group}_diag.png and {group}_series.json")


def status_table(plan: list[dict[str, Any]], root: Path) -> Table:
    table = Table(title=f"campaign in {root}")
    for col in ("group", "dir"):  # the keys a user copies: folded, never cut
        table.add_column(col, overflow="fold", min_width=len(col))
    for col in ("steps", "budget", "state", "last eval", "steps/s (30 min)", "to budget"):
        table.add_column(col, no_wrap=col in ("steps", "budget"))
    for r in plan:
        rd = root / r["dir"]
        steps, state = progress_of(rd, int(r["steps"]))
        for mark in ("retired", "parked"):
            state = f"{mark}: {r[mark]}" if r.get(mark) and state != "finished" else state
        rows = read_metrics(rd / "metrics.jsonl") if (rd / "metrics.jsonl").exists() else []
        evals = [e["eval_success_rate"] for e in rows if "eval_success_rate" in e]
        rate = recent_rate(rows) if state == "unfinished" else None
        # at the recent rate; a run that freezes later runs faster, so this is an upper bound there
        eta = f"{(int(r['steps']) - steps) / rate / 3600:.1f} h" if rate else "-"
        table.add_row(r["group"], r["dir"], f"{steps:,}", f"{int(r['steps']):,}", state,
                      f"{evals[-1]:.2f}" if evals else "-", f"{rate:.0f}" if rate else "-", eta)
    return table


def run_plan(plan_path: Path, root: Path, jobs: int = 2, only: list[str] | None = None, nice: int = 0,
             console: Console | None = None) -> None:
    """Start or resume every live unfinished entry, ``jobs`` at a time, then write each group's report."""
    if not 0 <= nice <= 19:
        raise SystemExit(f"--nice {nice}: it must be from 0 to 19")
    console = console or Console()

    def selected() -> list[dict[str, Any]]:
        whole = load_plan(plan_path)
        return select_entries(whole, only) if only else whole

    run_all(selected(), root, jobs, console, named=only or (), reload=selected, default_nice=nice)
    report_plan(plan_path, root, only, console=console)


def report_plan(plan_path: Path, root: Path, only: list[str] | None = None, earlier_from: str | None = None,
                console: Console | None = None, allow_mixed: bool = False) -> None:
    """Write ``bench/results/learning/<group>.*`` for the plan's groups (``earlier_from``: first adopt earlier runs)."""
    console = console or Console()
    full_plan = load_plan(plan_path)
    plan = select_entries(full_plan, only) if only else full_plan
    if earlier_from:
        for group in dict.fromkeys(r["group"] for r in plan):
            report_json = LEARNING / f"{group}.json"
            try:
                older = committed_report(group, earlier_from)
            except SystemExit:  # the group had no report at that revision
                continue
            if report_json.exists() and (dirs := add_earlier_runs(report_json, older)):
                redraw_curves(report_json)
                console.print(f"{group}: earlier runs adopted from {earlier_from}: {', '.join(dirs)}")
    report(plan, root, console, full_plan=full_plan, allow_mixed=allow_mixed)


def show_status(plan_path: Path, root: Path, only: list[str] | None = None, show_all: bool = False,
                console: Console | None = None) -> None:
    """Each entry's steps, last evaluation, recent env steps/s and time to its budget."""
    full_plan = load_plan(plan_path)
    plan = select_entries(full_plan, only) if only else full_plan
    (console or Console()).print(status_table([r for r in plan if show_all or not r.get("retired")], root))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=Path.home() / "lesc-runs")
    ap.add_argument("--plan", type=Path, default=DEFAULT_PLAN)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="*", help="only entries whose dir starts with, or whose group contains, one of "
                    "these strings (e.g. heldout/AntMaze-v0-s3, heldout/, heldout_PointMaze)")
    ap.add_argument("--nice", type=int, default=0, help="run each trainer at this lower priority (0-19), unless its "
                    "entry sets its own `nice`")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--status", action="store_true")
    ap.add_argument("--all", action="store_true", help="--status: list retired entries too")
    ap.add_argument("--earlier-from", metavar="REV", help="first adopt, as earlier runs, the records of each group's "
                    "report as of git revision REV that a later run of the same entry replaced")
    args = ap.parse_args()
    if not 0 <= args.nice <= 19:
        ap.error(f"--nice {args.nice}: it must be from 0 to 19")
    if args.status:
        show_status(args.plan, args.root, args.only, args.all)
    elif args.report_only:
        report_plan(args.plan, args.root, args.only, args.earlier_from)
    else:
        run_plan(args.plan, args.root, args.jobs, args.only, args.nice)


if __name__ == "__main__":
    main()
