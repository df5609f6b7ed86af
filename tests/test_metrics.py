"""Scores against small hand-computed cases."""

import numpy as np
import pytest

from quadsim.experiment.metrics import chi2_mean_bounds, cost_j1, cost_j2, normalised_squared, rmse


def test_j1_by_hand():
    est = np.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0]])
    true = np.array([[0.5, 10.0], [1.0, 10.0], [1.0, 12.5]])
    # p_n: 0.25 + 0 + 1 ; h: 0 + 1 + 0.25
    assert cost_j1(est, true) == pytest.approx(2.5)


def test_j2_by_hand():
    est = np.array([[0.0, 10.0], [1.0, 10.5], [1.0, 10.0]])
    meas = np.array([[0.3, 10.0], [1.0, 10.0], [0.6, 10.0]])
    rms_pn = np.sqrt((0.09 + 0.0 + 0.16) / 3)
    rms_h = np.sqrt((0.0 + 0.25 + 0.0) / 3)
    smooth_pn = 1.0 + 0.0
    smooth_h = 0.5 + 0.5
    expected = 1 * rms_pn + 60 * rms_h + 10 * smooth_pn + 5 * smooth_h
    assert cost_j2(est, meas) == pytest.approx(expected)


def test_costs_batch_over_leading_axes():
    rng = np.random.default_rng(1)
    est, meas = rng.normal(size=(4, 50, 2)), rng.normal(size=(4, 50, 2))
    np.testing.assert_allclose(cost_j2(est, meas), [cost_j2(e, m) for e, m in zip(est, meas)], rtol=1e-15)
    np.testing.assert_allclose(cost_j1(est, meas), [cost_j1(e, m) for e, m in zip(est, meas)], rtol=1e-15)


def test_rmse_and_normalised_squared():
    np.testing.assert_allclose(rmse(np.array([[1.0, 0.0], [-1.0, 2.0]]), np.zeros((2, 2))), [1.0, np.sqrt(2.0)])
    cov = np.diag([4.0, 0.25])
    assert normalised_squared(np.array([2.0, 0.5]), cov) == pytest.approx(1.0 + 1.0)


def test_chi2_mean_bounds_shrink_to_dof():
    lo, hi = chi2_mean_bounds(6, 1)
    assert lo == pytest.approx(1.2373, abs=1e-3) and hi == pytest.approx(14.449, abs=1e-2)
    lo, hi = chi2_mean_bounds(6, 10_000)
    assert 5.9 < lo < 6 < hi < 6.1


def test_singular_covariance_gives_infinite_nees_not_an_error():
    cov = np.stack([np.eye(2), np.zeros((2, 2))])
    nees = normalised_squared(np.array([[1.0, 0.0], [0.1, 0.0]]), cov)
    assert nees[0] == pytest.approx(1.0) and nees[1] == np.inf
