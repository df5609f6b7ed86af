"""The fast RK4 in ``estimators.model.propagate`` against textbook RK4 of ``f``, on every code path
(one state; small batches, looped; large batches on contiguous rows, C- or F-ordered input)."""

from __future__ import annotations

import numpy as np
import pytest

from estimators import model

PARAMS = model.QuadrotorParams()


def textbook_rk4(x, u, dt, substeps=1):
    h = dt / substeps
    for _ in range(substeps):
        k1 = model.f(x, u, PARAMS)
        k2 = model.f(x + 0.5 * h * k1, u, PARAMS)
        k3 = model.f(x + 0.5 * h * k2, u, PARAMS)
        k4 = model.f(x + h * k3, u, PARAMS)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def states(n, rng):
    # far from hover too: pitch up to +-3 rad, pitch rates of several rad/s
    return rng.normal(size=(n, 6)) * [5.0, 5.0, 3.0, 3.0, 1.5, 3.0] + [0.0, 10.0, 0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("n", [1, 5, 16, 17, 1000])
@pytest.mark.parametrize("per_state_input", [False, True])
@pytest.mark.parametrize("dt, substeps", [(0.01, 1), (0.05, 3)])
def test_equals_textbook_rk4(n, per_state_input, dt, substeps):
    rng = np.random.default_rng(n + 10 * substeps)
    x = states(n, rng)
    u = (np.column_stack([rng.uniform(0, 30, n), rng.normal(scale=0.3, size=n)]) if per_state_input
         else np.array([14.0, 0.05]))
    fast = model.propagate(x, u, dt, PARAMS, substeps=substeps)
    ref = textbook_rk4(x, u, dt, substeps)
    assert fast.shape == ref.shape
    # same algorithm, rearranged (closed-form pitch stages, half-angle tangents): rounding only
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-13 * max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("n", [7, 40, 1000])
@pytest.mark.parametrize("substeps", [1, 3])
def test_batched_is_bit_identical_to_one_at_a_time(n, substeps):
    rng = np.random.default_rng(1)
    x = states(n, rng)
    us = np.column_stack([rng.uniform(0, 30, n), rng.normal(scale=0.3, size=n)])
    for u in (us, us[0]):
        batched = model.propagate(x, u, 0.01, PARAMS, substeps=substeps)
        single = np.array([model.propagate(xi, ui, 0.01, PARAMS, substeps=substeps)
                           for xi, ui in zip(x, np.broadcast_to(u, (n, 2)))])
        np.testing.assert_array_equal(batched, single)
        # the particle filter's layout: an (N, 6) view of a C-contiguous (6, N) array
        np.testing.assert_array_equal(model.propagate(np.ascontiguousarray(x.T).T, u, 0.01, PARAMS,
                                                      substeps=substeps), batched)


def test_broadcasting_and_input_untouched():
    rng = np.random.default_rng(2)
    x = states(30, rng).reshape(3, 10, 6)
    u = np.column_stack([rng.uniform(10, 20, 10), np.zeros(10)])
    x_copy = x.copy()
    out = model.propagate(x, u, 0.01, PARAMS)
    assert out.shape == (3, 10, 6)
    np.testing.assert_array_equal(x, x_copy)
    np.testing.assert_array_equal(out[2, 4], model.propagate(x[2, 4], u[4], 0.01, PARAMS))
    one_state_many_inputs = model.propagate(x[0, 0], u, 0.01, PARAMS)
    assert one_state_many_inputs.shape == (10, 6)
    for i in range(10):  # each row is that state under input i
        np.testing.assert_array_equal(one_state_many_inputs[i], model.propagate(x[0, 0], u[i], 0.01, PARAMS))
    assert len({tuple(row) for row in one_state_many_inputs}) == 10  # the inputs differ, so must the rows


def test_hover_is_a_fixed_point_of_the_fast_step():
    x = np.tile([3.0, 10.0, 0.0, 0.0, 0.0, 0.0], (100, 1))
    out = model.propagate(x, PARAMS.hover_input(), 0.01, PARAMS)
    np.testing.assert_array_equal(out, x)
