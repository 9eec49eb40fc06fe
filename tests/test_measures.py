"""Eqs. 4, 6, 7 and 8 against hand-computed cases and the docs/algorithm.md §3.15 vectors."""

import numpy as np
import pytest

from lesc_core.planning.measures import (
    balance_coefficient,
    discounted_novelty,
    normalize_unit,
    pool_novelty_from_errors,
    prospect,
    select_subgoal,
)


@pytest.mark.parametrize(
    ("v", "alpha"),
    [(0.0, 0.0), (-19.0, 0.5), (-38.0, 1.0), (-38.01, 1.0), (-100.0, 1.0), (3.0, 0.0), (-9.5, 0.25)],
)
def test_balance_coefficient_vectors_and_clamping(v, alpha):
    assert balance_coefficient(v, 38.0) == pytest.approx(alpha)


def test_balance_coefficient_rejects_bad_input():
    with pytest.raises(ValueError):
        balance_coefficient(-1.0, 0.0)
    with pytest.raises(ValueError):
        balance_coefficient(float("nan"), 38.0)


def test_prospect_is_negative_distance():
    cands = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 0.0]])
    np.testing.assert_allclose(prospect(cands, np.array([0.0, 0.0])), [0.0, -5.0, -1.0])
    np.testing.assert_allclose(prospect(cands, np.array([3.0, 4.0])), [-5.0, 0.0, -np.sqrt(20.0)])


def test_discounted_novelty_spec_vector():
    # T = 500 env steps -> 501 stored observations s_0 … s_500
    n = discounted_novelty(np.ones(501), c=20, gamma=0.99)
    assert n.shape == (501,)
    assert n[0] == pytest.approx(sum(0.99**j for j in range(26)))
    assert n[0] == pytest.approx(22.9957, abs=1e-4)
    assert n[480] == pytest.approx(1.99)
    assert n[490] == pytest.approx(1.0)
    assert n[500] == pytest.approx(1.0)


def test_discounted_novelty_matches_direct_sum():
    rng = np.random.default_rng(0)
    e = rng.random(47)
    c, gamma = 5, 0.9
    expected = [
        sum(gamma**j * e[i + j * c] for j in range(len(e)) if i + j * c < len(e)) for i in range(len(e))
    ]
    np.testing.assert_allclose(discounted_novelty(e, c, gamma), expected)


def test_normalized_novelty_is_the_discounted_mean_of_the_same_terms():
    """R1: N̄(s_i) = Σ_j γ^j e_{i+jc} / Σ_j γ^j over the same j; a constant error gives a constant N̄."""
    rng = np.random.default_rng(1)
    e, c, gamma = rng.random(47), 5, 0.9
    got = discounted_novelty(e, c, gamma, normalized=True)
    for i in range(47):
        js = np.arange((46 - i) // c + 1)
        w = gamma ** js
        assert got[i] == pytest.approx((w * e[i + js * c]).sum() / w.sum())
    np.testing.assert_allclose(discounted_novelty(np.full(501, 0.7), 20, 0.99, normalized=True), 0.7)
    # the plain sum keeps its meaning: it falls toward the episode end with a constant error
    plain = discounted_novelty(np.ones(501), 20, 0.99)
    assert plain[0] > plain[480] == pytest.approx(1.0 + 0.99)
    np.testing.assert_allclose(pool_novelty_from_errors([e, e[:10]], c, gamma, normalized=True)[:47], got)


def test_discounted_novelty_edge_cases():
    np.testing.assert_allclose(discounted_novelty(np.array([2.0, 3.0]), c=5, gamma=0.5), [2.0, 3.0])
    np.testing.assert_allclose(
        discounted_novelty(np.array([1.0, 1.0, 1.0]), c=1, gamma=0.5), [1.75, 1.5, 1.0]
    )
    assert discounted_novelty(np.zeros(0), c=3, gamma=0.9).shape == (0,)
    with pytest.raises(ValueError):
        discounted_novelty(np.ones(3), c=0, gamma=0.9)


def test_pool_novelty_stays_inside_each_episode():
    out = pool_novelty_from_errors([np.ones(3), np.full(2, 2.0)], c=1, gamma=1.0)
    np.testing.assert_allclose(out, [3.0, 2.0, 1.0, 4.0, 2.0])
    assert pool_novelty_from_errors([], c=1, gamma=1.0).shape == (0,)


def test_normalize_unit():
    np.testing.assert_allclose(normalize_unit(np.array([-3.0, -1.0, -2.0])), [0.0, 1.0, 0.5])
    np.testing.assert_array_equal(normalize_unit(np.full(4, 7.0)), np.zeros(4))
    assert normalize_unit(np.zeros(0)).shape == (0,)


def test_select_subgoal_alpha_extremes():
    p = np.array([-1.0, -5.0, -3.0])  # best prospect: 0
    n = np.array([0.1, 0.2, 0.9])  # best novelty: 2
    assert select_subgoal(p, n, 0.0) == 0
    assert select_subgoal(p, n, 1.0) == 2
    # α = 0.5: scores 0.5*[1, 0, .5] + 0.5*[0, .125, 1] -> [.5, .0625, .75]
    assert select_subgoal(p, n, 0.5) == 2


def test_select_subgoal_normalises_before_mixing():
    # Raw prospects are tens, raw novelties tiny: without normalisation prospect would dominate.
    p = np.array([-10.0, -30.0])
    n = np.array([0.001, 0.003])
    assert select_subgoal(p, n, 0.6) == 1
    assert select_subgoal(p, n, 0.4) == 0


def test_select_subgoal_ties_to_lowest_index():
    assert select_subgoal(np.array([-2.0, -1.0, -1.0]), np.zeros(3), 0.0) == 1
    assert select_subgoal(np.zeros(3), np.zeros(3), 0.5) == 0  # both constant -> all zero


def test_select_subgoal_rejects_bad_input():
    with pytest.raises(ValueError):
        select_subgoal(np.zeros(0), np.zeros(0), 0.5)
    with pytest.raises(ValueError):
        select_subgoal(np.zeros(2), np.zeros(3), 0.5)
    with pytest.raises(ValueError):
        select_subgoal(np.zeros(2), np.zeros(2), 1.5)
