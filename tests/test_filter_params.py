"""FilterParams validation, the physically sized defaults, the paper presets and make_filter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import build_filter, paper_params
from estimators import EKF, UKF, FilterParams, ParticleFilter, default_q_diagonal
from estimators.model import QuadrotorModel
from quadsim.loading import load_filter_params

PRESETS = Path(__file__).resolve().parents[1] / "configs" / "filters"
GOOD_Q = np.diag([1e-4] * 6)
GOOD_R = np.diag([0.01, 0.01])


@pytest.mark.parametrize("field, value", [
    ("Q", np.diag([1e-4, 1e-4, -1e-4, 1e-4, 1e-4, 1e-4])),  # negative variance
    ("Q", np.diag([1e-4, 1e-4, 0.0, 1e-4, 1e-4, 1e-4])),  # singular
    ("Q", GOOD_Q + np.eye(6, k=1) * 1e-5),  # not symmetric
    ("Q", np.full((6, 6), np.nan)),
    ("Q", np.eye(5)),  # wrong size for x0 / P0 defaults
    ("R", np.array([[0.01, 0.02], [0.02, 0.01]])),  # symmetric, indefinite
    ("R", np.diag([0.01, 0.0])),
    ("P0", -np.eye(6)),
])
def test_not_positive_definite_is_rejected_by_name(field, value):
    kwargs = {"Q": GOOD_Q, "R": GOOD_R, field: value}
    with pytest.raises(ValueError, match=field if field != "Q" or value.shape == (6, 6) else "x0 and P0"):
        FilterParams(**kwargs)


@pytest.mark.parametrize("option, value, word", [
    ("alpha", 0.0, "alpha"), ("kappa", -6.0, "kappa"), ("n_particles", 0, "n_particles"),
    ("n_particles", 2.5, "n_particles"), ("resampling", "bogus", "resampling"),
    ("resample_threshold", 1.5, "resample_threshold"), ("x0", [0.0] * 5, "x0"),
])
def test_other_fields_are_checked(option, value, word):
    with pytest.raises(ValueError, match=word):
        FilterParams(Q=GOOD_Q, R=GOOD_R, **{option: value})


def test_from_diagonals_names_the_bad_diagonal():
    with pytest.raises(ValueError, match="q"):
        FilterParams.from_diagonals([1e-4, 0.0, 1e-4, 1e-4, 1e-4, 1e-4], [0.01, 0.01])
    with pytest.raises(ValueError, match="r"):
        FilterParams.from_diagonals([1e-4] * 6, [0.01, -0.01])
    with pytest.raises(TypeError):
        FilterParams.from_diagonals([1e-4] * 6, [0.01, 0.01], n_particle=10)  # misspelt option


def test_params_are_frozen_read_only_copies():
    q = np.diag([1e-4] * 6)
    p = FilterParams(Q=q, R=GOOD_R)
    q[0, 0] = 5.0
    assert p.Q[0, 0] == 1e-4
    with pytest.raises(ValueError):
        p.Q[0, 0] = 1.0
    with pytest.raises(AttributeError):
        p.alpha = 2.0  # type: ignore[misc]
    assert p.replace(alpha=0.4).alpha == 0.4 and p.alpha == 1.0


def test_default_q_follows_the_drag_reasoning():
    """a_x = rho CdA_x sigma_u^2 / (2 m) = 1.225 * 0.05 * 13.22^2 / 3 = 3.568 m/s^2, a_z = 2.001 m/s^2;
    tau = L/V = 67.4/70 and 10/70 s; white noise: q_c = 2 a^2 tau, Q = (q_c dt^3/3, q_c dt) per axis;
    per step: Q = ((a dt^2/2)^2, (a dt)^2)."""
    dt = 0.01
    a_x, a_z = 1.225 * 0.05 * 13.22**2 / 3.0, 1.225 * 0.1 * 7.0**2 / 3.0
    assert a_x == pytest.approx(3.568, abs=1e-3) and a_z == pytest.approx(2.001, abs=1e-3)
    WIND = dict(accel_x_mps2=a_x, accel_z_mps2=a_z, tau_x_s=67.4 / 70, tau_z_s=10 / 70)
    qc_x, qc_z = 2 * a_x**2 * 67.4 / 70, 2 * a_z**2 * 10 / 70
    assert qc_x == pytest.approx(24.5, abs=0.05) and qc_z == pytest.approx(1.144, abs=1e-3)
    q = default_q_diagonal(dt, **WIND)
    np.testing.assert_allclose(q, [qc_x * dt**3 / 3, qc_z * dt**3 / 3, qc_x * dt, qc_z * dt, 2.5e-11, 1e-6])
    q_step = default_q_diagonal(dt, **WIND, kind="per_step")
    np.testing.assert_allclose(q_step[:4], [(a_x * dt**2 / 2) ** 2, (a_z * dt**2 / 2) ** 2, (a_x * dt) ** 2,
                                            (a_z * dt) ** 2])
    assert default_q_diagonal(0.02, **WIND)[2] == pytest.approx(2 * q[2])  # white noise: velocity variance ~ dt
    assert default_q_diagonal(0.02, **WIND, kind="per_step")[2] == pytest.approx(4 * q_step[2])  # per step: ~ dt^2
    p = paper_params(dt, **WIND)
    np.testing.assert_array_equal(p.R, np.diag([0.01, 0.01]))  # the true measurement noise
    np.testing.assert_array_equal(np.diag(p.Q), q)
    with pytest.raises(ValueError):
        default_q_diagonal(0.0, **WIND)
    with pytest.raises(ValueError, match="kind"):
        default_q_diagonal(dt, **WIND, kind="dwna")


PAPER_PRESETS = {
    "paper_ekf_j1.yaml": ("ekf", [4.83e-05, 2.25e-03, 1.25e-03, 1.86e-03, 2.23e-05, 2.19e-05], [0.9999, 0.9999]),
    "paper_ekf_j2.yaml": ("ekf", [9.9924e-05, 3.7216e-05, 7.5426e-05, 2.9733e-04, 9.3899e-05, 1.7283e-05],
                          [0.9999, 0.999]),
    "paper_ukf_j1.yaml": ("ukf", [1e-18, 1e-11, 1e-19, 1e-10, 1e-17, 1e-12], [0.9999999, 0.9999999]),
    "paper_pf.yaml": ("pf", [4.8254e-05, 2.2522e-03, 1.2468e-03, 1.8631e-03, 2.2304e-05, 2.1894e-05], [0.9999, 0.999]),
}
ALLOWED_KEYS = {"filter", "q", "r", "alpha", "beta", "kappa", "n_particles", "resampling", "resample_threshold",
                "x0", "p0"}


@pytest.mark.parametrize("file", sorted(PAPER_PRESETS))
def test_presets_hold_the_papers_values(file):
    data = yaml.safe_load((PRESETS / file).read_text())
    name, q, r = PAPER_PRESETS[file]
    assert set(data) <= ALLOWED_KEYS
    assert data["filter"] == name
    assert data["q"] == q and data["r"] == r
    # PyYAML reads 1e-18 (no dot) as text: the project's own loader must accept every shipped preset as numbers
    loaded = load_filter_params(PRESETS / file)
    assert loaded.q == tuple(q) and loaded.r == tuple(r) and loaded.filter == name
    options = {k: data[k] for k in data if k not in ("filter", "q", "r")}
    params = FilterParams.from_diagonals(data["q"], data["r"], **options)
    if name == "ukf":
        assert (params.alpha, params.beta, params.kappa) == (0.4, 2.0, 0.0)
    if name == "pf":
        assert params.n_particles == 5000
    f = build_filter(name, params, QuadrotorModel(), rng=np.random.default_rng(0))
    f.predict(QuadrotorModel().params.hover_input())
    f.update(np.array([0.0, 10.0]))
    assert np.all(np.isfinite(f.x))


def test_the_registry_builds_each_filter_class():
    p, model = paper_params(0.01, n_particles=100), QuadrotorModel()
    assert type(build_filter("EKF", p, model)) is EKF
    assert type(build_filter("ukf", p, model, rng=np.random.default_rng(0))) is UKF  # rng ignored
    assert type(build_filter("pf", p, model, rng=np.random.default_rng(0))) is ParticleFilter
    with pytest.raises(ValueError, match="unknown filter"):
        build_filter("kf", p, model)


@pytest.mark.parametrize("name", ["ekf", "ukf", "pf"])
def test_every_filter_keeps_the_interface_contract(name):
    """What ``estimators.base.Filter`` promises, checked on values (an isinstance check on a runtime-checkable
    Protocol would only see attribute names): y = 0 and S = H P H^T + R before the first update; after
    ``update``, x_prior and P_prior are what ``predict`` left, y = z - H x_prior and S = H P_prior H^T + R."""
    p, model = paper_params(0.01, n_particles=500), QuadrotorModel()
    f = build_filter(name, p, model, rng=np.random.default_rng(0))
    H, R = model.H, p.R
    assert f.name == name
    np.testing.assert_array_equal(f.y, np.zeros(2))
    np.testing.assert_allclose(f.S, H @ f.P @ H.T + R, rtol=0, atol=1e-14 * np.abs(f.S).max())
    if name != "pf":  # the PF's P is the sample covariance of its initial cloud
        np.testing.assert_array_equal(f.x, p.x0)
        np.testing.assert_array_equal(f.P, p.P0)
    u = model.params.hover_input() + [0.5, 0.01]
    for z in ([0.05, 10.1], [0.02, 9.95], [-0.1, 10.0]):
        f.predict(u)
        x_pred, P_pred = f.x.copy(), f.P.copy()
        f.update(np.array(z))
        assert f.x.shape == (6,) and f.P.shape == (6, 6) and f.y.shape == (2,) and f.S.shape == (2, 2)
        np.testing.assert_array_equal(f.x_prior, x_pred)
        np.testing.assert_array_equal(f.P_prior, P_pred)
        np.testing.assert_allclose(f.y, np.array(z) - H @ x_pred, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.S, H @ P_pred @ H.T + R, rtol=0, atol=1e-12 * np.abs(f.S).max())
        np.testing.assert_allclose(f.P, f.P.T, rtol=0, atol=1e-15 * np.abs(f.P).max())
        assert np.all(np.linalg.eigvalsh(f.P) > 0)
        # the update moved the estimate towards the measurement and shrank the position variance
        assert np.linalg.norm(H @ f.x - z) < np.linalg.norm(H @ x_pred - z)
        assert np.all(np.diag(f.P)[:2] < np.diag(P_pred)[:2])
