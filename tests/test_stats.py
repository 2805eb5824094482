"""runner/grid/stats.py against known values: IQM, bootstrap coverage, P(improvement), power."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from acl_llm.runner.grid import stats


def test_iqm_of_known_arrays() -> None:
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 100]) == pytest.approx(4.5)  # mean of 3..6
    assert stats.iqm(np.arange(20.0)) == pytest.approx(9.5)  # mean of 5..14
    assert stats.iqm([-500.0, 1.0, 2.0, 3.0, 900.0]) == pytest.approx(2.0)  # outliers cut
    # seeds x envs: over every run and env together
    grid = np.arange(20.0).reshape(4, 5)
    assert stats.iqm(grid) == pytest.approx(9.5)
    assert stats.iqm(grid, axis=-1) == pytest.approx([2.0, 7.0, 12.0, 17.0])


def test_bootstrap_interval_covers_a_known_mean() -> None:
    """95 % intervals of the IQM of a symmetric distribution (IQM = mean = 3) cover it in
    at least 93 of 100 simulated studies of 40 values."""
    rng = np.random.default_rng(2026)
    hits, widths = 0, []
    for study in range(100):
        x = rng.normal(3.0, 2.0, size=40)
        lo, hi = stats.iqm_interval(x, seed=study, n_resamples=2000)["ci95"]
        hits += lo <= 3.0 <= hi
        widths.append(hi - lo)
    assert hits >= 93
    assert 0.5 < np.mean(widths) < 2.5  # about 2 x 1.96 x 2 / sqrt(40) x a little


def test_bootstrap_is_seeded_and_stratified() -> None:
    x = np.random.default_rng(0).normal(size=(5, 4))
    a, b = stats.iqm_interval(x, seed=3), stats.iqm_interval(x, seed=3)
    assert a == b  # the same seed: the same interval, whatever ran before
    assert stats.iqm_interval(x, seed=4)["ci95"] != a["ci95"]
    # each test env's column constant: resampling seeds within envs changes nothing ...
    constant = np.tile([-100.0, 0.0, 50.0, 200.0], (5, 1))
    assert stats.iqm_interval(constant)["ci95"] == pytest.approx([25.0, 25.0])
    # ... while pooling the values would
    assert stats.iqm_interval(constant.ravel())["ci95"][0] < 25.0
    assert stats.iqm_interval([1.0])["ci95"] is None  # one seed: no interval


def test_probability_of_improvement_of_known_pairs() -> None:
    # wins, a tie, a loss, a win: (1 + 0.5 + 0 + 1) / 4
    p = stats.probability_of_improvement([1, 2, 3, 4], [0, 2, 5, 1])
    assert p["p"] == pytest.approx(0.625) and p["pairs"] == 4
    lo, hi = p["ci95"]
    assert 0.0 <= lo <= 0.625 <= hi <= 1.0
    always = stats.probability_of_improvement([5, 6, 7], [1, 2, 3])
    assert (always["p"], always["ci95"]) == (1.0, [1.0, 1.0])
    assert stats.probability_of_improvement([1, 2], [1, 2])["p"] == 0.5
    # seeds x envs: over all (seed, env) pairs
    a, b = np.array([[1.0, 0.0], [3.0, 3.0]]), np.array([[0.0, 1.0], [2.0, 3.0]])
    assert stats.probability_of_improvement(a, b)["p"] == pytest.approx((1 + 0 + 1 + 0.5) / 4)
    with pytest.raises(ValueError, match="shapes"):
        stats.probability_of_improvement([1, 2], [1, 2, 3])


def test_iqm_difference_resamples_pairs() -> None:
    base = np.array([-300.0, -10.0, 40.0, 120.0, 260.0])
    d = stats.iqm_difference(base + 7.0, base)  # every seed exactly 7 better
    assert d["iqm"] == pytest.approx(7.0)
    assert d["ci95"] == pytest.approx([7.0, 7.0])  # pairs kept: the seed spread cancels


def test_performance_profile() -> None:
    assert stats.profile([0, 1, 2, 3], [-1, 0, 1.5, 3]) == pytest.approx([1, 0.75, 0.5, 0])
    taus = stats.profile_taus([[0.0, 4.0]], [2.0], points=5)
    assert taus == pytest.approx([0, 1, 2, 3, 4])


def test_power_matches_the_noncentral_t() -> None:
    # Paired t-test, effect = 1 sd of the differences, 10 pairs, alpha 0.05 two-sided:
    # power 0.8031 (the textbook value, e.g. G*Power's "difference from constant").
    assert stats.paired_power(1.0, 1.0, 10) == pytest.approx(0.80310, abs=5e-5)
    assert stats.paired_power(-1.0, 1.0, 10) == stats.paired_power(1.0, 1.0, 10)
    assert stats.paired_power(0.0, 1.0, 10) == pytest.approx(0.05)  # no effect: alpha
    # effect 0.5 sd at 80 % power needs 34 pairs (33 give 0.7954, 34 give 0.8078)
    assert stats.seeds_needed(0.5, 1.0) == 34
    assert stats.paired_power(0.5, 1.0, 33) < 0.8 <= stats.paired_power(0.5, 1.0, 34)
    assert stats.seeds_needed(100.0, 1.0) == 2
    assert stats.seeds_needed(1e-4, 1.0) is None  # beyond MAX_SEEDS
    # a large noncentrality does not break it (scipy's lower tail underflows there)
    assert stats.paired_power(40.0, 1.0, 10) == 1.0


def test_minimum_detectable_difference_is_detected_80_percent_of_the_time() -> None:
    sd, n = 150.0, 5
    mdd = stats.min_detectable_difference(sd, n)
    assert stats.paired_power(mdd, sd, n) == pytest.approx(0.8, abs=1e-6)
    # by simulation: 20000 studies of 5 paired differences with mean mdd
    d = np.random.default_rng(7).normal(mdd, sd, size=(20_000, n))
    rejected = sps.ttest_1samp(d, 0.0, axis=1).pvalue < 0.05
    assert rejected.mean() == pytest.approx(0.8, abs=0.015)


def test_power_summary_and_compare_arms() -> None:
    summary = stats.power_summary([10.0, -20.0, 35.0, 5.0], {"a": 42.97})
    sd = np.std([10.0, -20.0, 35.0, 5.0], ddof=1)
    assert summary["sd"] == pytest.approx(sd)
    assert summary["mdd"] == pytest.approx(stats.min_detectable_difference(sd, 4))
    assert summary["seeds_needed"]["a"] == stats.seeds_needed(42.97, sd)
    flat = stats.power_summary([0.0, 0.0, 0.0], {"a": 1.0})
    assert (flat["mdd"], flat["seeds_needed"]) == (None, {"a": None})  # no spread

    rng = np.random.default_rng(1)
    t, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    r = stats.compare_arms(t.mean(1), b.mean(1), t, b, n_resamples=500)
    assert r == stats.compare_arms(t.mean(1), b.mean(1), t, b, n_resamples=500)
    assert r["iqm"]["teacher"]["iqm"] == pytest.approx(stats.iqm(t.mean(1)))
    assert r["per_env"]["p_improvement"]["pairs"] == 15
    assert set(r["power"]["seeds_needed"]) == set(stats.PAPER_EFFECTS)
    assert len(r["per_env"]["profile"]["tau"]) == len(r["per_env"]["profile"]["teacher"])
    assert stats.compare_arms([1.0, 2.0], [0.0, 2.5])["per_env"] is None
