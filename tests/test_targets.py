"""lesc_lab/targets.py: issue 8's targets read from group reports; met only when every run needed has finished."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lesc_lab.targets import check


def _entry(group: str, d: str, seed: int, steps: int, preset: str = "lesc", compare: str | None = None) -> dict:
    e = {"group": group, "dir": d, "env": "lesc/PointMaze-v0", "preset": preset, "seed": seed, "steps": steps}
    return {**e, "compare": [compare]} if compare else e


def _report(results: Path, group: str, runs: dict[str, list[tuple[int, float]]]) -> None:
    results.mkdir(parents=True, exist_ok=True)
    (results / f"{group}.json").write_text(json.dumps(
        {"group": group, "runs": [{"dir": d, "evals": [list(x) for x in ev]} for d, ev in runs.items()]}))


def test_point_needs_every_seed_finished_and_no_dip_after_its_first_high(tmp_path: Path) -> None:
    g = "learn_PointMaze_R32"
    plan = [_entry(g, f"p/s{s}", s, 300) for s in range(3)]
    good = [(100, 0.2), (200, 0.85), (300, 0.95)]
    _report(tmp_path, g, {"p/s0": good, "p/s1": good, "p/s2": [(100, 0.2), (200, 0.85)]})
    assert check(plan, tmp_path)["point"]["state"] == "open"  # s2 has not reached its budget
    _report(tmp_path, g, {"p/s0": good, "p/s1": good, "p/s2": good})
    assert check(plan, tmp_path)["point"]["state"] == "met"
    _report(tmp_path, g, {"p/s0": good, "p/s1": good, "p/s2": [(100, 0.9), (200, 0.4), (300, 1.0)]})
    found = check(plan, tmp_path)["point"]
    assert found["state"] == "not met" and found["seeds"][2]["lowest_after_first"] == 0.4


def test_ant_takes_the_mean_over_seeds_at_common_steps(tmp_path: Path) -> None:
    g = "learn_AntMaze_R31"
    plan = [_entry(g, f"a/s{s}", s, 1000) for s in range(3)]
    plan[0]["retired"] = "finished, run directory lost"  # a retired seed still counts: its results are committed
    _report(tmp_path, g, {"a/s0": [(500, 1.0), (1000, 1.0)], "a/s1": [(500, 1.0), (1000, 1.0)],
                          "a/s2": [(500, 0.0), (1000, 0.5)]})
    found = check(plan, tmp_path)["ant_u"]
    assert found["state"] == "met" and found["mean_first_at"] == 1000  # (1 + 1 + 0.5) / 3 ≥ 0.8 only at 1000
    assert found["seeds"] == [0, 1, 2]
    _report(tmp_path, g, {"a/s0": [(500, 1.0), (1000, 1.0)], "a/s1": [(500, 1.0), (1000, 1.0)],
                          "a/s2": [(500, 1.0)]})
    found = check(plan, tmp_path)["ant_u"]
    assert found["state"] == "open" and found["mean_first_at"] == 500  # reached, but s2 has not run to its budget
    _report(tmp_path, g, {"a/s0": [(500, 1.0), (1000, 1.0)], "a/s1": [(500, 0.0), (1000, 0.0)],
                          "a/s2": [(500, 0.0), (1000, 0.5)]})
    assert check(plan, tmp_path)["ant_u"]["state"] == "not met"


def test_an_ablation_counts_once_it_reached_its_budget(tmp_path: Path) -> None:
    g = "learn_AntMaze_R31_ablations"
    plan = [_entry("learn_AntMaze_R31", "a/s0", 0, 1000),
            _entry(g, "abl/novelty-only-s0", 0, 1000, "novelty-only", compare="a/s0"),
            _entry(g, "abl/no-explore-s0", 0, 1000, "no-explore", compare="a/s0")]
    lesc = [(500, 0.5), (1000, 1.0)]
    _report(tmp_path, g, {"a/s0": lesc, "abl/novelty-only-s0": [(500, 0.2), (1000, 0.4)],
                          "abl/no-explore-s0": [(500, 0.6)]})
    found = check(plan, tmp_path)["ablations"]
    assert found["state"] == "open"  # no-explore is above lesc so far, but has not finished
    assert [r["common_evals"] for r in found["ablations"]] == [2, 1]
    _report(tmp_path, g, {"a/s0": lesc, "abl/novelty-only-s0": [(500, 0.2), (1000, 0.4)],
                          "abl/no-explore-s0": [(500, 0.6), (1000, 0.95)]})
    found = check(plan, tmp_path)["ablations"]
    assert found["state"] == "not met" and found["ablations"][1]["ablation_mean"] == pytest.approx(0.775)


def test_an_earlier_run_of_an_ablation_is_listed_beside_it_and_not_counted(tmp_path: Path) -> None:
    g = "learn_AntMaze_R31_ablations"
    plan = [_entry("learn_AntMaze_R31", "a/s0", 0, 1000),
            _entry(g, "abl/novelty-only-s0", 0, 1000, "novelty-only", compare="a/s0")]
    _report(tmp_path, g, {"a/s0": [(500, 0.5), (1000, 1.0)], "abl/novelty-only-s0": [(500, 0.0), (1000, 0.2)]})
    rep = json.loads((tmp_path / f"{g}.json").read_text())
    rep["earlier_runs"] = {"abl/novelty-only-s0": [{"dir": "abl/novelty-only-s0", "evals": [[500, 0.9]]}]}
    (tmp_path / f"{g}.json").write_text(json.dumps(rep))
    (row,) = check(plan, tmp_path)["ablations"]["ablations"]
    assert row["lesc_above"] and row["ablation_mean"] == pytest.approx(0.1)
    assert row["earlier_runs"] == [{"common_evals": 1, "up_to": 500, "lesc_mean": 0.5, "ablation_mean": 0.9}]


def test_each_target_names_a_group_of_the_committed_plan() -> None:
    from lesc_lab.campaign import ARCHIVE, DEFAULT_PLAN, load_plan
    from lesc_lab.targets import TARGETS

    plan = [*load_plan(ARCHIVE), *load_plan(DEFAULT_PLAN)]
    for name, spec in TARGETS.items():
        for group in spec.get("groups", [spec.get("group")]):
            assert any(r["group"] == group and not r.get("parked") for r in plan), (name, group)


def test_the_readme_results_table_is_the_generated_one(tmp_path: Path) -> None:
    """README.md's results table is `lesc_lab.targets --readme` over the committed reports, so it cannot go stale."""
    from lesc_lab.campaign import ARCHIVE, DEFAULT_PLAN, load_plan
    from lesc_lab.targets import BEGIN, END, check, markdown

    root = Path(__file__).resolve().parents[1]
    found = check([*load_plan(ARCHIVE), *load_plan(DEFAULT_PLAN)], root / "bench" / "results" / "learning")
    text = (root / "README.md").read_text()
    assert text.split(BEGIN, 1)[1].split(END, 1)[0].strip() == markdown(found)
    committed = root / "bench" / "results" / "learning" / "targets.json"
    assert json.loads(committed.read_text()) == json.loads(json.dumps(found))
    from lesc_lab import maze_table

    block = text.split(maze_table.BEGIN, 1)[1].split(maze_table.END, 1)[0].strip()
    assert block == maze_table.markdown(found["maze_table"])
    from lesc_lab import vs_table

    block = text.split(vs_table.BEGIN, 1)[1].split(vs_table.END, 1)[0].strip()
    assert block == vs_table.markdown(found["vs_sac_her"])


def test_maze_rows_mean_and_interval_over_the_seeds_that_reached_each_step() -> None:
    from lesc_lab.maze_table import group_row, markdown

    entries = [{"dir": f"d{s}", "seed": s, "steps": 1_000_000} for s in (0, 3, 4)]
    evals = {"d0": [(500_000, 0.9), (1_000_000, 1.0)], "d3": [(500_000, 0.7), (1_000_000, 0.8)],
             "d4": [(500_000, 0.8)]}  # seed 4 still running: it counts at 500k, not at 1M
    row = group_row("Ant Maze U", "g", "s", entries, evals)
    assert row["heldout"] == [3, 4] and row["started"] == 3 and row["last_step"] == 1_000_000
    assert row["at_500k"]["n"] == 3 and abs(row["at_500k"]["mean"] - 0.8) < 1e-12
    assert abs(row["at_500k"]["half_width"] - 4.302652729749464 * 0.1 / 3 ** 0.5) < 1e-9  # t(0.975, 2) · sd / √n
    assert row["at_1M"]["n"] == 2 and abs(row["at_1M"]["mean"] - 0.9) < 1e-12
    assert row["first_mean_at_0.8"] == 500_000
    assert "0, **3**, **4**" in markdown([row]) and "1M of 1M (3 of 3 started)" in markdown([row])
