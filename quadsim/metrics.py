"""Scores of an estimate against truth: RMSE, NEES and NIS with chi-square bounds, the paper's J1 and J2 (SPEC §6).

Arrays are time-major with any leading batch axes: ``(..., n_steps, n)``, so the same functions score one run or a
whole GA population.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

# Weights of the paper's smoothing cost J2 (Sec. III-C): b1, b2 on the measurement residual, a1, a2 on smoothness.
J2_WEIGHTS = {"b1": 1.0, "b2": 60.0, "a1": 10.0, "a2": 5.0}


def rmse(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Root-mean-square error per component over time: ``(..., n_steps, n)`` -> ``(..., n)``."""
    return np.sqrt(np.mean((np.asarray(estimate) - np.asarray(truth)) ** 2, axis=-2))


def normalised_squared(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """``e^T C^-1 e`` per step: error ``(..., n)``, covariance ``(..., n, n)`` -> ``(...)`` (NEES or NIS)."""
    error, covariance = np.asarray(error), np.asarray(covariance)
    try:
        solved = np.linalg.solve(covariance, error[..., None])[..., 0]
        return np.einsum("...i,...i->...", error, solved)
    except np.linalg.LinAlgError:
        # A collapsed particle cloud has a singular covariance: it claims no uncertainty, so its NEES is infinite.
        flat_e, flat_c = error.reshape(-1, error.shape[-1]), covariance.reshape(-1, *covariance.shape[-2:])
        out = np.empty(len(flat_e))
        for i, (e, c) in enumerate(zip(flat_e, flat_c)):
            try:
                out[i] = e @ np.linalg.solve(c, e)
            except np.linalg.LinAlgError:
                out[i] = np.inf
        return out.reshape(error.shape[:-1])


def chi2_mean_bounds(dof: int, n_samples: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided bounds of the mean of ``n_samples`` independent chi-square(dof) variables.

    The sum of n such variables is chi-square(n dof). Successive filter errors are correlated, so over one run
    these bounds are a guide, not an exact test; over independent runs (the Monte Carlo tests) they are exact.
    """
    tail = 0.5 * (1.0 - confidence)
    lo, hi = stats.chi2.ppf([tail, 1.0 - tail], dof * n_samples) / n_samples
    return float(lo), float(hi)


def cost_j1(est_pos: np.ndarray, true_pos: np.ndarray) -> np.ndarray:
    """Paper's J1: sum_i (p_n,true - p_n,est)^2 + sum_i (h_true - h_est)^2. ``(..., n_steps, 2)`` -> ``(...)``."""
    return np.sum((np.asarray(true_pos) - np.asarray(est_pos)) ** 2, axis=(-2, -1))


def cost_j2(est_pos: np.ndarray, meas_pos: np.ndarray, *, b1: float = J2_WEIGHTS["b1"], b2: float = J2_WEIGHTS["b2"],
            a1: float = J2_WEIGHTS["a1"], a2: float = J2_WEIGHTS["a2"]) -> np.ndarray:
    """Paper's J2 (no truth needed): b1 RMS(p_n,meas - p_n,est) + b2 RMS(h_meas - h_est)
    + a1 sum|diff(p_n,est)| + a2 sum|diff(h_est)|. ``(..., n_steps, 2)`` -> ``(...)``."""
    est_pos = np.asarray(est_pos)
    residual_rms = rmse(est_pos, meas_pos)
    roughness = np.sum(np.abs(np.diff(est_pos, axis=-2)), axis=-2)
    return (b1 * residual_rms[..., 0] + b2 * residual_rms[..., 1]
            + a1 * roughness[..., 0] + a2 * roughness[..., 1])


@dataclass(frozen=True)
class FilterScore:
    """Everything the run table and the metrics file (SPEC §8) report for one filter."""

    rmse: np.ndarray  # (6,)
    rmse_position: float  # sqrt(mean over steps of |p - p_true|^2), m
    nees_mean: float
    nis_mean: float
    nees_bounds: tuple[float, float]
    nis_bounds: tuple[float, float]
    cost_j1: float
    cost_j2: float
    step_time_us_median: float
    step_time_us_p95: float


def score(estimate: np.ndarray, covariance: np.ndarray, innovation: np.ndarray, innovation_cov: np.ndarray,
          truth: np.ndarray, measurement: np.ndarray, step_time_s: np.ndarray) -> FilterScore:
    """Score one filter: per-step posterior ``estimate`` (n, 6) and ``covariance`` (n, 6, 6), ``innovation`` (n, 2)
    and its covariance (n, 2, 2), ``truth`` (n, 6), ``measurement`` (n, 2), ``step_time_s`` (n,)."""
    error = estimate - truth
    nees = normalised_squared(error, covariance)
    nis = normalised_squared(innovation, innovation_cov)
    n = len(truth)
    return FilterScore(
        rmse=rmse(estimate, truth),
        rmse_position=float(np.sqrt(np.mean(np.sum(error[:, :2] ** 2, axis=1)))),
        nees_mean=float(np.mean(nees)),
        nis_mean=float(np.mean(nis)),
        nees_bounds=chi2_mean_bounds(truth.shape[1], n),
        nis_bounds=chi2_mean_bounds(measurement.shape[1], n),
        cost_j1=float(cost_j1(estimate[:, :2], truth[:, :2])),
        cost_j2=float(cost_j2(estimate[:, :2], measurement)),
        step_time_us_median=float(np.median(step_time_s) * 1e6),
        step_time_us_p95=float(np.percentile(step_time_s, 95) * 1e6),
    )
