"""lesc_lab/plan_probe.py: the geodesic progress measure and a probe of a real checkpoint with its buffer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lesc_lab.plan_probe import (
    RULES,
    Geodesic,
    episode_progress,
    inside_walls_m,
    paired_by_alpha,
    parse_variant,
    plot,
    probe,
    progress_by_band,
    segment_progress,
    subgoal_reach,
    summarise,
)
from services.run.restore import load_planner
from services.run.runio import find_checkpoint
from tests.test_trainer import make_cfg, train


def test_geodesic_follows_the_u_not_the_straight_line() -> None:
    goal = np.array([0.0, 8.0])
    geo = Geodesic("lesc/AntMaze-v0", goal)
    assert geo(goal) == 0.0
    # along the U from the goal: top arm, right arm, bottom arm; the start is 8 m away in a straight line
    along = [geo(np.array(p)) for p in ((4.0, 8.0), (8.0, 8.0), (8.0, 4.0), (8.0, 0.0), (4.0, 0.0), (0.0, 0.0))]
    assert along == sorted(along) and along[0] == pytest.approx(4.0, abs=0.3)
    assert along[-1] > 16.0  # around the wall, not through it


def test_inside_walls_measures_the_metres_a_straight_edge_runs_through_walls() -> None:
    """On the U (inner wall x ∈ [−2, 6], y ∈ [2, 6]): straight through it 4 m, along the bottom arm and
    around the turn 0, one segment per pair of consecutive points."""
    geom = Geodesic("lesc/AntMaze-v0", np.array([0.0, 8.0])).geometry
    through = inside_walls_m(geom, np.array([[2.0, 0.0], [2.0, 8.0]]))
    assert through.shape == (1,) and abs(through[0] - 4.0) < 0.06
    around = inside_walls_m(geom, np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]]))
    assert around.shape == (3,) and (around == 0.0).all()
    assert inside_walls_m(geom, np.array([[1.0, 1.0]])).shape == (0,)


def test_probe_a_checkpoint_under_both_rules(tmp_path: Path) -> None:
    cfg = make_cfg(steps=1000, extra=["eval.episodes=1", "plan.min_pool_episodes=1"])
    train(tmp_path, cfg, save_buffer=True)
    _, learner, planner = load_planner(find_checkpoint(tmp_path, "latest"))
    rows = probe(learner.cfg, learner, planner, decisions=6)
    assert [r["rule"] for r in rows] == list(RULES) * 6
    summary = summarise(rows)
    assert set(summary) == set(RULES)
    for rule in RULES:
        s = summary[rule]
        assert s["decisions"] == 6 and 0.0 <= s["path_found"] <= 1.0 and s["state_geo_m"] > 0.0
        assert 0.0 <= s["cand_through_wall"] <= 1.0
    assert all(r["path_wall_m"] >= 0.0 and r["cand_wall_m"] >= 0.0 for r in rows if r["status"] == "ok")
    # both rules saw the same draws: the same path verdict, decision by decision
    ok = [(a, b) for a, b in zip(rows[::2], rows[1::2], strict=True) if a["status"] == b["status"] == "ok"]
    assert ok and all(a["path_found"] == b["path_found"] and a["path_nodes"] == b["path_nodes"] for a, b in ok)
    # every segment of every training episode is counted once, under the source that chose its subgoal
    n_train = learner.replay.train_slots().size
    goal = learner.replay.episode(int(learner.replay.train_slots()[-1])).goal
    segments = segment_progress(learner, Geodesic(learner.cfg.env, goal), episodes=n_train)
    assert sum(v["segments"] for v in segments.values()) == n_train * -(-learner.core.T // learner.core.c)
    assert set(segments) <= {"policy", "random", "explore", "fallback", "none"}
    reach = subgoal_reach(learner, episodes=n_train)
    assert {k: v["segments"] for k, v in reach.items()} == {k: v["segments"] for k, v in segments.items()}
    assert all(0.0 <= v["within_delta"] <= v["within_2delta"] <= 1.0 for v in reach.values())
    assert all(0.0 <= v["a_within_delta"] <= 1.0 and v["xy_moved_median_m"] >= 0.0 for v in reach.values())


def test_variants_change_only_the_settings_they_name(tmp_path: Path) -> None:
    cfg = make_cfg(steps=1000, extra=["eval.episodes=1", "plan.min_pool_episodes=1"])
    train(tmp_path, cfg, save_buffer=True)
    _, learner, planner = load_planner(find_checkpoint(tmp_path, "latest"))
    variants = ("own:", "alpha0:explore.alpha_mode=fixed,explore.fixed_alpha=0", "few:task.n_cov=3",
                "reach:plan.edges=experienced,plan.reach_candidates=true")
    rows = probe(learner.cfg, learner, planner, decisions=4, variants=variants)
    names = ("own", "alpha0", "few", "reach")
    assert [r["rule"] for r in rows] == list(names) * 4
    ok = {name: [r for r in rows if r["rule"] == name and r["status"] == "ok"] for name in names}
    assert ok["alpha0"] and all(r["alpha"] == 0.0 for r in ok["alpha0"])
    assert all(r["path_nodes"] <= 3 + 1 for r in ok["few"])  # at most the 3 landmarks and the goal
    assert all(r["reach_cut"] == 0 for r in ok["own"]) and all(r["reach_cut"] >= 0 for r in ok["reach"])
    assert planner.reach_index() is None  # the variant's index is not used under the checkpoint's own settings
    plot(planner, learner, learner.cfg, tmp_path / "probe.png", ("own:", "reach:plan.edges=experienced"))
    assert (tmp_path / "probe.png").stat().st_size > 10_000 and planner.cfg.plan.edges == "value"
    assert planner.cfg is not None and planner.cfg.task.n_cov == learner.cfg.task.n_cov  # restored after
    with pytest.raises(SystemExit, match="task.n_cov"):
        parse_variant("bad:task.n_cov=0", learner.cfg)
    with pytest.raises(SystemExit, match="NAME"):
        parse_variant("no name:task.n_cov=3", learner.cfg)


def test_episode_progress_is_measured_along_the_maze(tmp_path: Path) -> None:
    geo = Geodesic("lesc/AntMaze-v0", np.array([0.0, 8.0]))
    pts = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [4.0, 8.0]])
    assert np.allclose(geo.many(pts), [geo(p) for p in pts])
    cfg = make_cfg(steps=1000, extra=["eval.episodes=1", "plan.min_pool_episodes=1"])
    train(tmp_path, cfg, save_buffer=True)
    _, learner, _ = load_planner(find_checkpoint(tmp_path, "latest"))
    n_train = int(learner.replay.train_slots().size)
    out = episode_progress(learner, Geodesic(learner.cfg.env, learner.replay.episode(0).goal), episodes=n_train)
    assert out["episodes"] == n_train
    assert 0.0 <= out["progress_mean_m"] <= out["progress_p90_m"] <= out["progress_max_m"]
    assert 0.0 <= out["within_8m_of_goal"] <= 1.0 and out["closest_m"] >= 0.0
    geo = Geodesic(learner.cfg.env, learner.replay.episode(0).goal)
    bands = progress_by_band(learner, geo, episodes=n_train)  # the bands cover [0, 100) m: every segment once
    assert sum(b["segments"] for b in bands.values()) == n_train * -(-learner.replay.T // learner.core.c)
    assert sum(b["share"] for b in bands.values()) == pytest.approx(1.0)
    by_source = segment_progress(learner, geo, episodes=n_train)
    total = sum(v["segments"] * v["progress_m"] for v in by_source.values())
    assert sum(b["segments"] * b["progress_m"] for b in bands.values() if b["segments"]) == pytest.approx(total)


def test_paired_by_alpha_bins_by_the_first_variants_alpha() -> None:
    def row(rule: str, alpha: float, gain: float) -> dict[str, object]:
        return {"rule": rule, "status": "ok", "alpha": alpha, "state_geo_m": 10.0, "cand_geo_m": 10.0 - gain}

    rows = [row("state", 0.1, 0.2), row("fixed", 0.0, 0.3),
            row("state", 0.9, 0.1), row("fixed", 0.0, 2.0),
            row("state", 0.7, 0.3), {"rule": "fixed", "status": "no_candidates"}]  # dropped: not answered by all
    assert paired_by_alpha([]) == {}
    out = paired_by_alpha(rows)
    assert out["state_alpha_0-0.2"] == {"decisions": 1, "state": pytest.approx(0.2), "fixed": pytest.approx(0.3)}
    assert out["state_alpha_0.4-1"] == {"decisions": 1, "state": pytest.approx(0.1), "fixed": pytest.approx(2.0)}
    assert out["state_alpha_0.2-0.4"]["decisions"] == 0


def test_progress_by_band_counts_each_segment_once_when_c_divides_t() -> None:
    """T = 20, c = 5: four segments per episode, each from its start to min(t + c, T); their gains add up to
    the episode's, here a walk along the U's bottom arm from (0, 0) to (4, 0)."""
    from types import SimpleNamespace

    from lesc_core.agent.replay import Episode, EpisodeReplay

    T, c = 20, 5
    rb = EpisodeReplay(2 * T, T, 3, 2)
    xy = np.stack([np.linspace(0.0, 4.0, T + 1), np.zeros(T + 1)], 1).astype(np.float32)
    obs = np.concatenate([xy, np.zeros((T + 1, 1), np.float32)], 1)
    zeros = np.zeros(T, np.float32)
    rb.add(Episode(obs=obs, xy=xy, action=np.zeros((T, 2), np.float32), reward=zeros, success=zeros.astype(bool),
                   hl_action=np.zeros((T, 2), np.float32), hl_t0=(np.arange(T) // c * c).astype(np.int32),
                   hl_source=np.zeros(T, np.uint8), goal=np.array([0.0, 8.0], np.float32)))
    geo = Geodesic("lesc/AntMaze-v0", np.array([0.0, 8.0]))
    probe = SimpleNamespace(replay=rb, cfg=SimpleNamespace(task=SimpleNamespace(c=c)))  # what it reads of a learner
    bands = progress_by_band(probe, geo, episodes=1)
    assert sum(b["segments"] for b in bands.values()) == T // c
    gained = sum(b["segments"] * b["progress_m"] for b in bands.values() if b["segments"])
    assert gained == pytest.approx(geo(xy[0]) - geo(xy[-1]))


def test_plan_speed_times_both_edge_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """bench/plan_speed.py on a real checkpoint: both settings decide from the same starts, and the JSON holds
    each one's stage times and their ratio."""
    import json

    from bench import plan_speed

    cfg = make_cfg(steps=1000, extra=["eval.episodes=1", "plan.min_pool_episodes=1"])
    train(tmp_path / "run", cfg, save_buffer=True)
    out = tmp_path / "speed.json"
    monkeypatch.setattr("sys.argv", ["plan_speed.py", "--run-dir", str(tmp_path / "run"), "--decisions", "3",
                                     "--out", str(out)])
    plan_speed.main()
    got = json.loads(out.read_text())
    assert got["decisions"] == 3 and set(got["median_ms"]) == {"value", "experienced"}
    assert all(t["total"] > 0 for t in got["median_ms"].values()) and got["total_ratio"] > 0
