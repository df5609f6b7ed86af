"""Tests of quadsim.wind: MIL-F-8785C parameters and spectra, shaping filters, exact discretisation, generator
statistics, the gust models of the registry. (The drag the gusts cause: tests/test_wind_force.py.)

Statistical tests use fixed seeds, so they are deterministic; each states the confidence it would have for a random
seed, i.e. how often a correct generator would fail it.

Spectral convention (module docstring of quadsim.wind.shaping): white noise of two-sided intensity S0 = pi through H(s) gives
a one-sided spectrum ``S0/pi |H(j omega)|^2`` per rad/s, i.e. ``2 S0 |H(j 2 pi f)|^2 = 2 pi |H(j 2 pi f)|^2`` per Hz,
which is what ``scipy.signal.welch`` (one-sided, density) estimates.
"""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
import scipy.stats

from quadsim import wind
from quadsim.config import CONFIG_DIR, WindConfig
from quadsim.loading import load_scenario
from quadsim import registry
from quadsim.wind import turbulence

DT_S = 1e-3  # the physics step
FS_HZ = 1.0 / DT_S
PAPER = wind.low_altitude_params(10.0, 70.0)  # the paper's case: h = 10 m, W20 = 70 m/s
GUST_MODELS = ("von_karman", "dryden", "paper")


def sig3(x: float) -> float:
    """x rounded to 3 significant digits."""
    return float(f"{x:.3g}")


def all_filters():
    """(label, ShapingFilter) for the six gust filters of the paper's case."""
    out = []
    for model in GUST_MODELS:
        for comp, h in zip("uw", wind.Turbulence(model, PAPER).filters):
            out.append((f"{model}-{comp}", h))
    return out


FILTERS = all_filters()
FILTER_IDS = [label for label, _ in FILTERS]


def output_autocov(h: wind.ShapingFilter, dt_s: float, n_lags: int) -> np.ndarray:
    """Exact autocovariance r(tau) = C Phi^tau P C^T, tau = 0 .. n_lags-1, of the sampled filter output."""
    phi, _ = h.discretise(dt_s)
    rows = h.C.copy()  # (1, n): C Phi^tau for tau in [0, len)
    step = phi
    while rows.shape[0] < n_lags:  # doubling: rows for [len, 2 len) are rows @ Phi^len
        rows = np.vstack([rows, rows @ step])
        step = step @ step
    return rows[:n_lags] @ h.stationary_covariance() @ h.C[0]


def var_of_sample_variance(r: np.ndarray) -> float:
    """Var of s^2 = mean(y^2) over N = len(r) samples of a zero-mean Gaussian sequence with autocovariance r.

    Var(s^2) = 2/N^2 sum_ij r(i-j)^2 = 2/N^2 [N r0^2 + 2 sum_tau (N - tau) r(tau)^2].
    """
    n = r.size
    tau = np.arange(1, n)
    return 2.0 / n**2 * (n * r[0] ** 2 + 2.0 * np.sum((n - tau) * r[1:] ** 2))


# ----------------------------------------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------------------------------------


def test_paper_case_parameters():
    p = PAPER
    assert sig3(p.sigma_w_mps) == 7.00
    assert round(p.sigma_u_mps, 2) == 13.22  # quoted to 4 digits; 3 would be 13.2
    assert sig3(p.length_w_m) == 10.0
    assert sig3(p.length_u_m) == 67.4
    assert p.airspeed_mps == 70.0  # V defaults to W20


def test_low_altitude_formulas_use_feet():
    # h = 100 ft exactly, W20 = 30 m/s, V given: evaluate the standard in feet by hand.
    h_ft = 100.0
    p = wind.low_altitude_params(h_ft * 0.3048, 30.0, airspeed_mps=12.0)
    base = 0.177 + 0.000823 * h_ft
    assert p.length_w_m == pytest.approx(h_ft * 0.3048, rel=1e-12)
    assert p.length_u_m == pytest.approx(h_ft / base**1.2 * 0.3048, rel=1e-12)
    assert p.sigma_w_mps == pytest.approx(3.0, rel=1e-12)
    assert p.sigma_u_mps == pytest.approx(3.0 / base**0.4, rel=1e-12)
    assert p.airspeed_mps == 12.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("airspeed_mps", 0.0),
        ("airspeed_mps", -5.0),
        ("sigma_u_mps", -1.0),
        ("sigma_w_mps", -0.1),
        ("length_u_m", 0.0),
        ("length_w_m", -3.0),
        ("sigma_u_mps", float("nan")),
    ],
)
def test_bad_turbulence_params(field, value):
    kwargs = dict(sigma_u_mps=1.0, sigma_w_mps=1.0, length_u_m=10.0, length_w_m=10.0, airspeed_mps=10.0)
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        wind.TurbulenceParams(**kwargs)


@pytest.mark.parametrize(
    "args, kwargs, name",
    [
        ((10.0, -1.0), {}, "w20_mps"),
        ((0.0, 70.0), {}, "altitude_m"),
        ((-1.0, 70.0), {}, "altitude_m"),
        ((304.8, 70.0), {}, "altitude_m"),  # h < 1000 ft is the model's range
        ((500.0, 70.0), {}, "altitude_m"),
        ((10.0, 0.0), {}, "airspeed_mps"),  # V defaults to W20 = 0
        ((10.0, 70.0), {"airspeed_mps": 0.0}, "airspeed_mps"),
        ((10.0, 70.0), {"airspeed_mps": -70.0}, "airspeed_mps"),
    ],
)
def test_bad_low_altitude_inputs(args, kwargs, name):
    with pytest.raises(ValueError, match=name):
        wind.low_altitude_params(*args, **kwargs)


def test_zero_wind_with_explicit_airspeed_is_valid():
    p = wind.low_altitude_params(10.0, 0.0, airspeed_mps=5.0)
    assert p.sigma_u_mps == 0.0 and p.sigma_w_mps == 0.0


# ----------------------------------------------------------------------------------------------------------------------
# Shaping filters: state space, variance convention, spectra
# ----------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("label, h", FILTERS, ids=FILTER_IDS)
def test_state_space_matches_transfer_function(label, h):
    omega = np.logspace(-2, 3, 50)
    n = h.order
    h_ss = np.array([(h.C @ np.linalg.solve(1j * w * np.eye(n) - h.A, h.B))[0, 0] for w in omega])
    np.testing.assert_allclose(h_ss, h.transfer(omega), rtol=1e-10)


@pytest.mark.parametrize("label, h", FILTERS, ids=FILTER_IDS)
def test_lyapunov_variance_equals_spectral_integral(label, h):
    # C P C^T = S0/pi * integral_0^inf |H(j w)|^2 dw (Parseval with E[n(t)n(t+tau)] = S0 delta(tau)).
    integral, err = scipy.integrate.quad(lambda w: abs(h.transfer(w)) ** 2, 0.0, np.inf, limit=500, epsabs=0)
    assert h.stationary_variance() == pytest.approx(h.noise_intensity / math.pi * integral, rel=1e-7)


def test_noise_intensity_scales_variance():
    # Same H, S0 = 2 instead of pi: variance scales by 2/pi; the 1-state case has the closed form S0 K^2 / (2 a).
    k, a = 3.0, 0.5
    h_pi = wind.ShapingFilter([k], [1.0, a])
    h_2 = wind.ShapingFilter([k], [1.0, a], noise_intensity=2.0)
    assert h_pi.stationary_variance() == pytest.approx(math.pi * k**2 / (2 * a), rel=1e-12)
    assert h_2.stationary_variance() == pytest.approx(2.0 * k**2 / (2 * a), rel=1e-12)


def test_dryden_and_paper_variance_is_sigma_squared():
    for model in ("dryden", "paper"):
        np.testing.assert_allclose(
            wind.Turbulence(model, PAPER).stationary_std(), [PAPER.sigma_u_mps, PAPER.sigma_w_mps], rtol=1e-10
        )


def test_paper_form_gain_closed_form():
    # H = K / (s^2 + 2 zeta wn s + wn^2): variance S0 K^2 / (4 zeta wn^3) = sigma^2 with K = 2 sigma sqrt(zeta wn^3/S0).
    zeta, wn = 0.4, 3.0
    h_u, h_w = wind.paper_filters(PAPER, zeta=zeta, wn_radps=(wn, 2 * wn))
    gain = h_u.num[-1]
    assert gain == pytest.approx(2 * PAPER.sigma_u_mps * math.sqrt(zeta * wn**3 / math.pi), rel=1e-12)
    assert math.pi * gain**2 / (4 * zeta * wn**3) == pytest.approx(PAPER.sigma_u_mps**2, rel=1e-12)
    assert h_u.stationary_variance() == pytest.approx(PAPER.sigma_u_mps**2, rel=1e-10)
    assert h_w.stationary_variance() == pytest.approx(PAPER.sigma_w_mps**2, rel=1e-10)


def test_paper_default_wn_matches_von_karman_low_frequency_level():
    h_u, h_w = wind.paper_filters(PAPER)
    phi0 = wind.von_karman_psd(np.array([0.0]), PAPER)[:, 0]
    for h, target in zip((h_u, h_w), phi0):
        assert h.noise_intensity / math.pi * abs(h.transfer(0.0)) ** 2 == pytest.approx(target, rel=1e-12)
    wn_u, wn_w = wind.paper_default_wn_radps(PAPER, 1 / math.sqrt(2))
    assert wn_u == pytest.approx(math.sqrt(2) * 70.0 / PAPER.length_u_m, rel=1e-12)
    assert wn_w == pytest.approx(2 * math.sqrt(2) * 70.0 / PAPER.length_w_m, rel=1e-12)


def test_true_von_karman_spectrum_integrates_to_sigma_squared():
    for comp, sigma in enumerate((PAPER.sigma_u_mps, PAPER.sigma_w_mps)):
        integral, _ = scipy.integrate.quad(
            lambda w: wind.von_karman_psd(np.array([w]), PAPER)[comp, 0], 0.0, np.inf, limit=500
        )
        assert integral == pytest.approx(sigma**2, rel=2e-3)  # 1.339 is rounded; exact constant gives 1.0000


def test_dryden_spectrum_is_the_dryden_filters_and_integrates_to_sigma_squared():
    # The Dryden spectra are rational: S0/pi |H|^2 of the Dryden filters equals them to rounding, and (unlike the
    # rounded 1.339 of Von Karman) they integrate to sigma^2 exactly.
    omega = np.logspace(-3, 3, 500)
    true = wind.dryden_psd(omega, PAPER)
    for comp, (h, sigma) in enumerate(zip(wind.dryden_filters(PAPER), (PAPER.sigma_u_mps, PAPER.sigma_w_mps))):
        np.testing.assert_allclose(h.noise_intensity / math.pi * np.abs(h.transfer(omega)) ** 2, true[comp],
                                   rtol=1e-12)
        integral, _ = scipy.integrate.quad(lambda w: wind.dryden_psd(np.array([w]), PAPER)[comp, 0], 0.0, np.inf,
                                           limit=500)
        assert integral == pytest.approx(sigma**2, rel=1e-8)


def test_von_karman_rational_filters_follow_true_spectrum():
    # Analytic, no randomness.  Requirement: within 1 dB for omega L / V <= 10.  Measured: 0.146 dB (u) and
    # 0.200 dB (w); we hold 0.25 dB so that a mistyped coefficient cannot hide inside the 1 dB allowance.
    h_u, h_w = wind.von_karman_filters(PAPER)
    v = PAPER.airspeed_mps
    for comp, (h, length) in enumerate(((h_u, PAPER.length_u_m), (h_w, PAPER.length_w_m))):
        omega = np.logspace(-3, 1, 2000) * v / length  # omega L / V in [1e-3, 10]
        model = h.noise_intensity / math.pi * np.abs(h.transfer(omega)) ** 2
        true = wind.von_karman_psd(omega, PAPER)[comp]
        err_db = np.abs(10 * np.log10(model / true))
        assert err_db.max() < 0.25
    # They carry ~96-97 % of sigma^2 (they roll off faster than omega^-5/3 above omega L / V ~ 10).
    frac = wind.Turbulence("von_karman", PAPER).stationary_std() ** 2 / np.array(
        [PAPER.sigma_u_mps, PAPER.sigma_w_mps]
    ) ** 2
    np.testing.assert_allclose(frac, [0.9687, 0.9623], atol=5e-4)


@pytest.mark.parametrize(
    "num, den, match",
    [([1.0, 1.0], [1.0, 1.0], "strictly proper"), ([1.0], [1.0, -1.0], "stable"), ([1.0], [2.0], "degree")],
)
def test_bad_filters(num, den, match):
    with pytest.raises(ValueError, match=match):
        wind.ShapingFilter(num, den)


# ----------------------------------------------------------------------------------------------------------------------
# Exact discretisation
# ----------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dt_s", [DT_S, 1e-2])
@pytest.mark.parametrize("label, h", FILTERS, ids=FILTER_IDS)
def test_van_loan_against_direct_integral(label, h, dt_s):
    phi, qd = h.discretise(dt_s)
    np.testing.assert_allclose(phi, scipy.linalg.expm(h.A * dt_s), rtol=1e-12, atol=1e-14)
    bqb = h.noise_intensity * (h.B @ h.B.T)
    qd_ref, _ = scipy.integrate.quad_vec(
        lambda s: scipy.linalg.expm(h.A * s) @ bqb @ scipy.linalg.expm(h.A * s).T, 0.0, dt_s, epsabs=0, epsrel=1e-12
    )
    # Compare in correlation form: Qd spans many decades (states ~ successive derivatives).
    d = 1.0 / np.sqrt(np.diag(qd_ref))
    np.testing.assert_allclose(d[:, None] * qd * d[None, :], d[:, None] * qd_ref * d[None, :], atol=1e-9)
    np.testing.assert_allclose(np.diag(qd), np.diag(qd_ref), rtol=1e-9)


@pytest.mark.parametrize("label, h", FILTERS, ids=FILTER_IDS)
def test_discrete_stationary_covariance_equals_continuous(label, h):
    phi, qd = h.discretise(DT_S)
    p_d = scipy.linalg.solve_discrete_lyapunov(phi, qd)
    p_c = h.stationary_covariance()
    d = 1.0 / np.sqrt(np.diag(p_c))
    np.testing.assert_allclose(d[:, None] * p_d * d[None, :], d[:, None] * p_c * d[None, :], atol=1e-8)


def test_discretise_rejects_bad_step():
    h = wind.dryden_filters(PAPER)[0]
    for dt in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError, match="dt_s"):
            h.discretise(dt)


# ----------------------------------------------------------------------------------------------------------------------
# Samplers and the fast recursion
# ----------------------------------------------------------------------------------------------------------------------


def sampler_autocov(smp: wind.GustSampler, lags: np.ndarray) -> np.ndarray:
    """Autocovariance of y_k = C x_k, x_{k+1} = Phi x_k + G xi_k, x_0 = X0 z, at the given lags."""
    m = smp.x0_factor @ smp.x0_factor.T  # state covariance (stationary by construction; checked below)
    return np.array([smp.c @ np.linalg.matrix_power(smp.phi, lag) @ m @ smp.c for lag in lags])


@pytest.mark.parametrize("label, h", FILTERS, ids=FILTER_IDS)
def test_sampler_reproduces_exact_autocovariance(label, h):
    # The sampler must give the autocovariance C Phi^tau P C^T of the exactly discretised filter; its initial
    # state distribution must be stationary.
    smp = h.sampler(DT_S)
    m = smp.x0_factor @ smp.x0_factor.T
    m_next = smp.phi @ m @ smp.phi.T + smp.g @ smp.g.T
    np.testing.assert_allclose(m_next, m, rtol=0, atol=1e-10 * np.abs(m).max())
    lags = np.array([0, 1, 2, 5, 10, 100, 1000, 5000])
    r_true = output_autocov(h, DT_S, lags.max() + 1)[lags]
    np.testing.assert_allclose(sampler_autocov(smp, lags), r_true, rtol=0, atol=1e-10 * r_true[0])


def plain_loop(smp: wind.GustSampler, x0: np.ndarray, xi: np.ndarray):
    """Reference: the recursion one step at a time (records vectorised)."""
    x = x0.copy()
    y = np.empty(xi.shape[:2])
    for k in range(xi.shape[1]):
        y[:, k] = x @ smp.c
        x = x @ smp.phi.T + xi[:, k] @ smp.g.T
    return y, x


@pytest.mark.parametrize("model", GUST_MODELS)
def test_block_recursion_matches_plain_loop(model):
    rng = np.random.default_rng(11)
    for smp in wind.Turbulence(model, PAPER).samplers(DT_S):
        for m in (1, 2, 3, 17, 100, 1001):  # squares, non-squares, m not a multiple of the block length
            x0 = rng.standard_normal((3, smp.phi.shape[0]))
            xi = rng.standard_normal((3, m, smp.g.shape[1]))
            y, x_end = turbulence._propagate(smp.phi, smp.g, smp.c, x0, xi)
            y_ref, x_ref = plain_loop(smp, x0, xi)
            scale = np.abs(y_ref).max()
            np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-12 * scale)
            np.testing.assert_allclose(x_end, x_ref, rtol=0, atol=1e-12 * np.abs(x_ref).max())


def test_generate_matches_plain_loop_across_chunks(monkeypatch):
    # Shrink the chunk so that the record spans several chunks, then rebuild it from the documented draw order
    # with the plain loop.
    monkeypatch.setattr(turbulence, "_CHUNK_SAMPLES", 200)
    n_rec, n_steps = 2, 333
    chunk = turbulence._chunk_len(n_rec)
    assert chunk < n_steps
    turb = wind.Turbulence("von_karman", PAPER)
    got = turb.generate(n_steps, DT_S, np.random.default_rng(5), n_records=n_rec)
    rng = np.random.default_rng(5)
    samplers = turb.samplers(DT_S)
    states = [rng.standard_normal((n_rec, s.phi.shape[0])) @ s.x0_factor.T for s in samplers]
    ref = np.empty((n_rec, n_steps, 2))
    for k0 in range(0, n_steps, chunk):
        m = min(chunk, n_steps - k0)
        for comp, s in enumerate(samplers):
            xi = rng.standard_normal((n_rec, m, s.g.shape[1]))
            ref[:, k0 : k0 + m, comp], states[comp] = plain_loop(s, states[comp], xi)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


# ----------------------------------------------------------------------------------------------------------------------
# Generator: statistics
# ----------------------------------------------------------------------------------------------------------------------

N_REC = 32
N_STEPS = 1 << 18  # 262 s at 1 kHz: ~270 correlation times of u_g, ~1800 of w_g
NPERSEG = 1 << 16  # 65.5 s segments: 0.0153 Hz bins, ~11 bins below the u_g corner V / (2 pi L_u) = 0.165 Hz


@pytest.fixture(scope="module", params=GUST_MODELS)
def ensemble(request):
    model = request.param
    turb = wind.Turbulence(model, PAPER)
    seed = {"von_karman": 101, "dryden": 202, "paper": 303}[model]
    gusts = turb.generate(N_STEPS, DT_S, np.random.default_rng(seed), n_records=N_REC)
    return turb, gusts


@pytest.mark.parametrize("comp", [0, 1], ids=["u_g", "w_g"])
def test_ensemble_variance(ensemble, comp):
    """Mean over records of the per-record variance, within 3 standard errors of the filter's stationary variance.

    The standard error is computed exactly from the sampled process's autocovariance (var_of_sample_variance) rather
    than from the rule of thumb sqrt(2 tau_c / T) var (they agree within a factor 1.3 here).  The empirical spread
    across records must agree with it too (chi-square with R - 1 dof, 99.9 % band): this fails if records are not
    independent or not stationary.  Confidence: 99.7 % for the mean, 99.9 % for the spread, per check.
    """
    turb, gusts = ensemble
    h = turb.filters[comp]
    target = h.stationary_variance()
    s2 = np.mean(gusts[:, :, comp] ** 2, axis=1)  # known zero mean
    var_s2 = var_of_sample_variance(output_autocov(h, DT_S, N_STEPS))
    se = math.sqrt(var_s2 / N_REC)
    assert abs(s2.mean() - target) < 3 * se, (s2.mean(), target, se)
    ratio = np.var(s2, ddof=1) / var_s2
    lo, hi = scipy.stats.chi2.ppf([0.0005, 0.9995], N_REC - 1) / (N_REC - 1)
    assert lo < ratio < hi, ratio


@pytest.mark.parametrize("comp", [0, 1], ids=["u_g", "w_g"])
def test_welch_spectrum(ensemble, comp):
    """Welch spectrum averaged over records against 2 S0 |H(j 2 pi f)|^2 = 2 pi |H|^2, per Hz, one-sided.

    Bins from the first non-zero frequency up to f_hi = 20 V / (2 pi L) (the DC bin is real-valued, with half the
    degrees of freedom, and is excluded).  Hann windows with 50 % overlap: dof nu = 2 K / (1 + 2 rho^2) for K
    segments (Welch 1967), rho the overlap correlation of the window.  Known biases are far below the band
    (+-13 %): window smoothing at the u_g corner ~ (df/fc)^2/3 = 0.3 %, aliasing at f_hi < 0.1 %.
    Checks: >= 90 % of bins inside the two-sided 95 % chi-square band (a correct generator puts ~95 % there; with
    ~200-1500 bins the 90 % threshold is > 5 binomial standard deviations away), and the mean ratio over bins within
    3 standard errors of 1 (each bin's ratio has sd sqrt(2/nu); Hann bins are correlated, which about doubles the
    variance of the mean: factor sqrt(2)).  Detects a factor of 2 or pi at once, and a 3 % scale error.
    """
    turb, gusts = ensemble
    length = PAPER.length_u_m if comp == 0 else PAPER.length_w_m
    f, pxx = scipy.signal.welch(
        gusts[:, :, comp], fs=FS_HZ, window="hann", nperseg=NPERSEG, noverlap=NPERSEG // 2, detrend=False, axis=-1
    )
    pxx = pxx.mean(axis=0)
    k_seg = N_REC * ((N_STEPS - NPERSEG) // (NPERSEG // 2) + 1)
    w = scipy.signal.get_window("hann", NPERSEG)
    rho = np.sum(w[: NPERSEG // 2] * w[NPERSEG // 2 :]) / np.sum(w**2)
    nu = 2 * k_seg / (1 + 2 * rho**2)
    f_hi = 20 * PAPER.airspeed_mps / (2 * math.pi * length)
    sel = (f > 0) & (f <= f_hi)
    ratio = pxx[sel] / turb.psd_per_hz(f[sel])[comp]
    lo, hi = scipy.stats.chi2.ppf([0.025, 0.975], nu) / nu
    inside = np.mean((ratio > lo) & (ratio < hi))
    assert sel.sum() > 150
    assert inside >= 0.90, (inside, lo, hi)
    se_mean = math.sqrt(2 / nu) * math.sqrt(2 / sel.sum())
    assert abs(ratio.mean() - 1) < 3 * se_mean, (ratio.mean(), se_mean)


@pytest.mark.parametrize("model", GUST_MODELS)
def test_stationary_from_t0(model):
    """Variance across 4000 records at t = 0 and at t = 0.2 s equals the stationary variance (record starts in the
    stationary distribution, no transient).  SE of a variance from R independent normals is sqrt(2/R) var: 2.2 %;
    4 SE, confidence 99.99 % per check."""
    turb = wind.Turbulence(model, PAPER)
    n_rec = 4000
    g = turb.generate(201, DT_S, np.random.default_rng(7), n_records=n_rec)
    target = turb.stationary_std() ** 2
    for k in (0, 200):
        v = np.mean(g[:, k, :] ** 2, axis=0)
        assert np.all(np.abs(v / target - 1) < 4 * math.sqrt(2 / n_rec)), (k, v / target)


def test_components_are_independent():
    """u_g and w_g are driven by separate noises: sample correlation over 8 records x 262 s is ~0.
    Its sd is about sqrt(sum_tau rho_u rho_w / N) < 0.01 here; 0.05 is > 5 sd."""
    g = wind.Turbulence("von_karman", PAPER).generate(N_STEPS, DT_S, np.random.default_rng(3), n_records=8)
    corr = np.mean(g[..., 0] * g[..., 1]) / np.sqrt(np.mean(g[..., 0] ** 2) * np.mean(g[..., 1] ** 2))
    assert abs(corr) < 0.05


# ----------------------------------------------------------------------------------------------------------------------
# Generator: determinism, shapes, arguments
# ----------------------------------------------------------------------------------------------------------------------


def test_same_seed_bit_identical_different_seeds_differ():
    turb = wind.Turbulence("von_karman", PAPER)
    a = turb.generate(5000, DT_S, np.random.default_rng(42))
    b = turb.generate(5000, DT_S, np.random.default_rng(42))
    c = turb.generate(5000, DT_S, np.random.default_rng(43))
    assert np.array_equal(a, b)
    assert not np.any(a == c)
    ab = turb.generate(5000, DT_S, np.random.default_rng(42), n_records=3)
    assert np.array_equal(ab, turb.generate(5000, DT_S, np.random.default_rng(42), n_records=3))
    assert not np.array_equal(ab[0], ab[1])


def test_shapes_and_none_model():
    turb = wind.Turbulence("dryden", PAPER)
    assert turb.generate(10, DT_S, np.random.default_rng(0)).shape == (10, 2)
    assert turb.generate(10, DT_S, np.random.default_rng(0), n_records=4).shape == (4, 10, 2)
    assert turb.generate(0, DT_S, np.random.default_rng(0)).shape == (0, 2)
    none = wind.Turbulence("none", PAPER)
    assert np.array_equal(none.generate(10, DT_S, np.random.default_rng(0), n_records=2), np.zeros((2, 10, 2)))
    assert np.array_equal(none.stationary_std(), np.zeros(2))
    assert np.array_equal(wind.Turbulence("none").generate(3, DT_S, np.random.default_rng(0)), np.zeros((3, 2)))


def test_generate_rejects_bad_arguments():
    turb = wind.Turbulence("von_karman", PAPER)
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError, match="Generator"):
        turb.generate(10, DT_S, 0)
    with pytest.raises(ValueError, match="n_steps"):
        turb.generate(-1, DT_S, rng)
    with pytest.raises(ValueError, match="dt_s"):
        turb.generate(10, 0.0, rng)
    with pytest.raises(ValueError, match="n_records"):
        turb.generate(10, DT_S, rng, n_records=0)
    with pytest.raises(ValueError, match="model"):
        wind.Turbulence("kolmogorov", PAPER)
    with pytest.raises(ValueError, match="params"):
        wind.Turbulence("von_karman")


# ----------------------------------------------------------------------------------------------------------------------
# The gust models of the registry
# ----------------------------------------------------------------------------------------------------------------------

HURRICANE = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml").wind


def test_built_in_gust_models_are_registered_in_order():
    assert registry.GUST_MODELS.names()[:4] == ("von_karman", "dryden", "paper", "none")


@pytest.mark.parametrize("name", registry.GUST_MODELS.names())
def test_every_registered_gust_model_builds_from_a_config(name):
    model = registry.GUST_MODELS[name](WindConfig(model=name, altitude_m=10.0, w20_mps=70.0))
    one = model.generate(500, DT_S, np.random.default_rng(0))
    batch = model.generate(500, DT_S, np.random.default_rng(0), n_records=3)
    assert one.shape == (500, 2) and batch.shape == (3, 500, 2)
    assert np.isfinite(one).all() and np.isfinite(batch).all()
    std = np.asarray(model.stationary_std())
    assert std.shape == (2,) and np.isfinite(std).all()
    if name == "none":
        assert not one.any() and not std.any()
    else:  # hurricane gusts: sigma_w = 7 m/s, so a 0.5 s record cannot be flat
        assert np.all(std > 1.0) and np.all(one.std(axis=0) > 0.0)


@pytest.mark.parametrize("name", ["von_karman", "dryden", "paper"])
def test_registered_gust_model_is_the_shaping_filters_used_directly(name):
    # The registry adds no arithmetic: the configured model is Turbulence on the MIL-F-8785C parameters, bit for bit.
    cfg = dataclasses.replace(HURRICANE, model=name, paper_zeta=0.6)
    direct = wind.Turbulence(name, wind.low_altitude_params(10.0, 70.0), paper_zeta=0.6)
    for seed in (0, 3):
        assert np.array_equal(wind.gust_model(cfg).generate(5000, DT_S, np.random.default_rng(seed)),
                              direct.generate(5000, DT_S, np.random.default_rng(seed)))
    np.testing.assert_array_equal(wind.gust_model(cfg).stationary_std(), direct.stationary_std())


def test_turbulence_params_from_direct_values():
    cfg = WindConfig(model="dryden", w20_mps=12.0, sigma_u_mps=2.0, sigma_w_mps=1.0, length_u_m=50.0,
                     length_w_m=20.0)
    assert wind.turbulence_params(cfg) == wind.TurbulenceParams(2.0, 1.0, 50.0, 20.0, 12.0)  # V defaults to W20
    assert wind.turbulence_params(HURRICANE) == PAPER


@pytest.mark.parametrize("changes, key", [
    ({"airspeed_mps": 0.0}, "airspeed_mps"),
    ({"w20_mps": -1.0}, "w20_mps"),
    ({"altitude_m": 400.0}, "altitude_m"),
    ({"sigma_u_mps": 1.0, "sigma_w_mps": 1.0, "length_u_m": 10.0, "length_w_m": -5.0}, "length_w_m"),
    ({"model": "paper", "paper_zeta": 0.0}, "paper_zeta"),
])
def test_check_config_names_the_key_at_fault(changes, key):
    # The check reads attributes only; a namespace skips WindConfig's own validation, which calls the same check.
    cfg = types.SimpleNamespace(**{**dataclasses.asdict(HURRICANE), **changes})
    with pytest.raises(wind.WindParameterError) as err:
        wind.check_config(cfg)
    assert err.value.key == key and err.value.value == changes[key]
    assert key in str(err.value)


def test_check_config_accepts_calm_air_with_no_turbulence_parameters():
    wind.check_config(WindConfig(model="none", w20_mps=0.0))  # V would be 0: fine, nothing uses it
