"""Resampling schemes: cases with a certain answer, the filterpy algorithms, unbiasedness, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.monte_carlo import resampling as filterpy_resampling

from estimators.resampling import RESAMPLERS, effective_sample_size, multinomial, resample_rows, residual

SCHEMES = sorted(RESAMPLERS)


@pytest.mark.parametrize("n", [1, 7, 100, 5000])
@pytest.mark.parametrize("name", ["systematic", "stratified", "residual"])
def test_equal_weights_keep_every_particle_once(name, n):
    rng = np.random.default_rng(0)
    for _ in range(20):
        idx = RESAMPLERS[name](np.full(n, 1.0 / n), rng)
        np.testing.assert_array_equal(idx, np.arange(n))


def test_equal_weights_multinomial_counts_are_binomial():
    """Multinomial draws from equal weights: the count of each particle is Binomial(N, 1/N), mean 1 and
    variance 1 - 1/N; over 200 draws of N = 500 (100,000 counts) the total is exactly N per draw and the
    sample variance lies within 0.03 of 1 - 1/N (its sd is sqrt((mu_4 - sigma^4)/100000) ~ 0.0055 for a
    near-Poisson(1) count, so 0.03 is 5.5 sd)."""
    rng, n = np.random.default_rng(1), 500
    counts = np.array([np.bincount(multinomial(np.full(n, 1.0 / n), rng), minlength=n) for _ in range(200)])
    assert counts.sum(axis=1).tolist() == [n] * 200
    assert abs(counts.var() - (1 - 1 / n)) < 0.03
    assert (counts == 1).mean() == pytest.approx(np.exp(-1), abs=0.01)  # P(count = 1) ~ e^-1, sd 0.0015


@pytest.mark.parametrize("name", SCHEMES)
@pytest.mark.parametrize("n", [1, 2, 10, 1000])
def test_one_nonzero_weight_collapses_to_it(name, n):
    rng = np.random.default_rng(2)
    for k in {0, n // 2, n - 1}:
        w = np.zeros(n)
        w[k] = 1.0
        np.testing.assert_array_equal(RESAMPLERS[name](w, rng), np.full(n, k))


@pytest.mark.parametrize("name", SCHEMES)
def test_counts_are_unbiased(name):
    """E[copies of i] = N w_i. For every scheme the variance of a count is at most the multinomial one,
    N w_i (1 - w_i) (the others are designed to reduce it), so over M draws
    z_i = (mean count - N w_i) / sqrt(N w_i (1 - w_i) / M) has |z_i| < 4.5 with probability > 1 - 7e-6 per
    particle (normal approximation, M = 4000); for 20 particles, all pass with probability > 0.9998."""
    rng = np.random.default_rng(3)
    n, m = 20, 4000
    w = rng.random(n) ** 3
    w[3] = 0.0  # a zero weight must never be drawn
    w /= w.sum()
    counts = np.zeros(n)
    for _ in range(m):
        idx = RESAMPLERS[name](w, rng)
        assert idx.shape == (n,) and np.all(np.diff(idx) >= 0)
        counts += np.bincount(idx, minlength=n)
    assert counts[3] == 0
    expected = n * w
    sd = np.sqrt(np.maximum(n * w * (1 - w), 1e-300) / m)
    z = np.where(w > 0, (counts / m - expected) / sd, 0.0)
    assert np.all(np.abs(z) < 4.5), f"{name}: z = {np.round(z, 2)}"


@pytest.mark.parametrize("name", SCHEMES)
def test_deterministic_for_a_given_generator_state(name):
    w = np.random.default_rng(4).random(1000)
    w /= w.sum()
    a = RESAMPLERS[name](w, np.random.default_rng(99))
    b = RESAMPLERS[name](w, np.random.default_rng(99))
    c = RESAMPLERS[name](w, np.random.default_rng(100))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("name", ["systematic", "stratified", "multinomial"])
def test_same_particles_as_filterpy_for_the_same_uniforms(name, monkeypatch):
    """filterpy draws from numpy.random.random; feed it the uniforms our function draws from its Generator
    (systematic: one, stratified and multinomial: N) and compare the selected particles (as sorted indices)."""
    rng = np.random.default_rng(5)
    for n in (1, 3, 50, 2000):
        for _ in range(10):
            w = rng.random(n) ** 4
            w /= w.sum()
            state = rng.bit_generator.state
            ours = RESAMPLERS[name](w, rng)
            replay = np.random.default_rng()
            replay.bit_generator.state = state
            monkeypatch.setattr(filterpy_resampling, "random", lambda size=None: replay.random(size))
            theirs = getattr(filterpy_resampling, f"{name}_resample")(w)
            np.testing.assert_array_equal(ours, np.sort(theirs))


def test_residual_keeps_the_integer_parts():
    """floor(N w_i) copies are deterministic; only the remaining N - sum floor(N w_i) are random.
    (filterpy's residual_resample subtracts floor(N w) from w instead of N w, which is biased; not used.)"""
    w = np.array([0.35, 0.05, 0.42, 0.18])  # N w = 1.4, 0.2, 1.68, 0.72
    rng = np.random.default_rng(6)
    for _ in range(200):
        counts = np.bincount(residual(w, rng), minlength=4)
        assert counts[0] >= 1 and counts[2] >= 1 and counts.sum() == 4


def test_effective_sample_size():
    assert effective_sample_size(np.full(10, 0.1)) == pytest.approx(10)
    assert effective_sample_size(np.eye(1, 10)[0]) == 1


@pytest.mark.parametrize("bad", [[], [0.0, 0.0], [0.5, -0.1, 0.6], [np.nan, 1.0]])
def test_rejects_invalid_weights(bad):
    with pytest.raises(ValueError):
        RESAMPLERS["systematic"](np.array(bad), np.random.default_rng(0))


@pytest.mark.parametrize("name", SCHEMES)
def test_rows_are_the_single_scheme_row_by_row(name):
    """resample_rows over k rows (each its own generator) gives row j exactly what the one-row function gives
    for weights[j] and a generator in the same state, shifted by offsets[j], and consumes the same draws."""
    rng = np.random.default_rng(7)
    k, n = 5, 300
    W = rng.random((k, n)) ** 3
    W[1] = 0.0
    W[1, 17] = 1.0  # one row collapsed onto a single particle
    W[2] = 1.0  # one row of equal weights
    W /= W.sum(axis=1, keepdims=True)
    offsets = np.arange(k) * n + 3
    gens = [np.random.default_rng(100 + j) for j in range(k)]
    rows = resample_rows(name, W, gens, offsets=offsets)
    assert rows.shape == (k, n) and rows.dtype == np.intp
    for j in range(k):
        single_rng = np.random.default_rng(100 + j)
        np.testing.assert_array_equal(rows[j], RESAMPLERS[name](W[j], single_rng) + offsets[j], err_msg=f"row {j}")
        assert gens[j].bit_generator.state == single_rng.bit_generator.state
    np.testing.assert_array_equal(resample_rows(name, W[:1], [np.random.default_rng(100)])[0],
                                  RESAMPLERS[name](W[0], np.random.default_rng(100)))


def test_rows_reject_bad_input():
    with pytest.raises(ValueError, match="one generator per row"):
        resample_rows("systematic", np.full((2, 3), 1 / 3), [np.random.default_rng(0)])
    with pytest.raises(ValueError, match="unknown resampling scheme"):
        resample_rows("bogus", np.full((1, 3), 1 / 3), [np.random.default_rng(0)])
    with pytest.raises(ValueError, match="non-negative"):
        resample_rows("stratified", np.array([[0.5, 0.5], [0.0, 0.0]]), [np.random.default_rng(0)] * 2)
