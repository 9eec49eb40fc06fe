"""plan_subgoal on a synthetic 2-D pool with an analytic V (φ = identity, V = -distance, clamped)."""

import numpy as np
import pytest

from lesc_core.planning.decision import PlanPool, PlanQuery, PlanSettings, SubgoalDecision
from lesc_core.planning.planner_core import plan_subgoal

TAU = 38.0


class AnalyticV:
    """V(s, g) = -clip(‖s - g‖, 0, 100): one step per φ-unit; records the batch shapes it sees."""

    def __init__(self):
        self.calls: list[tuple[tuple[int, ...], tuple[int, ...]]] = []

    def __call__(self, states: np.ndarray, goals: np.ndarray, states_phi: np.ndarray) -> np.ndarray:
        self.calls.append((states.shape, goals.shape))
        assert np.allclose(states_phi, states[:, :2])  # the planner passes each state's own φ (here its xy)
        return -np.clip(np.linalg.norm(states[:, :2] - goals, axis=1), 0.0, 100.0)


def corridor_pool(x_max: float, n: int = 400, seed: int = 0):
    """Pool states along y ∈ [-1, 1], x ∈ [0, x_max]; obs = (x, y, 1), φ = (x, y)."""
    rng = np.random.default_rng(seed)
    xy = np.stack([rng.uniform(0.0, x_max, n), rng.uniform(-1.0, 1.0, n)], axis=1)
    obs = np.concatenate([xy, np.ones((n, 1))], axis=1)
    novelty = rng.random(n)
    return obs, xy, novelty


QUERY_KEYS = ("want_candidates", "count_reach_cut")


def plan(pool, *, goal=(100.0, 0.0), state=(0.5, 0.0), seed=0, value_fn=None, **kw):
    """One decision from ``state`` toward ``goal``; ``kw``: :class:`PlanSettings` fields and the query's flags."""
    obs, phi, novelty = pool
    query = PlanQuery(obs=np.array([*state, 1.0]), phi=np.array(state), goal_phi=np.array(goal),
                      **{k: kw.pop(k) for k in QUERY_KEYS if k in kw})
    settings = PlanSettings(**{"tau": TAU, "n_cov": 20, "n_draw": 200, "n_candidates": 200, **kw})
    return plan_subgoal(np.random.default_rng(seed), query, PlanPool(obs=obs, phi=phi, novelty=novelty), settings,
                        value_fn or AnalyticV())


def test_path_found_when_landmarks_chain_to_goal():
    v = AnalyticV()
    d = plan(corridor_pool(100.0), value_fn=v, want_candidates=True)
    assert isinstance(d, SubgoalDecision) and d.status == "ok"
    assert d.path_found and d.path and d.path[-1].kind == "goal" and d.path[-1].index == -1
    assert all(p.kind == "landmark" and p.index >= 0 for p in d.path[:-1])
    assert d.n_landmarks == 20
    # l_sel is the path node with the largest V(s_t, ·), and with a path V(s_t, l_sel) >= -τ
    best = max(d.path, key=lambda p: p.v_from_s)
    np.testing.assert_allclose(d.l_sel, best.phi)
    assert d.v_sel == pytest.approx(best.v_from_s) and d.v_sel >= -TAU
    assert 0.0 <= d.alpha <= 1.0 and d.alpha == pytest.approx(-d.v_sel / TAU)
    # subgoal: a pool φ within r_g, action relative to φ(s_t)
    assert 0.0 < np.linalg.norm(d.subgoal - np.array([0.5, 0.0])) < 20.0
    np.testing.assert_allclose(d.action, d.subgoal - np.array([0.5, 0.0]))
    assert d.chosen is not None and d.candidates is not None
    np.testing.assert_allclose(d.subgoal, corridor_pool(100.0)[1][d.chosen.index])
    assert d.n_candidates == len(d.candidates.index) > 0
    assert 0.0 <= d.chosen.P_norm <= 1.0 and 0.0 <= d.chosen.N_norm <= 1.0
    assert d.chosen.score == pytest.approx(d.candidates.score.max())
    assert set(d.timings_ms) == {"fps", "graph", "path", "candidates", "total"}
    # exactly two batched V calls: (L+1) from s_t, L·(L+1) between landmarks
    assert v.calls == [((21, 3), (21, 2)), ((20 * 21, 3), (20 * 21, 2))]


def test_no_path_gives_goal_and_alpha_one():
    d = plan(corridor_pool(10.0), want_candidates=True)  # the pool never gets near x = 100
    assert d.status == "ok" and not d.path_found and d.path == []
    np.testing.assert_allclose(d.l_sel, [100.0, 0.0])
    assert d.v_sel == pytest.approx(-99.5) and d.alpha == 1.0
    # α = 1: pure novelty
    assert d.chosen.index == d.candidates.index[int(np.argmax(d.candidates.N))]
    assert d.chosen.N_norm == pytest.approx(1.0)


def test_goal_directly_reachable():
    d = plan(corridor_pool(30.0), goal=(20.0, 0.0))
    # the direct edge s_t -> g (w = 19.5 ≤ τ) beats any detour through a landmark (triangle inequality)
    assert d.path_found and [p.kind for p in d.path] == ["goal"]
    np.testing.assert_allclose(d.l_sel, [20.0, 0.0])
    assert d.alpha == pytest.approx(19.5 / TAU)


def test_fixed_alpha_zero_picks_candidate_closest_to_l_sel():
    d = plan(corridor_pool(100.0), alpha_mode="fixed", fixed_alpha=0.0, want_candidates=True)
    dist = np.linalg.norm(d.candidates.phi - d.l_sel, axis=1)
    assert d.alpha == 0.0
    assert d.chosen.index == d.candidates.index[int(np.argmin(dist))]
    assert d.chosen.P_norm == pytest.approx(1.0)


def test_fixed_alpha_one_picks_most_novel_candidate():
    d = plan(corridor_pool(100.0), alpha_mode="fixed", fixed_alpha=1.0, want_candidates=True)
    assert d.chosen.index == d.candidates.index[int(np.argmax(d.candidates.N))]


def test_candidates_lie_strictly_inside_r_g_and_exclude_s_t():
    obs, phi, novelty = corridor_pool(100.0)
    phi[0] = [0.5, 0.0]  # a pool copy of s_t: distance 0, excluded
    d = plan((obs, phi, novelty), want_candidates=True, r_g=5.0)
    dist = np.linalg.norm(d.candidates.phi - np.array([0.5, 0.0]), axis=1)
    assert np.all((dist > 0.0) & (dist < 5.0))
    assert 0 not in d.candidates.index


def test_r_min_keeps_candidates_out_of_the_inner_disc():
    """R23: with r_min = 2 no candidate lies within 2 φ-units of φ(s_t), and some lie just outside it."""
    obs, phi, novelty = corridor_pool(100.0)
    d = plan((obs, phi, novelty), want_candidates=True, r_g=5.0, r_min=2.0)
    dist = np.linalg.norm(d.candidates.phi - np.array([0.5, 0.0]), axis=1)
    assert dist.size and np.all((dist > 2.0) & (dist < 5.0)) and dist.min() < 3.0
    with pytest.raises(Exception, match="r_min"):
        from lesc_core.config import resolve_config

        resolve_config({}, ["task.r_min=30"], env="lesc/PointMaze-v0", seed=0)


def test_no_candidates_when_pool_is_far():
    obs, phi, novelty = corridor_pool(10.0)
    phi = phi + np.array([50.0, 0.0])
    obs = np.concatenate([phi, np.ones((len(phi), 1))], axis=1)
    d = plan((obs, phi, novelty))
    assert d.status == "no_candidates" and d.n_candidates == 0
    assert d.subgoal is None and d.action is None and d.chosen is None
    assert 0.0 <= d.alpha <= 1.0


def test_empty_pool():
    d = plan((np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0)))
    assert d.status == "no_candidates" and d.n_landmarks == 0 and not d.path_found
    assert d.alpha == 1.0


def test_same_seed_same_decision():
    pool = corridor_pool(100.0)
    a, b = plan(pool, seed=5), plan(pool, seed=5)
    np.testing.assert_array_equal(a.landmark_index, b.landmark_index)
    np.testing.assert_array_equal(a.subgoal, b.subgoal)


def test_fixed_mode_needs_alpha():
    with pytest.raises(ValueError):
        plan(corridor_pool(10.0), alpha_mode="fixed")
    with pytest.raises(ValueError):
        plan(corridor_pool(10.0), alpha_mode="fixed", fixed_alpha=1.5)


# Decisions of the planner as it was before plan_subgoal took (query, pool, settings): the same draws, the same
# floats, bit for bit. ``cands``: sha256 (first 16 hex digits) of the candidates' indices (int64), Eq. 8 scores
# and prospects (float64); ``next_draw``: the generator's next integer, so the draws a decision takes are pinned.
REGRESSION = {
    "state": dict(
        seed=3, kw={},
        landmarks=[356, 186, 61, 138, 342, 237, 231, 247, 207, 119, 387, 147, 364, 48, 81, 309, 259, 272, 79, 303],
        path=[119, 147, -1], l_sel=[45.59289630437489, -0.0301809636031114], v_sel=-15.092926480480093,
        alpha=0.39718227580210774, subgoal=[45.80795604861192, 0.7368896665157025],
        chosen=(-0.7966480058232567, 0.8259834276770187, 0.976573709809307, 0.8436365505222283, 0.9237734263449979,
                307),
        n_candidates=81, cands=("fb6df1a0ccd33e69", "71a370f92fe075e1", "e5ec8e1ec155d913"), next_draw=1263563385,
    ),
    "fixed_farthest": dict(
        seed=4, kw={"alpha_mode": "fixed", "fixed_alpha": 0.5, "l_sel_rule": "farthest_reachable"},
        landmarks=[350, 186, 97, 323, 396, 119, 321, 183, 25, 125, 374, 83, 328, 221, 74, 139, 147, 50, 7, 102],
        path=[119, 147, -1], l_sel=[45.59289630437489, -0.0301809636031114], v_sel=-15.092926480480093,
        alpha=0.5, subgoal=[45.10388861713912, 0.05988122629336878],
        chosen=(-0.4972320547034613, 0.856691807280719, 1.0, 0.8644853279082183, 0.9322426639541092, 232),
        n_candidates=78, cands=("12dd072f2d1cea64", "aa00d02c66690bbc", "c1695d2cde40f0cb"), next_draw=3160700736,
    ),
    "ring": dict(
        seed=5, kw={"r_g": 5.0, "r_min": 2.0},
        landmarks=[146, 169, 40, 93, 396, 397, 222, 98, 99, 72, 311, 257, 158, 167, 223, 304, 147, 269, 41, 206],
        path=[206, 147, -1], l_sel=[60.1823447758565, -0.3047916492888445], v_sel=-29.683909603391058,
        alpha=0.781155515878712, subgoal=[32.97317164990922, 0.2275571178988356],
        chosen=(-27.214380342159142, 0.9712340798009209, 0.7870643694162562, 1.0, 0.9534002117738595, 12),
        n_candidates=11, cands=("8bd5bad3660a9a19", "551efeda559a01f4", "bd081b7112cb629f"), next_draw=814990120,
    ),
}


@pytest.mark.parametrize("name", list(REGRESSION))
def test_decision_is_bit_identical_to_the_recorded_one(name):
    import hashlib

    def digest(a):
        return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]

    want = REGRESSION[name]
    obs, phi, novelty = corridor_pool(100.0, seed=1)
    state = np.array([30.5, 0.0])
    query = PlanQuery(obs=np.array([*state, 1.0]), phi=state, goal_phi=np.array([100.0, 0.0]), want_candidates=True)
    settings = PlanSettings(tau=TAU, n_cov=20, n_draw=200, n_candidates=200, **want["kw"])
    rng = np.random.default_rng(want["seed"])
    d = plan_subgoal(rng, query, PlanPool(obs=obs, phi=phi, novelty=novelty), settings, AnalyticV())
    assert d.landmark_index.tolist() == want["landmarks"] and [n.index for n in d.path] == want["path"]
    assert d.l_sel.tolist() == want["l_sel"] and d.v_sel == want["v_sel"] and d.alpha == want["alpha"]
    assert d.subgoal.tolist() == want["subgoal"]
    c = d.chosen
    assert (c.P, c.N, c.P_norm, c.N_norm, c.score, c.index) == want["chosen"]
    cs = d.candidates
    assert d.n_candidates == want["n_candidates"]
    assert (cs.index.dtype, cs.score.dtype, cs.P.dtype) == (np.int64, np.float64, np.float64)
    assert (digest(cs.index), digest(cs.score), digest(cs.P)) == want["cands"]
    assert int(rng.integers(2**32)) == want["next_draw"]
