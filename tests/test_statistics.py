"""rliable aggregates on hand-made score matrices whose values are known."""

import numpy as np
import pytest

from options_rl.zoo.reporting import statistics as st


def test_iqm_mean_and_median_of_a_known_matrix():
    est = st.aggregate(np.arange(8.0))  # IQM = mean of the middle half {2, 3, 4, 5}
    assert est["iqm"].value == pytest.approx(3.5) and est["mean"].value == pytest.approx(3.5)
    skewed = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 10.0, 100.0])
    est = st.aggregate(skewed)
    assert est["iqm"].value == pytest.approx(1.0)  # the outliers 0, 0, 10 and 100 are trimmed
    assert est["mean"].value == pytest.approx(114 / 8) and est["median"].value == pytest.approx(1.0)
    for e in est.values():
        assert e.low <= e.value <= e.high


def test_iqm_pools_runs_and_tasks_and_its_interval_shrinks_with_agreement():
    matrix = np.stack([np.arange(8.0), np.arange(8.0) + 8], axis=1)  # [runs 8, tasks 2]: 0..15 pooled
    assert st.aggregate(matrix)["iqm"].value == pytest.approx(7.5)
    flat = st.aggregate(np.full(10, 0.7))["iqm"]
    assert flat.low == flat.value == flat.high == pytest.approx(0.7)


@pytest.mark.slow
def test_probability_of_improvement_is_one_half_between_equals_and_one_for_dominance():
    x = np.linspace(0.5, 0.9, 9)
    assert st.probability_of_improvement(x, x).value == pytest.approx(0.5)
    better = st.probability_of_improvement(x + 1.0, x)
    assert better.value == pytest.approx(1.0) and better.low == pytest.approx(1.0)
    assert st.probability_of_improvement(x, x + 1.0).value == pytest.approx(0.0)


def test_iqm_curve_and_profiles_follow_the_scores():
    scores = np.stack([np.full(6, 0.2), np.full(6, 0.6)], axis=1)  # [runs, points]
    curve = st.iqm_curve(scores)
    assert [round(e.value, 6) for e in curve] == [0.2, 0.6]
    profiles, cis = st.performance_profile({"a": np.array([0.1, 0.5, 0.9])}, np.array([0.0, 0.3, 0.7, 0.95]))
    np.testing.assert_allclose(profiles["a"], [1.0, 2 / 3, 1 / 3, 0.0])
    assert cis["a"].shape == (2, 4)


def test_bad_scores_are_refused_by_name():
    with pytest.raises(ValueError, match="NaN"):
        st.aggregate(np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match="at least one run"):
        st.aggregate(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="tasks"):
        st.probability_of_improvement(np.zeros((3, 2)), np.zeros((3, 1)))


def test_intervals_are_reproducible_and_leave_the_global_generator_alone():
    x = np.random.default_rng(0).random(15)
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first, second = st.aggregate(x), st.aggregate(x)
    assert first == second  # rliable resamples with numpy's global generator: seeded here
    np.testing.assert_array_equal(np.random.get_state()[1], before)
