"""FPS and Algorithm 1's graph, shortest path and l_sel rule (docs/algorithm.md §3.8, §3.15)."""

import numpy as np
import pytest

from lesc_core.planning.landmarks import LandmarkChoice, farthest_point_sampling, select_landmark
from lesc_core.planning.measures import balance_coefficient

TAU = 38.0
CUT = -90.0  # a value whose edge is cut (-V > τ)


def test_fps_spec_vector_line():
    pts = np.arange(11, dtype=float)[:, None]
    idx = farthest_point_sampling(pts, 4, first=0)
    assert idx.dtype == np.int64
    np.testing.assert_array_equal(idx, [0, 10, 5, 2])


def test_fps_respects_first_and_is_euclidean():
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 1.0], [-2.0, 0.0]])
    # from point 2: distances 1.41, 3.61, 3.16 -> 1; then min-dists 1.41, 0, 3.16 (pt 3) -> 3
    np.testing.assert_array_equal(farthest_point_sampling(pts, 3, first=2), [2, 1, 3])


def test_fps_duplicates_stop_early():
    pts = np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 0.0], [5.0, 5e-7], [5.0, 0.0], [0.0, 5e-7]])
    idx = farthest_point_sampling(pts, 10, first=0)
    np.testing.assert_array_equal(idx, [0, 3])  # (5, 5e-7) is the farthest
    np.testing.assert_array_equal(farthest_point_sampling(np.ones((6, 2)), 3, first=4), [4])


def test_fps_edge_cases():
    assert farthest_point_sampling(np.zeros((0, 2)), 3).shape == (0,)
    assert farthest_point_sampling(np.zeros((3, 2)), 0).shape == (0,)
    np.testing.assert_array_equal(farthest_point_sampling(np.eye(3), 10, first=1), [1, 0, 2])
    with pytest.raises(ValueError):
        farthest_point_sampling(np.zeros((3, 2)), 2, first=3)


def chain_tables():
    """Landmarks A = 0, B = 1, goal = 2 (L = 2). s→A and s→B kept, s→g cut; A→B, B→g kept."""
    v_from_state = np.array([-10.0, -30.0, CUT])  # V(s, A), V(s, B), V(s, g)
    v_between = np.full((3, 3), CUT)
    v_between[0, 1] = -20.0  # A -> B
    v_between[1, 2] = -15.0  # B -> g
    return v_from_state, v_between


def test_chain_path_and_selection():
    v_s, v_b = chain_tables()
    v_s[1] = CUT  # only s -> A leaves the source
    choice = select_landmark(v_s, v_b, TAU)
    assert choice == LandmarkChoice(index=0, path=(0, 1, 2), reachable=True)
    # with a path, V(s_t, l_sel) >= -τ so α ∈ [0, 1]
    assert v_s[choice.index] >= -TAU
    assert 0.0 <= balance_coefficient(v_s[choice.index], TAU) < 1.0


def test_selection_is_argmax_of_v_from_state_on_path():
    # s -> A kept (-35), s -> B and s -> g cut: path A, B, g and k* = A.
    v_s = np.array([-35.0, -39.0, -38.5])
    v_b = np.full((3, 3), CUT)
    v_b[0, 1] = -20.0
    v_b[1, 2] = -15.0
    assert select_landmark(v_s, v_b, TAU) == LandmarkChoice(index=0, path=(0, 1, 2), reachable=True)
    # s -> B is cheap: the shortest path is s -> B -> g, and k* = argmax(V(s, B), V(s, g)) = B.
    v_s = np.array([-35.0, -5.0, -39.0])
    v_b[1, 2] = -1.0
    assert select_landmark(v_s, v_b, TAU) == LandmarkChoice(index=1, path=(1, 2), reachable=True)


def test_selection_ties_to_earlier_path_node():
    # Two equally short paths: s -> A -> B -> g (10 + 0 + 5) and s -> B -> g (10 + 5), with
    # V(s, A) = V(s, B). Whichever Dijkstra returns, the tie goes to the earlier node on it.
    v_s = np.array([-10.0, -10.0, CUT])
    v_b = np.full((3, 3), CUT)
    v_b[0, 1] = 0.0
    v_b[1, 2] = -5.0
    choice = select_landmark(v_s, v_b, TAU)
    assert choice.path in ((0, 1, 2), (1, 2))
    assert choice.index == choice.path[0]


def _brute_force_distance(v_s, v_b, tau):
    """Bellman-Ford style relaxation on the same graph definition, for cross-checking."""
    n = len(v_s)
    w = np.where(-v_b <= tau, -v_b, np.inf)
    w[n - 1, :] = np.inf
    np.fill_diagonal(w, np.inf)
    dist = np.where(-v_s <= tau, -v_s, np.inf)
    for _ in range(n):
        dist = np.minimum(dist, (dist[:, None] + w).min(axis=0))
    return dist[n - 1]


def test_random_tables_properties():
    rng = np.random.default_rng(3)
    n_paths = 0
    for _ in range(200):
        n = int(rng.integers(1, 8))  # L + 1
        v_s = -rng.uniform(0.0, 100.0, size=n)
        v_b = -rng.uniform(0.0, 100.0, size=(n, n))
        choice = select_landmark(v_s, v_b, TAU)
        expected = _brute_force_distance(v_s, v_b, TAU)
        assert choice.reachable == np.isfinite(expected)
        if choice.reachable:
            n_paths += 1
            nodes = (None, *choice.path)
            length = -v_s[nodes[1]] + sum(-v_b[i, j] for i, j in zip(nodes[1:-1], nodes[2:], strict=True))
            assert length == pytest.approx(expected)
            assert choice.path[-1] == n - 1 and choice.index in choice.path
            assert v_s[choice.index] == max(v_s[k] for k in choice.path)
            assert v_s[choice.index] >= -TAU  # hence α ∈ [0, 1]
        else:
            assert choice.index == n - 1 and choice.path == ()
            assert v_s[n - 1] < -TAU and balance_coefficient(v_s[n - 1], TAU) == 1.0
    assert 20 < n_paths < 180  # both branches exercised


def test_cutting_a_to_b_gives_no_path_and_alpha_one():
    v_s, v_b = chain_tables()
    v_b[0, 1] = CUT
    v_s[1] = CUT
    choice = select_landmark(v_s, v_b, TAU)
    assert choice == LandmarkChoice(index=2, path=(), reachable=False)
    # no path -> l_sel = φ(g), and the direct edge was cut, so V(s, φ(g)) < -τ and α = 1
    assert balance_coefficient(v_s[choice.index], TAU) == 1.0


def test_goal_directly_reachable():
    v_s = np.array([-50.0, -50.0, -5.0])
    v_b = np.full((3, 3), CUT)
    assert select_landmark(v_s, v_b, TAU) == LandmarkChoice(index=2, path=(2,), reachable=True)


def test_all_edges_cut():
    choice = select_landmark(np.full(4, CUT), np.full((4, 4), CUT), TAU)
    assert choice == LandmarkChoice(index=3, path=(), reachable=False)


def test_no_landmarks():
    assert select_landmark(np.array([-1.0]), np.zeros((1, 1)), TAU).path == (0,)
    assert not select_landmark(np.array([-40.0]), np.zeros((1, 1)), TAU).reachable


def test_zero_weight_edges_are_kept():
    # s -> A and A -> g both have V = 0 (w = 0): a dense csgraph input would drop them.
    v_s = np.array([0.0, CUT])
    v_b = np.array([[CUT, 0.0], [CUT, CUT]])
    assert select_landmark(v_s, v_b, TAU) == LandmarkChoice(index=0, path=(0, 1), reachable=True)


def test_edge_at_tau_is_kept_and_just_above_is_cut():
    assert select_landmark(np.array([-TAU]), np.zeros((1, 1)), TAU).reachable
    assert not select_landmark(np.array([-TAU - 1e-9]), np.zeros((1, 1)), TAU).reachable


def test_goal_is_a_sink_and_self_loops_ignored():
    # Only route to B passes through the goal: must not be used. The diagonal is ignored too.
    v_s = np.array([CUT, -1.0])  # s -> g kept, s -> A cut
    v_b = np.zeros((2, 2))  # goal row says g -> A is free: ignored (sink)
    choice = select_landmark(v_s, v_b, TAU)
    assert choice.path == (1,)


def test_shortest_path_is_exact():
    # s->A (10) ->g (10) = 20 vs s->B (1) ->C (1) ->g (1) = 3 vs s->g (37)
    v_s = np.array([-10.0, -1.0, CUT, -37.0])
    v_b = np.full((4, 4), CUT)
    v_b[0, 3] = -10.0
    v_b[1, 2] = -1.0
    v_b[2, 3] = -1.0
    choice = select_landmark(v_s, v_b, TAU)
    assert choice.path == (1, 2, 3)
    assert choice.index == 1


def test_farthest_reachable_takes_the_last_path_node_within_tau():
    # s -> 0 -> 1 -> 2 -> g along a chain; V(s, ·) says 0 and 1 are within τ, 2 and g are not
    v_s = np.array([-5.0, -30.0, -60.0, -90.0, -95.0])
    v_b = np.full((5, 5), CUT)
    for i in range(4):
        v_b[i, i + 1] = -10.0
    nearest = select_landmark(v_s, v_b, TAU)
    far = select_landmark(v_s, v_b, TAU, rule="farthest_reachable")
    assert nearest.path == far.path == (0, 1, 2, 3, 4)
    assert nearest.index == 0 and far.index == 1
    # the goal itself within τ: it is l_sel under both rules' reading of the path
    v_s[4] = -20.0
    assert select_landmark(v_s, v_b, TAU, rule="farthest_reachable").index == 4
    with pytest.raises(ValueError, match="rule"):
        select_landmark(v_s, v_b, TAU, rule="farthest")  # type: ignore[arg-type]


def test_farthest_reachable_random_tables():
    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(1, 8))
        v_s, v_b = -rng.uniform(0.0, 100.0, size=n), -rng.uniform(0.0, 100.0, size=(n, n))
        near, far = select_landmark(v_s, v_b, TAU), select_landmark(v_s, v_b, TAU, rule="farthest_reachable")
        assert near.path == far.path and near.reachable == far.reachable
        if far.reachable:
            assert -v_s[far.index] <= TAU
            assert all(-v_s[k] > TAU for k in far.path[far.path.index(far.index) + 1 :])
