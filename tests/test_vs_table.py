"""lesc_lab/vs_table.py: issue 34's comparison with SB3 SAC+HER, judged only once both systems reached the budget."""

from __future__ import annotations

import json
from pathlib import Path

from lesc_lab.vs_table import env_result, median_first, seed_curves, vs_results


def _run(seed: int, evals: list[tuple[int, float]], wall: float | None = 0.01) -> dict:
    return {"seed": seed, "evals": [list(e) for e in evals], "wall_s_per_step": wall, "cpu_s_per_step": None}


def _curve(points: dict[int, float], budget: int, every: int = 10_000, jitter: int = 0) -> list[tuple[int, float]]:
    """Evaluations every ``every`` steps to ``budget``: ``points`` from each step on (0.0 before the first)."""
    out, v = [], 0.0
    for s in range(every, budget + 1, every):
        v = points.get(s, v)
        out.append((s + jitter, v))
    return out


def _report(systems: dict[str, list[dict]]) -> dict:
    return {"systems": {name: {"runs": runs} for name, runs in systems.items()}}


def test_lesc_evaluations_land_on_the_grid_of_the_interval() -> None:
    curves = seed_curves({"runs": [_run(0, [(10_200, 0.0), (140_400, 1.0), (200_100, 1.0)])]}, 10_000)
    assert curves == [{10_000: 0.0, 140_000: 1.0, 200_000: 1.0}]


def test_a_seed_that_never_reached_counts_as_later_than_any_step() -> None:
    assert median_first([20_000, 30_000, None]) == 30_000
    assert median_first([20_000, None, None]) is None
    assert median_first([]) is None


def test_umaze_needs_lesc_within_twice_sac_her_and_staying() -> None:
    b = 200_000
    sac = [_run(s, _curve({30_000: 1.0, 60_000: 0.0}, b)) for s in range(3)]  # reaches at 30k, does not keep it
    late = [_run(s, _curve({120_000: 1.0}, b, jitter=100)) for s in range(3)]
    found = env_result("PointMaze_UMaze-v3", _report({"lesc": late, "sac-her": sac}))
    assert found["state"] == "not met"  # 120k > 2 × 30k
    assert found["systems"]["sac-her"]["stays"] is False and found["systems"]["lesc"]["stays"] is True
    soon = [_run(s, _curve({60_000: 1.0}, b)) for s in range(3)]
    assert env_result("PointMaze_UMaze-v3", _report({"lesc": soon, "sac-her": sac}))["state"] == "met"
    dips = [_run(s, _curve({60_000: 1.0, 100_000: 0.5, 120_000: 1.0}, b)) for s in range(3)]
    assert env_result("PointMaze_UMaze-v3", _report({"lesc": dips, "sac-her": sac}))["state"] == "not met"
    unfinished = [*sac[:2], _run(2, _curve({30_000: 1.0}, 100_000))]
    assert env_result("PointMaze_UMaze-v3", _report({"lesc": soon, "sac-her": unfinished}))["state"] == "open"


def test_medium_needs_lesc_no_later_and_lesc_must_reach() -> None:
    b = 500_000
    never = [_run(s, _curve({}, b)) for s in range(3)]
    lesc = [_run(s, _curve({140_000: 1.0}, b)) for s in range(3)]
    assert env_result("PointMaze_Medium-v3", _report({"lesc": lesc, "sac-her": never}))["state"] == "met"
    assert env_result("PointMaze_Medium-v3", _report({"lesc": never, "sac-her": never}))["state"] == "not met"
    early = [_run(s, _curve({100_000: 1.0}, b)) for s in range(3)]
    assert env_result("PointMaze_Medium-v3", _report({"lesc": lesc, "sac-her": early}))["state"] == "not met"


def test_large_and_ant_compare_the_means_from_the_midpoint_on() -> None:
    b, e = 1_000_000, 25_000
    sac = [_run(s, _curve({e: 0.2, 600_000: 0.6}, b, e)) for s in range(2)]
    lesc = [_run(s, _curve({400_000: 0.9}, b, e)) for s in range(2)]
    assert env_result("AntMaze_UMaze-v5", _report({"lesc": lesc, "sac-her": sac}))["state"] == "met"
    below = [_run(s, _curve({400_000: 0.9, 700_000: 0.5}, b, e)) for s in range(2)]  # under SAC+HER's 0.6 at 700k
    assert env_result("AntMaze_UMaze-v5", _report({"lesc": below, "sac-her": sac}))["state"] == "not met"


def test_only_the_envs_with_a_committed_report_are_listed(tmp_path: Path) -> None:
    b = 200_000
    runs = [_run(s, _curve({50_000: 1.0}, b)) for s in range(3)]
    (tmp_path / "vs_sac_her_PointMaze_UMaze-v3.json").write_text(json.dumps(_report({"lesc": runs, "sac-her": runs})))
    found = vs_results(tmp_path)
    assert [r["env"] for r in found] == ["PointMaze_UMaze-v3"] and found[0]["state"] == "met"


def test_a_running_seed_is_not_called_never() -> None:
    from lesc_lab.vs_table import markdown, target_row

    b = 200_000
    lesc = [_run(s, _curve({120_000: 1.0}, b)) for s in range(3)]
    sac = [_run(0, _curve({30_000: 1.0}, b)), _run(1, _curve({}, b)), _run(2, _curve({}, 50_000))]
    found = env_result("PointMaze_UMaze-v3", _report({"lesc": lesc, "sac-her": sac}))
    assert found["state"] == "open"
    assert "seeds 30k, never, not by 50k" in target_row(found)[2]
    assert "| 30k, never, not by 50k |" in markdown([found])
