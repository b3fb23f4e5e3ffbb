r"""Paired comparisons: the statistics a reviewer asks for, from :mod:`scipy.stats`.

Every comparison in hcbf-qp is paired: each simulated operator (or seed) drives the task under
both conditions with the same noise, so the unit of analysis is the per-pair difference
:math:`d_i = a_i - b_i` (``a`` the treatment, e.g. the proposed method or a formulation, ``b``
the baseline, e.g. simple HSC or the circle), :math:`i = 1..n`.

For the differences, :func:`paired_difference` reports

* the **mean** :math:`\bar d` with a **bootstrap confidence interval** (default 95 %,
  :func:`scipy.stats.bootstrap`, BCa, 9,999 resamples, seeded: the same call gives the same
  interval);
* the **Wilcoxon signed-rank** p-value (two-sided, on the non-zero differences: Wilcoxon's
  own convention for zeros). Up to 50 non-zero differences it is exact: without ties among
  :math:`|d_i|` from :func:`scipy.stats.wilcoxon` (``method="exact"``); with ties from the
  exact permutation distribution of the mid-rank statistic (all :math:`2^m` sign patterns,
  counted by dynamic programming on the doubled mid-ranks; what
  ``scipy.stats.wilcoxon(method=PermutationMethod())`` enumerates, without its cost), since
  the normal approximation is far off for few pairs (four equal differences: 0.046 against
  the exact 0.125). Above 50, :func:`scipy.stats.wilcoxon`'s normal approximation with the tie
  correction;
* the **paired t-test** p-value (two-sided; :func:`scipy.stats.ttest_rel`);
* two **effect sizes**: the matched-pairs rank-biserial correlation
  :math:`r = (T^+ - T^-)/(T^+ + T^-)` (Kerby 2014), with :math:`T^\pm` the rank sums of the
  positive and negative differences (ranks of :math:`|d_i|` over the non-zero ones; -1 .. 1:
  1 when every pair favours ``a > b``), and Cohen's
  :math:`d_z = \bar d / s_d` (:math:`s_d` the sample standard deviation, ``ddof = 1``);
* the number of pairs and how many differences are positive, negative and zero.

Small samples are answered, not refused: a quantity that is undefined (a t-test of one pair, a
Wilcoxon test of all-zero differences, :math:`d_z` of constant differences) is ``None`` (never
NaN) and the reason is in :attr:`PairedDifference.caveats`. The exact two-sided Wilcoxon p-value
cannot fall below :math:`2/2^{n}` (:attr:`PairedDifference.min_wilcoxon_p`): with the paper's
four operators that is 0.125, so no four-operator difference can be significant at 5 % by this
test, however large; this too is a caveat, stated whenever it applies.

References
----------
Wilcoxon, F. (1945). Individual comparisons by ranking methods. *Biometrics Bulletin* 1(6).
Kerby, D. S. (2014). The simple difference formula: an approach to teaching nonparametric
correlation. *Comprehensive Psychology* 3.
Efron, B. (1987). Better bootstrap confidence intervals. *JASA* 82(397).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .errors import InvalidInputError, NonFiniteInputError, OutOfRangeError, UnknownNameError

__all__ = [
    "BOOTSTRAP_METHODS",
    "TESTS",
    "PairedDifference",
    "paired_difference",
    "paired_differences",
]

BOOTSTRAP_METHODS: tuple[str, ...] = ("BCa", "percentile", "basic")
"""Interval methods of :func:`scipy.stats.bootstrap` accepted by :func:`paired_difference`."""

TESTS: tuple[str, ...] = ("wilcoxon", "t")
"""Tests :meth:`PairedDifference.significant` can decide by."""

_EXACT_MAX = 50


@dataclass(frozen=True)
class PairedDifference:
    r"""Statistics of the paired differences :math:`d_i = a_i - b_i` (see the module docstring).

    Attributes
    ----------
    label : str
        What was compared (e.g. ``"rmse A: proposed - simple_hsc"``).
    n : int
        Number of pairs.
    mean : float
        :math:`\bar d`.
    median : float
        Median of the differences.
    sd : float
        Sample standard deviation of the differences (``ddof = 1``; 0 for one pair).
    ci_low, ci_high : float or None
        Bootstrap confidence interval of the mean; None for one pair (no resampling
        possible); ``(d, d)`` when every difference equals ``d``.
    confidence : float
        Confidence level of the interval (e.g. 0.95).
    ci_method : str
        The bootstrap interval method used (``"BCa"``, ``"percentile"``, ``"basic"``, or
        ``"constant"`` for identical differences); BCa falls back to percentile when its
        acceleration is undefined (a caveat says so).
    wilcoxon_p : float or None
        Two-sided Wilcoxon signed-rank p-value; None when every difference is zero.
    wilcoxon_method : str or None
        ``"exact"`` (scipy's, no ties), ``"exact_ties"`` (the permutation distribution of
        the mid-ranks) or ``"approx"`` (normal approximation with tie correction, above 50
        non-zero differences); None with ``wilcoxon_p``.
    ttest_p : float or None
        Two-sided paired t-test p-value; None for one pair or constant differences.
    rank_biserial : float or None
        Matched-pairs rank-biserial correlation (-1 .. 1); None when every difference is zero.
    cohen_dz : float or None
        :math:`\bar d / s_d`; None for one pair or constant differences.
    positive, negative, zero : int
        Differences above, below and equal to 0.
    min_wilcoxon_p : float or None
        Smallest two-sided p-value the exact Wilcoxon test can give for this number of
        non-zero differences, :math:`\min(1, 2/2^{m})`; None when they are all zero.
    caveats : tuple of str
        Why a quantity is missing or to be read with care (empty when none applies).
    """

    label: str
    n: int
    mean: float
    median: float
    sd: float
    ci_low: float | None
    ci_high: float | None
    confidence: float
    ci_method: str
    wilcoxon_p: float | None
    wilcoxon_method: str | None
    ttest_p: float | None
    rank_biserial: float | None
    cohen_dz: float | None
    positive: int
    negative: int
    zero: int
    min_wilcoxon_p: float | None
    caveats: tuple[str, ...] = ()

    def p_value(self, test: str = "wilcoxon") -> float | None:
        """The p-value of ``test`` (``"wilcoxon"`` or ``"t"``); None where it is undefined.

        Parameters
        ----------
        test : {"wilcoxon", "t"}
            Wilcoxon signed-rank (default) or paired t-test.
        """
        if test not in TESTS:
            raise UnknownNameError("test", test, f"one of {', '.join(TESTS)}")
        return self.wilcoxon_p if test == "wilcoxon" else self.ttest_p

    def significant(self, alpha: float = 0.05, test: str = "wilcoxon") -> bool:
        """Whether the difference is significant at level ``alpha`` by ``test``.

        False when the p-value is undefined (e.g. every difference zero, a t-test of one
        pair).

        Parameters
        ----------
        alpha : float
            Significance level, in (0, 1); default 0.05.
        test : {"wilcoxon", "t"}
            Wilcoxon signed-rank (default) or paired t-test.
        """
        a = _level("alpha", alpha)
        p = self.p_value(test)
        return p is not None and p < a

    @property
    def direction(self) -> int:
        """Sign of the mean difference: 1, -1 or 0."""
        return 1 if self.mean > 0 else (-1 if self.mean < 0 else 0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (caveats as a list; no NaN)."""
        d = asdict(self)
        d["caveats"] = list(self.caveats)
        return d

    def summary(self, digits: int = 3) -> str:
        """One line: ``mean [ci] (n = ..., Wilcoxon p = ..., t p = ..., r = ..., d_z = ...)``.

        Parameters
        ----------
        digits : int
            Decimals of the mean and the interval.
        """

        def f(v: float | None, nd: int = digits) -> str:
            return "-" if v is None else f"{v:+.{nd}f}"

        def p(v: float | None) -> str:
            return "-" if v is None else (f"{v:.3f}" if v >= 0.001 else f"{v:.1e}")

        ci = "-" if self.ci_low is None else f"[{f(self.ci_low)}, {f(self.ci_high)}]"
        return (
            f"{f(self.mean)} {ci} (n = {self.n}, Wilcoxon p = {p(self.wilcoxon_p)}, "
            f"t p = {p(self.ttest_p)}, r = {f(self.rank_biserial, 2)}, d_z = {f(self.cohen_dz, 2)})"
        )


def _level(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise InvalidInputError(name, value, "a number in (0, 1)")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(name, value, "a number in (0, 1)") from exc
    if not 0.0 < v < 1.0:
        raise OutOfRangeError(name, value, "a number in (0, 1)")
    return v


def _vector(name: str, value: Any) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(name, value, "a sequence of numbers") from exc
    if a.ndim != 1 or a.size == 0:
        raise InvalidInputError(name, value, "a non-empty 1-D sequence of numbers")
    if not np.isfinite(a).all():
        raise NonFiniteInputError(name, value, "finite numbers")
    return a


def _finite_or_none(v: Any) -> float | None:
    f = float(v)
    return f if math.isfinite(f) else None


def _rank_biserial(d: np.ndarray) -> float | None:
    nz = d[d != 0.0]
    if nz.size == 0:
        return None
    ranks = _scipy_stats().rankdata(np.abs(nz))
    tp = float(ranks[nz > 0].sum())
    tn = float(ranks[nz < 0].sum())
    return (tp - tn) / (tp + tn)


def paired_difference(
    a: Sequence[float] | np.ndarray,
    b: Sequence[float] | np.ndarray,
    *,
    label: str = "",
    confidence: float = 0.95,
    n_resamples: int = 9999,
    seed: int = 0,
    method: str = "BCa",
) -> PairedDifference:
    r"""Statistics of the paired differences ``a - b`` (see the module docstring).

    Parameters
    ----------
    a, b : sequence of float
        The two conditions' values, pair by pair (same length :math:`n \ge 1`, finite).
    label : str
        What is compared, carried into the result.
    confidence : float
        Confidence level of the bootstrap interval, in (0, 1); default 0.95.
    n_resamples : int
        Bootstrap resamples (>= 100); default 9,999.
    seed : int
        Seed of the bootstrap's generator (``numpy.random.default_rng(seed)``), >= 0: the
        same inputs and seed give the same interval.
    method : {"BCa", "percentile", "basic"}
        Interval method of :func:`scipy.stats.bootstrap` (default BCa).

    Returns
    -------
    PairedDifference

    Raises
    ------
    InvalidInputError
        ``a`` or ``b`` empty, not 1-D or of different lengths; a bad level, resample count,
        seed or method (:class:`~hcbf_qp.errors.OutOfRangeError`,
        :class:`~hcbf_qp.errors.UnknownNameError`).
    NonFiniteInputError
        NaN or infinity in ``a`` or ``b``.
    """
    x = _vector("a", a)
    y = _vector("b", b)
    if x.shape != y.shape:
        raise InvalidInputError("b", b, f"as many values as a ({x.size})", f"got {y.size}")
    conf = _level("confidence", confidence)
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) or n_resamples < 100:
        raise OutOfRangeError("n_resamples", n_resamples, "an integer >= 100")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OutOfRangeError("seed", seed, "an integer >= 0")
    if method not in BOOTSTRAP_METHODS:
        raise UnknownNameError("method", method, f"one of {', '.join(BOOTSTRAP_METHODS)}")
    with np.errstate(over="ignore", invalid="ignore"):
        d = x - y
    if not np.isfinite(d).all():
        raise NonFiniteInputError("a - b", d, "finite differences (the inputs are too large)")
    n = int(d.size)
    caveats: list[str] = []
    mean = float(np.mean(d))
    sd = float(np.std(d, ddof=1)) if n > 1 else 0.0
    constant = bool(np.all(d == d[0]))
    pos, neg = int(np.count_nonzero(d > 0)), int(np.count_nonzero(d < 0))
    zero = n - pos - neg

    # --- bootstrap interval of the mean
    ci_low: float | None
    ci_high: float | None
    if n == 1:
        ci_low = ci_high = None
        ci_method = method
        caveats.append("one pair: no confidence interval, no t-test")
    elif constant:
        ci_low = ci_high = float(d[0])
        ci_method = "constant"
        caveats.append("every difference is equal: the interval is that value")
    else:
        ci_method = method
        ci_low, ci_high = _bootstrap(d, conf, int(n_resamples), int(seed), method)
        if ci_low is None and method == "BCa":
            ci_method = "percentile"
            caveats.append("BCa interval undefined for these differences: percentile interval instead")
            ci_low, ci_high = _bootstrap(d, conf, int(n_resamples), int(seed), "percentile")
        if n < 10:
            caveats.append(
                f"n = {n}: a bootstrap interval of so few pairs is narrower than its stated coverage"
            )

    # --- Wilcoxon signed-rank on the non-zero differences
    nz = d[d != 0.0]
    m = int(nz.size)
    wp: float | None
    wmethod: str | None
    if m == 0:
        wp, wmethod, min_wp = None, None, None
        caveats.append("every difference is zero: no Wilcoxon test (not significant)")
    else:
        ties = bool(np.unique(np.abs(nz)).size < m)
        if m > _EXACT_MAX:
            wmethod = "approx"
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                wx = _scipy_stats().wilcoxon(nz, zero_method="wilcox", method="approx")
                wp = _finite_or_none(wx.pvalue)
        elif ties:
            wmethod = "exact_ties"
            wp = _signed_rank_exact_ties(nz)
        else:
            wmethod = "exact"
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                wp = _finite_or_none(_scipy_stats().wilcoxon(nz, zero_method="wilcox", method="exact").pvalue)
        min_wp = min(1.0, 2.0 / 2.0**m)
        if zero:
            caveats.append(f"{zero} zero difference(s) dropped from the Wilcoxon test")
        if min_wp >= 0.05:
            caveats.append(
                f"{m} non-zero pair(s): the exact Wilcoxon p cannot fall below {min_wp:.4g}, "
                "so no difference can be significant at 5 % by this test"
            )
        if ties:
            caveats.append("ties among |differences|: Wilcoxon statistic on mid-ranks")

    # --- paired t-test and d_z
    tp: float | None = None
    dz: float | None = None
    if n > 1 and not constant:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tp = _finite_or_none(_scipy_stats().ttest_rel(x, y).pvalue)
        dz = mean / sd if sd > 0 else None
    elif n > 1:
        caveats.append("constant differences: no t-test, no d_z (zero variance)")

    return PairedDifference(
        label=str(label),
        n=n,
        mean=mean,
        median=float(np.median(d)),
        sd=sd,
        ci_low=ci_low,
        ci_high=ci_high,
        confidence=conf,
        ci_method=ci_method,
        wilcoxon_p=wp,
        wilcoxon_method=wmethod,
        ttest_p=tp,
        rank_biserial=_rank_biserial(d),
        cohen_dz=dz,
        positive=pos,
        negative=neg,
        zero=zero,
        min_wilcoxon_p=min_wp,
        caveats=tuple(caveats),
    )


def _signed_rank_exact_ties(nz: np.ndarray) -> float:
    r"""Exact two-sided p of the signed-rank statistic on mid-ranks (ties allowed).

    Under the null each sign is + or - with probability 1/2, independently, so
    :math:`T^+ = \sum_i w_i s_i` over the mid-ranks :math:`w_i`; with doubled mid-ranks
    (integers) the distribution of :math:`2T^+` is counted exactly by a subset-sum recursion.
    The p-value is :math:`P(|T^+ - \mu| \ge |t - \mu|)`, :math:`\mu = \sum_i w_i / 2`.
    """
    w2 = np.rint(2.0 * _scipy_stats().rankdata(np.abs(nz))).astype(np.int64)
    total = int(w2.sum())
    counts = np.zeros(total + 1, dtype=np.float64)  # 2^50 < 2^53: exact in float64
    counts[0] = 1.0
    for w in w2.tolist():
        counts[w:] = counts[w:] + counts[: total + 1 - w].copy()
    t_obs = int(w2[nz > 0].sum())
    dev = np.abs(2 * np.arange(total + 1) - total)
    return float(min(1.0, counts[dev >= abs(2 * t_obs - total)].sum() / counts.sum()))


def _sorted_mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """The mean of ``x`` along ``axis`` summed in sorted order: bit for bit on any permutation.

    The bootstrap's interval counts resampled means below (and equal to) the observed one, and
    with few pairs many resamples are permutations of the sample. Summed in resample order, their
    means differ from the observed one by rounding, so a one-ulp change of one input flipped
    those counts and moved a BCa bound by up to 0.08 m on four operators. Summed in sorted
    order, a permutation's mean is the observed mean exactly, and :func:`scipy.stats.bootstrap`
    counts it as the tie it is.
    """
    return np.mean(np.sort(x, axis=axis), axis=axis)


def _bootstrap(
    d: np.ndarray, conf: float, n_res: int, seed: int, method: str
) -> tuple[float | None, float | None]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = _scipy_stats().bootstrap(
            (d,),
            _sorted_mean,
            n_resamples=n_res,
            confidence_level=conf,
            method=method,
            rng=np.random.default_rng(seed),
            vectorized=True,
        )
    lo, hi = _finite_or_none(res.confidence_interval.low), _finite_or_none(res.confidence_interval.high)
    if lo is None or hi is None:
        return None, None
    return lo, hi


def paired_differences(
    a: Mapping[str, Sequence[float]],
    b: Mapping[str, Sequence[float]],
    *,
    label: str = "",
    confidence: float = 0.95,
    n_resamples: int = 9999,
    seed: int = 0,
    method: str = "BCa",
) -> dict[str, PairedDifference]:
    """:func:`paired_difference` per key (e.g. per area) of two mappings with the same keys.

    Parameters
    ----------
    a, b : mapping of str to sequence of float
        Per key, the two conditions' values pair by pair; the same keys in both.
    label : str
        Prefix of each result's label (``"<label> <key>"``; the key alone if empty).
    confidence : float
        Confidence level of the intervals.
    n_resamples : int
        Bootstrap resamples.
    seed : int
        Bootstrap seed (the same for every key).
    method : {"BCa", "percentile", "basic"}
        Interval method.

    Returns
    -------
    dict of str to PairedDifference
        In the key order of ``a``.

    Raises
    ------
    InvalidInputError
        Different keys, or as :func:`paired_difference`.
    """
    if set(a) != set(b):
        raise InvalidInputError("b", sorted(b), f"the keys of a ({sorted(a)})")
    return {
        k: paired_difference(
            a[k],
            b[k],
            label=f"{label} {k}".strip(),
            confidence=confidence,
            n_resamples=n_resamples,
            seed=seed,
            method=method,
        )
        for k in a
    }


def _scipy_stats() -> Any:
    """:mod:`scipy.stats`, imported on first use (about a second: not at ``import hcbf_qp.sim``)."""
    from scipy import stats

    return stats
