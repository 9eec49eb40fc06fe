"""Figures from real tiny runs: learning curves (PNG + CSV) and the measure figure (Figure 3)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from lesc_core.config import resolve_config
from services.analysis import plots
from services.analysis.plots import plot_curves, plot_measures
from services.run.runio import find_checkpoint
from services.run.serial import run_serial

OVERRIDES = [
    "pretrain.episodes=2", "phi.round0_steps=200", "value.pretrain_steps=100", "eval.every=1000",
    "eval.episodes=2", "phi.round_interval=2", "phi.steps_per_round=100", "value.catchup_steps=50",
    "explore.hl_warmup_episodes=2", "plan.min_pool_episodes=2",
    # fewer updates and smaller nets keep the two runs short; the figures do not need them trained
    "utd.low=0.1", "value.utd=0.1", "rnd.utd=0.2", "low.hidden=[64,64]", "high.hidden=[64,64]",
    "value.hidden=[64,64]", "rnd.hidden=[32,32]", "plan.n_draw=200", "plan.n_candidates=500",
]
ENV = "lesc/PointMaze-v0"


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two real 3000-step runs of one preset: seed 1 with ``buffer.npz``, seed 2 without."""
    root = tmp_path_factory.mktemp("plots")
    out = {}
    for seed, buffer in ((1, True), (2, False)):
        cfg = resolve_config({}, OVERRIDES, env=ENV, max_env_steps=3000, seed=seed)
        run_serial(cfg, root / f"s{seed}", save_buffer=buffer, progress=False)
        out[f"s{seed}"] = root / f"s{seed}"
    return out


def _png(path: Path) -> None:
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_curves_two_seeds(runs: dict[str, Path], tmp_path: Path) -> None:
    png, table = tmp_path / "curves.png", tmp_path / "curves.csv"
    plot_curves([runs["s1"], runs["s2"]], png, csv=table)
    _png(png)
    rows = _read_csv(table)
    assert list(rows[0]) == ["env", "preset", "env_steps", "mean", "ci_low", "ci_high", "n_runs"]
    assert [int(r["env_steps"]) for r in rows] == [1000, 2000, 3000]
    for r in rows:
        assert (r["env"], r["preset"], r["n_runs"]) == (ENV, "lesc", "2")
        assert 0.0 <= float(r["mean"]) <= 1.0
        assert float(r["ci_low"]) <= float(r["mean"]) <= float(r["ci_high"])


def _fake_run(src: Path, dst: Path, evals: list[tuple[int, float]]) -> Path:
    """A run directory with ``src``'s config and the given (env_steps, success rate) eval lines."""
    dst.mkdir(parents=True)
    shutil.copy(src / "config.yaml", dst / "config.yaml")
    lines = [{"role": "learner", "env_steps": 10, "loss": 1.0}]
    lines += [{"role": "evaluator", "env_steps": s, "eval_success_rate": v} for s, v in evals]
    (dst / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines) + '{"torn')
    return dst


def test_curves_interval_and_union_grid(runs: dict[str, Path], tmp_path: Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    a = _fake_run(runs["s1"], tmp_path / "a", [(1000, 0.2), (2000, 0.4), (3000, 0.6)])
    b = _fake_run(runs["s1"], tmp_path / "b", [(1000, 0.4), (2000, 0.8), (3000, 1.0)])
    c = _fake_run(runs["s1"], tmp_path / "c", [(1500, 0.5), (3000, 0.8)])  # other milestones
    plot_curves([a, b], tmp_path / "ab.png", csv=tmp_path / "ab.csv")
    rows = _read_csv(tmp_path / "ab.csv")
    half = stats.t.ppf(0.975, 1) * np.std([0.2, 0.4], ddof=1) / np.sqrt(2)
    assert float(rows[0]["mean"]) == pytest.approx(0.3)
    assert float(rows[0]["ci_low"]) == pytest.approx(0.3 - half)
    assert float(rows[0]["ci_high"]) == pytest.approx(0.3 + half)
    figures: list = []
    savefig = plots.Figure.savefig

    def keep(fig: plots.Figure, *args: object, **kwargs: object) -> None:  # keep the figure to read its legend
        figures.append(fig)
        savefig(fig, *args, **kwargs)

    monkeypatch.setattr(plots.Figure, "savefig", keep)
    plot_curves([a, b, c], tmp_path / "abc.png", csv=tmp_path / "abc.csv")
    legend = figures[0].axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["lesc (n=2–3)"]  # n differs by step: its range
    rows = {int(r["env_steps"]): r for r in _read_csv(tmp_path / "abc.csv")}
    assert sorted(rows) == [1000, 1500, 2000, 3000]
    assert rows[1000]["n_runs"] == "2"  # c starts at 1500: not extrapolated
    assert float(rows[1500]["mean"]) == pytest.approx((0.3 + 0.6 + 0.5) / 3)  # a, b interpolated
    assert rows[3000]["n_runs"] == "3"
    _png(tmp_path / "abc.png")


def test_curves_labelled_arms(runs: dict[str, Path], tmp_path: Path) -> None:
    """The arms of an A/B share a preset; ``labels`` gives each its own line instead of one mean."""
    a = _fake_run(runs["s1"], tmp_path / "a", [(1000, 0.2), (2000, 0.4)])
    b = _fake_run(runs["s1"], tmp_path / "b", [(1000, 0.6), (2000, 1.0)])
    plot_curves([a, b], tmp_path / "arms.png", csv=tmp_path / "arms.csv", labels=["control", "variant"])
    rows = _read_csv(tmp_path / "arms.csv")
    assert [(r["preset"], r["env_steps"], float(r["mean"]), r["n_runs"]) for r in rows] == [
        ("control", "1000", 0.2, "1"), ("control", "2000", 0.4, "1"),
        ("variant", "1000", 0.6, "1"), ("variant", "2000", 1.0, "1")]
    _png(tmp_path / "arms.png")
    with pytest.raises(ValueError, match="1 labels for 2 runs"):
        plot_curves([a, b], tmp_path / "x.png", labels=["one"])


def test_curves_without_eval_lines(runs: dict[str, Path], tmp_path: Path) -> None:
    bad = _fake_run(runs["s1"], tmp_path / "noeval", [])
    with pytest.raises(ValueError, match="no evaluator lines"):
        plot_curves([runs["s1"], bad], tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()
    with pytest.raises(FileNotFoundError, match="no config.yaml"):
        plot_curves([tmp_path / "missing"], tmp_path / "x.png")


def test_measures_with_buffer(runs: dict[str, Path], tmp_path: Path) -> None:
    assert (find_checkpoint(runs["s1"]) / "buffer.npz").exists()
    plot_measures(runs["s1"], tmp_path / "m1.png")
    _png(tmp_path / "m1.png")
    plot_measures(runs["s1"], tmp_path / "m2.png", seed=3, state_xy=(7.0, 0.0))
    _png(tmp_path / "m2.png")


def test_measures_without_buffer(runs: dict[str, Path], tmp_path: Path) -> None:
    assert not (find_checkpoint(runs["s2"]) / "buffer.npz").exists()
    plot_measures(runs["s2"], tmp_path / "m.png", checkpoint=str(find_checkpoint(runs["s2"])))
    _png(tmp_path / "m.png")


def test_training_diagnostics(runs: dict[str, Path], tmp_path: Path) -> None:
    """Rolling means match a hand computation from metrics.jsonl, and the figure is written."""
    from services.analysis.diagnostics import plot_training_diagnostics, summarize_diagnostics, training_diagnostics
    from services.run.runio import read_metrics

    rows = [r for r in read_metrics(runs["s1"] / "metrics.jsonl")
            if r.get("role") == "actor" and r.get("kind") == "train"]
    assert rows and all(r["max_travel"] > 0 and "subgoal_dist_end" in r and r["maze_progress"] >= 0 for r in rows)
    diag = training_diagnostics(runs["s1"], window=2)
    travel = np.array([r["max_travel"] for r in rows])
    steps, rolled = diag["max_travel"]
    assert list(steps) == [r["env_steps"] for r in rows]
    assert rolled[0] == pytest.approx(travel[0])
    if len(travel) > 1:
        assert rolled[1] == pytest.approx(travel[:2].mean())
        assert rolled[-1] == pytest.approx(travel[-2:].mean())
    # exploration fields: only the episodes that made exploratory decisions, in order
    explored = [r for r in rows if r.get("path_found") is not None]
    assert len(diag["path_found"][0]) == len(explored)
    assert all(r.get("outward_step") is not None for r in explored if r.get("explore", 0) > 0)
    summary = summarize_diagnostics(runs["s1"], last=3)
    assert summary["episodes_in_window"] == min(3, len(rows))
    assert summary["last3_max_travel"] == pytest.approx(travel[-3:].mean())
    png = tmp_path / "diag.png"
    plot_training_diagnostics([runs["s1"], runs["s2"]], png)
    _png(png)


def test_diagnostic_series_survive_the_report_thinned_and_draw_the_same_lines(
        runs: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A report keeps a run's diagnostics as thinned JSON series; they draw the run again without its directory."""
    import json

    from matplotlib.figure import Figure

    from services.analysis.diagnostics import RunDiagnostics, plot_training_diagnostics

    texts: list[str] = []
    figure_text = Figure.text
    monkeypatch.setattr(Figure, "text", lambda self, x, y, s, *a, **k: texts.append(s) or figure_text(self, x, y, s,
                                                                                                        *a, **k))

    full = RunDiagnostics.from_run(runs["s1"])
    rec = json.loads(json.dumps(full.to_json(points=3)))
    back = RunDiagnostics.from_json(rec)
    x, y = full.train["max_travel"]
    bx, by = back.train["max_travel"]
    assert len(bx) <= 4 and bx[0] == x[0] and bx[-1] == x[-1]  # every k-th point and the last
    assert by[-1] == pytest.approx(y[-1], rel=1e-3)
    assert np.array_equal(back.commits["env_steps"], full.commits["env_steps"])
    png = tmp_path / "diag.png"
    plot_training_diagnostics([back, runs["s2"]], png, note="not drawn: ab/lost")
    _png(png)
    assert "not drawn: ab/lost" in texts  # the figure names the runs it cannot draw


def test_the_validation_evaluations_are_drawn_apart_from_the_reported_ones(tmp_path: Path) -> None:
    """issue 33: the freeze's validation evaluations come back as their own curve, never in the reported one."""
    from lesc_core.config import resolve_config
    from services.analysis.plots import EvalCurve, plot_curves
    from services.run.runio import MetricsWriter, write_config

    run = tmp_path / "run"
    write_config(run, resolve_config({}, ["freeze.success=0.9"], env="lesc/PointMaze-v0"))
    w = MetricsWriter(run / "metrics.jsonl", tensorboard=False)
    for step, rep, val in ((25_000, 0.1, 0.3), (50_000, 0.5, 0.9)):
        w({"role": "evaluator", "eval": "validation", "env_steps": step, "validation_success_rate": val})
        w({"role": "evaluator", "eval": "report", "env_steps": step, "eval_success_rate": rep})
    w.close()
    c = EvalCurve.from_run(run)
    assert c.success.tolist() == [0.1, 0.5] and c.val_success.tolist() == [0.3, 0.9]
    assert c.val_steps.tolist() == [25_000, 50_000]
    plot_curves([run], tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 5_000
