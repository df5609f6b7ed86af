"""The statistics behind a campaign's verdicts: paired ratios, their pooling over scenarios, proportions.

Pure functions on numpy arrays (no tables, no plotting), so that every number the report states can be checked
on its own.

Paired ratios. Every filter of a campaign runs on the same truth and measurements at a (scenario, seed), so two
filters A and B are compared seed by seed: for a metric m, ``r = m_A / m_B`` at each seed. A scenario's ratio is
the geometric mean of r, with a t-interval on ``log r``. Pooled over scenarios, each scenario weighs the same
whatever its number of seeds: the pooled log ratio is the mean of the scenario means, its variance
``sum(s_g^2 / n_g) / G^2``, and its degrees of freedom those of Welch and Satterthwaite, so that one scenario with
few, scattered seeds widens the interval as it should rather than borrowing the others' degrees of freedom.

Verdicts on a claim "m_A < m_B": it holds when the whole interval of the ratio lies below 1, is contradicted when
the whole interval lies above 1, and is not resolved otherwise. Independently of that, a difference is negligible
when the whole interval lies within 1 +- ``NEGLIGIBLE``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
#: A paired ratio whose whole interval lies within 1 +- NEGLIGIBLE is a negligible difference.
NEGLIGIBLE = 0.01

HOLDS, CONTRADICTED, NOT_RESOLVED = "holds", "contradicted", "not resolved"


def t_interval(values, *, confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """Mean of ``values`` and its two-sided t-interval; the interval is NaN for fewer than two values."""
    x = np.asarray(values, dtype=float)
    mean = float(np.mean(x)) if len(x) else math.nan
    if len(x) < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, len(x) - 1)) * float(np.std(x, ddof=1)) / math.sqrt(len(x))
    return mean, mean - half, mean + half


def bootstrap_mean(values, *, confidence: float = CONFIDENCE, n_resamples: int = 4000,
                   seed: int = 0) -> tuple[float, float, float]:
    """Mean of ``values`` and its percentile-bootstrap interval (fixed seed: the report is reproducible).

    Unlike the t-interval it stays inside the data's range, which matters for a positive, heavy-tailed quantity
    such as the RMSE of a filter that sometimes loses track."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return (float(np.mean(x)) if len(x) else math.nan), math.nan, math.nan
    means = np.random.default_rng(seed).choice(x, size=(n_resamples, len(x))).mean(axis=1)
    tail = 50 * (1 - confidence)
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return float(np.mean(x)), float(lo), float(hi)


def wilson_interval(k: int, n: int, *, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a proportion k / n (NaN for n = 0)."""
    if n == 0:
        return math.nan, math.nan
    if not 0 <= k <= n:
        raise ValueError(f"wilson_interval: k must lie in 0..{n}, got {k}")
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # At k = 0 (k = n) the lower (upper) bound is exactly 0 (1); rounding must not move it.
    return (0.0 if k == 0 else centre - half), (1.0 if k == n else centre + half)


@dataclass(frozen=True)
class Ratio:
    """Geometric-mean paired ratio ``A / B`` with its interval (NaN when there is none), over ``n`` pairs."""

    value: float
    lo: float
    hi: float
    n: int

    @property
    def has_interval(self) -> bool:
        return bool(np.isfinite(self.lo) and np.isfinite(self.hi))


def log_ratios(a, b) -> np.ndarray:
    """``log(a / b)`` of aligned pairs, keeping the pairs where both values are finite and positive."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"log_ratios: the samples are not paired (shapes {a.shape} and {b.shape})")
    keep = np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
    return np.log(a[keep]) - np.log(b[keep])


def ratio(logs, *, confidence: float = CONFIDENCE) -> Ratio:
    """Paired ratio of one scenario from its log ratios: geometric mean and t-interval."""
    x = np.asarray(logs, dtype=float)
    mean, lo, hi = t_interval(x, confidence=confidence)
    return Ratio(math.exp(mean) if np.isfinite(mean) else math.nan, math.exp(lo) if np.isfinite(lo) else math.nan,
                 math.exp(hi) if np.isfinite(hi) else math.nan, len(x))


def pooled_log_mean(groups: Sequence[np.ndarray]) -> tuple[float, float, float]:
    """Equal-weight mean of the groups' means, its standard error and its Welch-Satterthwaite degrees of freedom.

    Groups without values are ignored. The standard error is NaN when a group has a single value (its spread is
    unknown); it is 0 when every group is constant (the degrees of freedom are then infinite).
    """
    groups = [np.asarray(g, dtype=float) for g in groups if len(g)]
    if not groups:
        return math.nan, math.nan, math.nan
    mean = float(np.mean([g.mean() for g in groups]))
    if any(len(g) < 2 for g in groups):
        return mean, math.nan, math.nan
    terms = np.array([g.var(ddof=1) / len(g) for g in groups])  # variance of each group's mean
    dof = np.array([len(g) - 1 for g in groups], dtype=float)
    variance = terms.sum() / len(groups) ** 2
    df = terms.sum() ** 2 / np.sum(terms ** 2 / dof) if terms.sum() > 0 else math.inf
    return mean, math.sqrt(variance), float(df)


def pooled_ratio(groups: Sequence[np.ndarray], *, confidence: float = CONFIDENCE) -> Ratio:
    """Paired ratio pooled over scenarios (one array of log ratios each), every scenario weighing the same."""
    mean, se, df = pooled_log_mean(groups)
    n = sum(len(g) for g in groups)
    if not np.isfinite(mean):
        return Ratio(math.nan, math.nan, math.nan, n)
    if not np.isfinite(se):
        return Ratio(math.exp(mean), math.nan, math.nan, n)
    half = float(stats.t.ppf(0.5 + confidence / 2, df)) * se if se > 0 else 0.0
    return Ratio(math.exp(mean), math.exp(mean - half), math.exp(mean + half), n)


def verdict(r: Ratio, *, claim_below_one: bool = True) -> str:
    """"holds", "contradicted" or "not resolved" for the claim that the ratio is below (or above) 1."""
    if not r.has_interval:
        return NOT_RESOLVED
    below, above = r.hi < 1.0, r.lo > 1.0
    if (below and claim_below_one) or (above and not claim_below_one):
        return HOLDS
    if below or above:
        return CONTRADICTED
    return NOT_RESOLVED


def negligible(r: Ratio, *, tolerance: float = NEGLIGIBLE) -> bool:
    """Whether the whole interval lies within 1 +- ``tolerance``: whichever way it points, the difference is small."""
    return r.has_interval and 1 - tolerance < r.lo and r.hi < 1 + tolerance


def combine(verdicts: Iterable[str]) -> str:
    """One verdict for a claim made of several comparisons: contradicted if any is, holds only if all do."""
    verdicts = list(verdicts)
    if CONTRADICTED in verdicts:
        return CONTRADICTED
    return HOLDS if verdicts and all(v == HOLDS for v in verdicts) else NOT_RESOLVED
