"""hcbf_qp.stats against values derived by hand or by brute-force enumeration (not by scipy)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hcbf_qp.errors import InvalidInputError, NonFiniteInputError, OutOfRangeError, UnknownNameError
from hcbf_qp.stats import PairedDifference, _sorted_mean, paired_difference, paired_differences


def _exact_wilcoxon_two_sided(d):
    """Brute force: the signed-rank statistic's null distribution over all 2^m sign patterns.

    Mid-ranks of |d| computed by hand (ties share the mean of their positions).
    """
    nz = [v for v in d if v != 0]
    m = len(nz)
    mags = sorted(abs(v) for v in nz)

    def midrank(x):
        pos = [i + 1 for i, v in enumerate(mags) if v == x]
        return sum(pos) / len(pos)

    ranks = [midrank(abs(v)) for v in nz]
    mu = sum(ranks) / 2
    t_obs = sum(r for r, v in zip(ranks, nz) if v > 0)
    count = 0
    for signs in itertools.product((0, 1), repeat=m):
        tp = sum(r for r, s in zip(ranks, signs) if s)
        if abs(tp - mu) >= abs(t_obs - mu) - 1e-12:
            count += 1
    return count / 2**m


def _t4_cdf(t):
    """Student t CDF with 4 degrees of freedom, closed form."""
    x = t / math.sqrt(4 + t * t)
    return 0.5 + 0.75 * x - 0.25 * x**3


def test_five_positive_pairs_exact_wilcoxon_and_hand_t():
    a = [2.0, 4.0, 6.0, 8.0, 10.0]
    b = [1.0, 2.0, 3.0, 4.0, 5.0]  # d = 1..5
    r = paired_difference(a, b, label="x")
    assert r.n == 5 and r.positive == 5 and r.negative == 0 and r.zero == 0
    assert r.mean == 3.0 and r.median == 3.0
    assert r.wilcoxon_method == "exact"
    assert r.wilcoxon_p == pytest.approx(2 / 32, rel=1e-12)
    assert r.min_wilcoxon_p == pytest.approx(2 / 32)
    assert r.rank_biserial == 1.0
    sd = math.sqrt(2.5)
    assert r.sd == pytest.approx(sd, rel=1e-12)
    assert r.cohen_dz == pytest.approx(3 / sd, rel=1e-12)
    t = 3 / (sd / math.sqrt(5))
    assert r.ttest_p == pytest.approx(2 * (1 - _t4_cdf(t)), rel=1e-9)
    assert not r.significant()  # 0.0625
    assert r.significant(alpha=0.1)
    assert r.significant(test="t")  # p = 0.0132
    assert r.direction == 1
    assert r.ci_low is not None and r.ci_high is not None
    assert r.ci_low <= r.mean <= r.ci_high
    assert 1.0 <= r.ci_low and r.ci_high <= 5.0  # a bootstrap mean stays within the data


def test_mixed_signs_rank_biserial_and_exact_p_by_enumeration():
    d = [-1.0, 2.0, 3.0, 4.5, -5.0, 6.0]
    r = paired_difference(d, [0.0] * 6)
    # ranks 1..6 in |d| order; T+ = 2+3+4+6 = 15, T- = 1+5 = 6
    assert r.rank_biserial == pytest.approx(9 / 21, rel=1e-12)
    assert r.wilcoxon_p == pytest.approx(28 / 64, rel=1e-12)  # P(T <= 6) = 14/64, doubled
    assert r.wilcoxon_p == pytest.approx(_exact_wilcoxon_two_sided(d), rel=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_exact_p_matches_enumeration_random(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 10))
    d = rng.normal(0.3, 1.0, m)
    r = paired_difference(d + 1.0, np.ones(m))
    assert r.wilcoxon_method == "exact"
    assert r.wilcoxon_p == pytest.approx(_exact_wilcoxon_two_sided(list(d)), rel=1e-9)


def test_ties_use_the_exact_permutation_distribution():
    d = [1.0, 1.0, -2.0, 3.0, 4.0]  # mid-ranks 1.5, 1.5, 3, 4, 5; T- = 3, T+ = 12
    r = paired_difference(d, [0.0] * 5)
    assert r.wilcoxon_method == "exact_ties"
    # |T+ - 7.5| >= 4.5: T+ in {0, 1.5, 3, 12, 13.5, 15}: 1 + 2 + 2 (3 = {3} or {1.5,1.5}), mirrored
    assert r.wilcoxon_p == pytest.approx(10 / 32, rel=1e-12)
    assert r.wilcoxon_p == pytest.approx(_exact_wilcoxon_two_sided(d), rel=1e-12)
    assert any("ties" in c for c in r.caveats)
    assert r.rank_biserial == pytest.approx((12 - 3) / 15)


@pytest.mark.parametrize("seed", range(4))
def test_tied_exact_p_matches_enumeration_and_scipy_permutation(seed):
    from scipy import stats as st

    rng = np.random.default_rng(100 + seed)
    m = int(rng.integers(3, 11))
    d = rng.integers(-3, 5, m).astype(float)
    d[d == 0] = 1.0
    d[0] = d[1]  # at least one tie
    r = paired_difference(d, np.zeros(m))
    assert r.wilcoxon_p == pytest.approx(_exact_wilcoxon_two_sided(list(d)), rel=1e-12)
    ref = st.wilcoxon(d, method=st.PermutationMethod(n_resamples=np.inf)).pvalue
    assert r.wilcoxon_p == pytest.approx(float(ref), rel=1e-9)


def test_above_fifty_pairs_normal_approximation_by_hand():
    d = np.arange(1.0, 61.0) * np.where(np.arange(60) % 3 == 0, -1.0, 1.0)  # no ties
    r = paired_difference(d, np.zeros(60))
    n = 60
    t_minus = float(np.sum(np.arange(1, 61)[np.arange(60) % 3 == 0]))
    z = (t_minus - n * (n + 1) / 4) / math.sqrt(n * (n + 1) * (2 * n + 1) / 24)
    assert r.wilcoxon_method == "approx"
    assert r.wilcoxon_p == pytest.approx(math.erfc(abs(z) / math.sqrt(2)), rel=1e-9)


def test_all_zero_differences_are_answered_with_a_caveat():
    r = paired_difference([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert r.mean == 0.0 and r.zero == 3
    assert r.wilcoxon_p is None and r.ttest_p is None and r.rank_biserial is None and r.cohen_dz is None
    assert (r.ci_low, r.ci_high) == (0.0, 0.0)
    assert not r.significant() and not r.significant(test="t")
    assert any("every difference is zero" in c for c in r.caveats)
    assert r.direction == 0


def test_zeros_dropped_from_wilcoxon():
    r = paired_difference([0.0, 1.0, 2.0, 3.0], [0.0] * 4)
    assert r.zero == 1
    assert r.wilcoxon_p == pytest.approx(2 / 8)  # three positive non-zero pairs
    assert r.min_wilcoxon_p == pytest.approx(2 / 8)
    assert any("dropped" in c for c in r.caveats)


def test_one_pair():
    r = paired_difference([2.0], [1.0])
    assert r.n == 1 and r.ci_low is None and r.ci_high is None and r.ttest_p is None
    assert r.wilcoxon_p == 1.0  # both sign patterns are as extreme
    assert r.sd == 0.0 and r.cohen_dz is None
    assert not r.significant(alpha=0.5)


def test_constant_nonzero_differences_four_operators():
    r = paired_difference([0.2] * 4, [0.1] * 4)
    assert r.ci_method == "constant" and r.ci_low == r.ci_high == pytest.approx(0.1)
    assert r.ttest_p is None and r.cohen_dz is None
    assert r.wilcoxon_p == pytest.approx(2 / 16) and r.min_wilcoxon_p == pytest.approx(0.125)
    assert any("cannot fall below 0.125" in c for c in r.caveats)
    assert not r.significant()


def test_percentile_interval_matches_exact_bootstrap_distribution():
    d = np.array([0.1, 0.25, 0.6, 1.3])
    r = paired_difference(d, np.zeros(4), method="percentile", n_resamples=20000, seed=3)
    means = np.sort([np.mean(c) for c in itertools.product(d, repeat=4)])  # 256 equally likely

    def q(p):
        return float(means[math.floor(p * (means.size - 1))])

    assert q(0.01) <= r.ci_low <= q(0.045)
    assert q(0.955) <= r.ci_high <= q(0.99)
    assert r.ci_method == "percentile"


def test_bootstrap_is_seeded():
    a = [0.3, 0.1, 0.5, 0.9, 0.2, 0.4]
    b = [0.0] * 6
    r1 = paired_difference(a, b, seed=7)
    r2 = paired_difference(a, b, seed=7)
    r3 = paired_difference(a, b, seed=8)
    assert (r1.ci_low, r1.ci_high) == (r2.ci_low, r2.ci_high)
    assert (r1.ci_low, r1.ci_high) != (r3.ci_low, r3.ci_high)
    assert r1 == r2


def test_higher_confidence_gives_wider_interval():
    a = np.random.default_rng(1).normal(0.5, 1.0, 12)
    r90 = paired_difference(a, np.zeros(12), confidence=0.90)
    r99 = paired_difference(a, np.zeros(12), confidence=0.99)
    assert r99.ci_low < r90.ci_low < r90.ci_high < r99.ci_high


def test_frozen_json_and_summary():
    r = paired_difference([1.0, 2.5, 2.0], [0.5, 0.5, 0.5], label="rmse A")
    with pytest.raises(AttributeError):
        r.mean = 0.0  # type: ignore[misc]
    d = r.to_dict()
    assert d["label"] == "rmse A" and isinstance(d["caveats"], list)
    import json

    json.dumps(d, allow_nan=False)
    assert "n = 3" in r.summary() and "Wilcoxon p" in r.summary()
    assert isinstance(r, PairedDifference)


def test_mapping_form():
    out = paired_differences(
        {"A": [1.0, 2.0], "B": [0.0, 0.0]}, {"A": [0.0, 0.0], "B": [1.0, 1.0]}, label="rmse"
    )
    assert list(out) == ["A", "B"]
    assert out["A"].label == "rmse A" and out["A"].mean == 1.5
    assert out["B"].mean == -1.0 and out["B"].direction == -1
    with pytest.raises(InvalidInputError):
        paired_differences({"A": [1.0]}, {"B": [1.0]})


@pytest.mark.parametrize(
    ("kw", "err"),
    [
        ({"a": [1.0, 2.0], "b": [1.0]}, InvalidInputError),
        ({"a": [], "b": []}, InvalidInputError),
        ({"a": [1.0, float("nan")], "b": [1.0, 2.0]}, NonFiniteInputError),
        ({"a": [[1.0]], "b": [[1.0]]}, InvalidInputError),
        ({"a": ["x"], "b": [1.0]}, InvalidInputError),
        ({"a": [1.0], "b": [1.0], "confidence": 1.0}, OutOfRangeError),
        ({"a": [1.0], "b": [1.0], "n_resamples": 10}, OutOfRangeError),
        ({"a": [1.0], "b": [1.0], "seed": -1}, OutOfRangeError),
        ({"a": [1.0], "b": [1.0], "method": "student"}, UnknownNameError),
        ({"a": [1e308, 1.0], "b": [-1e308, 0.0]}, NonFiniteInputError),
    ],
)
def test_bad_input_is_typed(kw, err):
    with pytest.raises(err):
        paired_difference(**kw)


def test_significant_checks_its_arguments():
    r = paired_difference([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    with pytest.raises(OutOfRangeError):
        r.significant(alpha=0.0)
    with pytest.raises(UnknownNameError):
        r.significant(test="anova")


def test_injected_answer_flips_significance():
    # the check can fail: the same differences with one sign flipped are no longer significant by t
    base = [0.9, 1.1, 1.0, 1.2, 0.95, 1.05, 1.15, 0.85]
    assert paired_difference(base, [0.0] * 8).significant()  # exact p = 2/256
    flipped = [-v if i % 2 else v for i, v in enumerate(base)]
    r = paired_difference(flipped, [0.0] * 8)
    assert not r.significant() and not r.significant(test="t")


# --- the statistics in the existing reports (hand-built results: no simulation needed)


def _area(rmse, time):
    from hcbf_qp.sim.metrics import AreaMetrics

    return AreaMetrics(
        rmse=rmse,
        time=time,
        samples=10,
        collisions=0,
        contact_time=0.0,
        effort=0.0,
        exits=None,
        exit_time=None,
        max_excursion=None,
        max_excursion_any=None,
        active_fraction=0.0,
    )


def _cohort(prop_rmse_a, hsc_rmse_a):
    from hcbf_qp.sim.metrics import RunMetrics
    from hcbf_qp.sim.operator_params import OperatorParams
    from hcbf_qp.sim.reproduce import CohortConfig, CohortResult

    def run(ctrl, ra, t):
        areas = {
            "A": _area(ra, 20.0 + t),
            "B": _area(0.1, 8.0),
            "C": _area(0.1, 24.0 + t),
            "all": _area(0.1, 52.0 + 2 * t),
        }
        return RunMetrics(controller=ctrl, finished=True, areas=areas)

    n = len(prop_rmse_a)
    cfg = CohortConfig(operators=n)
    runs = {
        "proposed": [run("proposed", r, -i * 0.1) for i, r in enumerate(prop_rmse_a)],
        "simple_hsc": [run("simple_hsc", r, 3.0 + 0.2 * i) for i, r in enumerate(hsc_rmse_a)],
    }
    runs["proposed_as_printed"] = runs["proposed"]
    return CohortResult(config=cfg, operators=[OperatorParams()] * n, runs=runs, logs={})


def test_table1_checks_say_whether_each_difference_is_significant():
    from hcbf_qp.sim.reproduce import format_table1

    six = _cohort([0.06, 0.05, 0.07, 0.04, 0.065, 0.055], [0.13, 0.14, 0.12, 0.15, 0.135, 0.125])
    ch = six.checks()["rmse_A_proposed_lower"]
    assert ch["holds_for_mean"] and ch["operators"] == 6
    assert ch["wilcoxon_p"] == pytest.approx(2 / 64) and ch["significant"]  # every pair lower: exact 2/2^6
    five = _cohort([0.06, 0.05, 0.07, 0.04, 0.065], [0.13, 0.14, 0.12, 0.15, 0.135])
    c5 = five.checks()["rmse_A_proposed_lower"]
    assert c5["holds_for_mean"] and c5["wilcoxon_p"] == pytest.approx(2 / 32) and not c5["significant"]
    # B: identical values in both conditions -> no difference, not significant
    b = six.checks()["rmse_B_proposed_higher"]
    assert not b["significant"] and b["wilcoxon_p"] is None
    text = format_table1(six)
    assert "RMSE A: proposed < simple HSC" in text and "significant (Wilcoxon p = 0.0312" in text
    assert "Paired differences proposed - simple HSC over 6 operator(s)" in text
    d = six.to_dict()["differences"]["rmse"]["A"]
    assert d["n"] == 6 and d["mean"] == pytest.approx(
        np.mean([0.06, 0.05, 0.07, 0.04, 0.065, 0.055]) - np.mean([0.13, 0.14, 0.12, 0.15, 0.135, 0.125])
    )
    assert "cannot fall below 0.0625" in format_table1(five)


def test_compare_formulations_reports_differences_against_the_circle():
    from hcbf_qp.compare import Comparison, FormulationResult, RunRecord

    def recs(vals):
        return [
            RunRecord(
                run=i,
                finished=True,
                rmse=v,
                task_time=50.0,
                areas={a: {"rmse": v + j, "time": 20.0 + i} for j, a in enumerate("ABC")}
                | {"all": {"rmse": v, "time": 50.0}},
            )
            for i, v in enumerate(vals)
        ]

    circle = FormulationResult("circle", "daqp", 1, "", recs([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))
    ell = FormulationResult("ellipse", "daqp", 1, "", recs([0.2, 0.3, 0.4, 0.5, 0.6, 0.7]))
    cmp = Comparison("pilot", 0, 6, [circle, ell], {"backend": "auto"})
    assert cmp.reference() == "circle"
    d = cmp.differences()
    assert list(d) == ["ellipse"]
    a = d["ellipse"]["rmse"]["A"]
    assert a["mean"] == pytest.approx(0.1) and a["wilcoxon_p"] == pytest.approx(2 / 64)
    assert d["ellipse"]["time"]["all"]["mean"] == 0.0 and d["ellipse"]["time"]["all"]["wilcoxon_p"] is None
    assert "Paired differences formulation - circle" in cmp.table()
    assert cmp.to_json()["differences"]["ellipse"]["rmse"]["all"]["n"] == 6


def test_bca_interval_does_not_move_with_a_one_ulp_change_of_an_input():
    """With four pairs many resamples are permutations of the sample; their means must tie with
    the observed mean exactly, so a one-ulp change of one difference cannot move the interval.
    (Summed in resample order, 60 of 200 such cases moved a bound by more than 1e-9, up to 0.04.)"""
    rng = np.random.default_rng(1)
    moved = []
    for trial in range(30):
        d = np.round(rng.normal(0.1, 0.15, 4), 3) + rng.normal(0.0, 1e-3, 4)
        d2 = d.copy()
        d2[1] = np.nextafter(d2[1], np.inf)
        a = paired_difference(d, np.zeros(4))
        b = paired_difference(d2, np.zeros(4))
        assert a.ci_method == b.ci_method == "BCa"
        if abs(a.ci_low - b.ci_low) > 1e-12 or abs(a.ci_high - b.ci_high) > 1e-12:
            moved.append((trial, a.ci_low, b.ci_low, a.ci_high, b.ci_high))
    assert moved == []


def test_sorted_mean_is_permutation_invariant_bit_for_bit():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(50, 7)) * 10.0 ** rng.integers(-8, 8, size=(50, 7))
    perm = np.stack([rng.permutation(row) for row in x])
    assert np.array_equal(_sorted_mean(x), _sorted_mean(perm))
    exact = np.array([math.fsum(r) / 7 for r in x])
    assert np.all(np.abs(_sorted_mean(x) - exact) <= 1e-14 * np.abs(x).max(axis=-1))
