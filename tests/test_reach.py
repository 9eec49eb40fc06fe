"""R22 (lesc_core/planning/reach.py): edges the pool has travelled, and a planner that keeps only those."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lesc_core.envs import geometry_of
from lesc_core.planning.decision import PlanPool, PlanQuery, PlanSettings, SubgoalDecision
from lesc_core.planning.planner_core import plan_subgoal
from lesc_core.planning.reach import ReachIndex, cell_codes, episode_pairs, steps_for_tau
from lesc_lab.plan_probe import inside_walls_m

GAMMA, TAU = 0.99, 63.0


def test_steps_for_tau_inverts_the_discounted_step_count() -> None:
    """−V(k) = (1 − γ^k)/(1 − γ) (docs/algorithm.md §3.7): k(τ) is the last k within τ."""
    for tau in (10.0, 38.0, 63.0, 90.0):
        k = steps_for_tau(tau, GAMMA)
        assert (1 - GAMMA**k) / (1 - GAMMA) <= tau < (1 - GAMMA ** (k + 1)) / (1 - GAMMA)
    assert steps_for_tau(63.0, GAMMA) == 98
    assert steps_for_tau(100.0, GAMMA) >= 10**9  # the clamp: any length
    with pytest.raises(ValueError):
        steps_for_tau(-1.0, GAMMA)


def test_episode_pairs_go_forward_and_only_within_k_steps() -> None:
    """A walk along x at 0.02 m/step through 1 m cells: 50 steps per cell, so K = 98 reaches the next two cells
    (the boundary step of the third is 101 steps after the first cell's last one), never one behind."""
    xy = np.stack([np.arange(500) * 0.02, np.full(500, 0.5)], axis=1)
    codes = cell_codes(xy, 1.0)
    index = ReachIndex(1.0, 98)
    index.add("walk", xy)
    reached = index.reached(np.array([[0.5, 0.5]]), np.array([[1.5, 0.5], [2.5, 0.5], [3.5, 0.5], [0.9, 0.1]]))[0]
    assert reached.tolist() == [True, True, False, True]  # the last: the same cell
    assert not index.reached(np.array([[2.5, 0.5]]), np.array([[1.5, 0.5]]))[0, 0]  # not backwards
    pairs = episode_pairs(codes, 98)
    assert pairs.size == 2 * 9 - 1 and (np.diff(pairs) > 0).all()  # 10 cells: i → i+1, i+2; sorted unique
    assert episode_pairs(codes[:1], 98).size == 0


def test_only_the_source_is_widened() -> None:
    xy = np.stack([np.arange(100) * 0.02, np.full(100, 0.5)], axis=1)  # cells (0, 0) and (1, 0)
    index = ReachIndex(1.0, 98)
    index.add("walk", xy)
    beside = np.array([[0.5, 1.5]])  # one cell above the walk's first cell
    assert not index.reached(beside, np.array([[1.5, 0.5]]))[0, 0]
    assert index.reached(beside, np.array([[1.5, 0.5]]), src_radius=1)[0, 0]
    assert not index.reached(np.array([[0.5, 0.5]]), np.array([[1.5, 2.5]]), src_radius=1)[0, 0]


def test_index_follows_the_episodes_it_holds() -> None:
    index = ReachIndex(1.0, 98)
    a = np.stack([np.arange(100) * 0.02, np.full(100, 0.5)], axis=1)
    index.add("a", a)
    index.add("b", a + [0.0, 5.0])
    src, dst = np.array([[0.5, 0.5], [0.5, 5.5]]), np.array([[1.5, 0.5], [1.5, 5.5]])
    assert index.reached(src, dst).tolist() == [[True, False], [False, True]]
    index.remove("a")
    index.remove("never there")
    assert len(index) == 1 and index.reached(src, dst).tolist() == [[False, False], [False, True]]
    with pytest.raises(ValueError):
        ReachIndex(0.0, 10)


class WallBlindV:
    """V from the straight-line distance at 0.1 m/step: 8 m between the two arms' centre lines is 80 steps, within
    τ = 63 (98 steps), although the corridor makes it at least 16 m."""

    def __call__(self, states: np.ndarray, goals: np.ndarray, states_phi: np.ndarray) -> np.ndarray:
        k = np.linalg.norm(states[:, :2] - goals, axis=1) / 0.1
        return -(1 - GAMMA**k) / (1 - GAMMA)


def u_route_episodes(step: float = 0.0625, length: int = 96) -> list[np.ndarray]:
    """xy paths along the Ant Maze U's corridor centre, (0, 0) → (8, 0) → (8, 8) → (0, 8), cut into overlapping
    episodes of ``length`` steps (each ≈ 6 m, so none spans the 18 m between the arms' facing sides)."""
    corners = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])
    path = [corners[:1]]
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        n = int(round(np.linalg.norm(b - a) / step))
        path.append(a + (np.arange(1, n + 1) / n)[:, None] * (b - a))
    route = np.concatenate(path)
    return [route[i:i + length] for i in range(0, len(route) - length // 2, length // 2)]


def plan_on(pool_xy: np.ndarray, state: np.ndarray, goal: np.ndarray, value_fn: object, reach: ReachIndex | None,
            *, want_candidates: bool = False, count_reach_cut: bool = False, **settings: object) -> SubgoalDecision:
    """One decision on a pool whose φ is its xy (novelty 0), with the places R22 needs; ``settings``:
    :class:`PlanSettings` fields besides τ."""
    query = PlanQuery(obs=state, phi=state, goal_phi=goal, xy=state, goal_xy=goal, want_candidates=want_candidates,
                      count_reach_cut=count_reach_cut)
    pool = PlanPool(obs=pool_xy, phi=pool_xy, novelty=np.zeros(len(pool_xy)), xy=pool_xy, reach=reach)
    return plan_subgoal(np.random.default_rng(0), query, pool, PlanSettings(tau=TAU, **settings), value_fn)


def u_route_pool() -> tuple[np.ndarray, ReachIndex]:
    """The U-route episodes as one pool, (P, 2) xy (also used as φ), and R22's index of them (K = k(τ))."""
    episodes = u_route_episodes()
    index = ReachIndex(1.0, steps_for_tau(TAU, GAMMA))
    for k, ep in enumerate(episodes):
        index.add(str(k), ep)
    return np.concatenate(episodes), index


@pytest.mark.parametrize("with_reach", [False, True])
def test_a_wall_blind_value_plans_through_the_wall_unless_edges_were_travelled(with_reach: bool) -> None:
    """On the U with a V blind to walls, Algorithm 1's path from the bottom arm jumps the inner wall; with R22
    every edge of the path lies in the corridor and the path still reaches the goal."""
    geometry = geometry_of("lesc/AntMaze-v0")
    pool_xy, index = u_route_pool()
    state, goal = np.array([2.0, 0.0]), np.array([0.0, 8.0])
    d = plan_on(pool_xy, state, goal, WallBlindV(), index if with_reach else None, n_draw=len(pool_xy), n_cov=40,
                r_g=20.0, count_reach_cut=True)
    assert d.path_found
    polyline = np.array([state] + [pool_xy[n.index] if n.index >= 0 else goal for n in d.path])
    worst = inside_walls_m(geometry, polyline).max()
    if with_reach:
        assert worst < 0.5 and d.reach_cut > 0
    else:
        assert worst > 1.0 and d.reach_cut == 0


def test_plan_subgoal_needs_the_places_with_reach() -> None:
    xy = np.zeros((4, 2))
    with pytest.raises(ValueError, match="reach needs"):
        plan_subgoal(np.random.default_rng(0), PlanQuery(obs=xy[0], phi=xy[0], goal_phi=xy[0]),
                     PlanPool(obs=xy, phi=xy, novelty=np.zeros(4), reach=ReachIndex(1.0, 10)),
                     PlanSettings(tau=TAU, n_cov=2), WallBlindV())


def test_the_planner_keeps_its_index_with_its_pool() -> None:
    """Planner under ``plan.edges=experienced``: the index holds exactly the pool's episodes after evictions,
    and is rebuilt when ``reach_cell`` changes."""
    from lesc_core.roles.learner import Learner, encode_pool_episode
    from lesc_core.roles.planner import Planner
    from lesc_core.wire.transport import InMemoryTransport
    from tests.test_replay import make_episode
    from tests.test_roles import make_cfg

    T, rng = 50, np.random.default_rng(3)
    cfg = make_cfg("plan.pool_episodes=3", "plan.edges=experienced")
    learner, planner = Learner(cfg, InMemoryTransport(), serial=True), Planner(cfg, InMemoryTransport())
    assert planner.reach_index() is not None and len(planner.reach_index()) == 0
    for name in [f"t{i}" for i in range(5)]:
        ep = make_episode(len(learner.core.outbox), T, 5, rng, kind="train")
        ep.obs = np.zeros((T + 1, 6), np.float32)
        ep.xy = np.stack([np.arange(T + 1) * 0.05, np.zeros(T + 1)], 1).astype(np.float32)
        learner.core._insert(name, ep)
    for entry in learner.core.outbox:
        assert planner.add_pool_episode(encode_pool_episode(entry))
    assert json.loads(learner.pool_manifest()) == list(planner.pool) == ["t2", "t3", "t4"]
    assert sorted(planner.reach_index()._pairs) == ["t2", "t3", "t4"]
    planner.cfg = make_cfg("plan.pool_episodes=3", "plan.edges=experienced", "plan.reach_cell=0.5")
    assert planner.reach_index().cell == 0.5 and len(planner.reach_index()) == 3
    planner.cfg = make_cfg("plan.pool_episodes=3")
    assert planner.reach_index() is None


def test_candidates_behind_the_wall_are_dropped_with_reach_candidates() -> None:
    """From the bottom arm, the r_g disc reaches into the top arm through the wall; with ``reach_candidates``
    every candidate left is a place the pool has reached from s_t's (none behind the wall)."""
    geometry = geometry_of("lesc/AntMaze-v0")
    pool_xy, index = u_route_pool()
    state, goal = np.array([2.0, 1.5]), np.array([0.0, 8.0])
    walled = {}
    for flag in (False, True):
        d = plan_on(pool_xy, state, goal, WallBlindV(), index, n_draw=len(pool_xy), n_cov=40, r_g=7.0,
                    reach_candidates=flag, want_candidates=True)
        assert d.candidates is not None
        walled[flag] = [inside_walls_m(geometry, np.array([state, pool_xy[i]]))[0] for i in d.candidates.index]
    assert max(walled[False]) > 1.0 and max(walled[True]) < 0.5


def test_reach_candidates_without_experienced_edges_is_a_config_error() -> None:
    from lesc_core.config import ConfigError, resolve_config

    with pytest.raises(ConfigError, match="reach_candidates"):
        resolve_config({}, ["plan.reach_candidates=true"], env="lesc/PointMaze-v0", seed=0)


def test_v_only_on_travelled_pairs_makes_the_same_decision() -> None:
    """Under R22 the planner evaluates V only where the pool has travelled: the same path, l_sel, α and subgoal
    as evaluating every pair, with far fewer V rows."""
    pool_xy, index = u_route_pool()
    rows: dict[bool, int] = {}
    decisions = {}
    for count in (False, True):
        seen: list[int] = []

        def v(states: np.ndarray, goals: np.ndarray, states_phi: np.ndarray, seen: list[int] = seen) -> np.ndarray:
            seen.append(len(states))
            return WallBlindV()(states, goals, states_phi)

        state = np.array([2.0, 0.0])
        decisions[count] = plan_on(pool_xy, state, np.array([0.0, 8.0]), v, index, n_draw=len(pool_xy), n_cov=40,
                                   count_reach_cut=count)
        rows[count] = sum(seen)
    a, b = decisions[False], decisions[True]
    assert [n.index for n in a.path] == [n.index for n in b.path] and a.path_found
    assert np.array_equal(a.l_sel, b.l_sel) and a.alpha == b.alpha and np.array_equal(a.subgoal, b.subgoal)
    assert a.reach_cut == 0 < b.reach_cut
    assert rows[True] == 41 + 40 * 41 and rows[False] < rows[True] / 3
