"""Gust generation: shaping filters driven by white noise, discretised exactly, sampled from stationarity.

Each gust component is the output of a continuous shaping filter ``H(s)`` (:class:`ShapingFilter`) driven by white
noise: the rational Von Karman filters (:func:`von_karman_filters`), Dryden (:func:`dryden_filters`) or the
paper's second-order form with a corrected gain (:func:`paper_filters`). :class:`Turbulence` pairs a longitudinal
filter (u_g, along +p_n) with a vertical one (w_g, positive **down**, like the body velocity w), discretises them
exactly at the simulation step (Van Loan), starts them from their stationary (Lyapunov) covariance and generates
records, one or a batch at a time, with the recursion ``x_{k+1} = Phi x_k + chol(Qd) xi_k``, ``y_k = C x_k``.

The generator that pairs them and the gust models of the registry are :mod:`quadsim.wind.turbulence`.

Noise and spectrum conventions (used everywhere in this module)
-----------------------------------------------------------------
The driving noise n(t) is white with *two-sided intensity* S0: ``E[n(t) n(t + tau)] = S0 delta(tau)``.
In state-space form ``dx = A x dt + B dW`` with ``E[dW^2] = S0 dt`` and ``y = C x``, so that

* the stationary state covariance P solves ``A P + P A^T + B S0 B^T = 0``;
* the output variance is ``C P C^T = S0 / pi * integral_0^inf |H(j omega)|^2 d omega`` (Parseval);
* the output's one-sided spectrum is ``S0 / pi * |H(j omega)|^2`` per rad/s, i.e. ``2 S0 |H(j 2 pi f)|^2`` per Hz.

With ``S0 = pi`` (the default, :data:`S0_PI`) ``|H(j omega)|^2`` *is* the one-sided spectrum per rad/s, which is how the
MIL-F-8785C filters are written: ``|H_u|^2 ~ Phi_u(omega)`` with ``sigma^2 = integral_0^inf Phi d omega``
(:mod:`quadsim.wind.mil8785c`).

The exact discretisation and the stationary covariance are :mod:`estimators.wind.shaping`'s, the one copy the wind
filters' gust states use too.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
import scipy.linalg

from estimators.wind.shaping import stationary_covariance, van_loan
from quadsim.wind.mil8785c import TurbulenceParams

__all__ = [
    "GustSampler",
    "S0_PI",
    "ShapingFilter",
    "dryden_filters",
    "paper_default_wn_radps",
    "paper_filters",
    "von_karman_filters",
]

#: Two-sided white-noise intensity that makes ``|H|^2`` the one-sided spectrum per rad/s (see module docstring).
S0_PI = math.pi


# ----------------------------------------------------------------------------------------------------------------------
# Shaping filter
# ----------------------------------------------------------------------------------------------------------------------


class ShapingFilter:
    """A strictly proper, stable SISO filter ``H(s) = num(s) / den(s)`` driven by white noise of intensity S0.

    State space: ``dx = A x dt + B dW`` (``E[dW^2] = S0 dt``), ``y = C x``.  Built in controllable canonical form
    from the polynomials and then diagonally rescaled (``scipy.linalg.matrix_balance``, no permutation) so that the
    states have comparable magnitude; the transfer function is unchanged by the similarity.

    Parameters
    ----------
    num, den : sequence of float
        Polynomial coefficients in s, highest power first (the ``numpy.polyval`` / ``scipy.signal`` order).
        ``len(num) < len(den)`` (strictly proper, so the variance is finite).  All roots of ``den`` must lie in the
        open left half-plane (stable, so a stationary covariance exists).
    noise_intensity : float
        S0, the two-sided intensity of the driving noise.  Default ``pi`` (module docstring).

    Attributes
    ----------
    A : (n, n) ndarray, B : (n, 1) ndarray, C : (1, n) ndarray
    num, den : (m,) ndarray, (n + 1,) ndarray
        The polynomials with ``den`` normalised to be monic.
    noise_intensity : float
    """

    def __init__(self, num: Sequence[float], den: Sequence[float], *, noise_intensity: float = S0_PI) -> None:
        num_a = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
        den_a = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
        if den_a.size < 2:
            raise ValueError(f"den must have degree >= 1, got {list(den)!r}")
        if num_a.size == 0:
            num_a = np.zeros(1)
        if num_a.size >= den_a.size:
            raise ValueError(
                f"the filter must be strictly proper (deg num < deg den) for a finite variance, got "
                f"num={list(num)!r}, den={list(den)!r}"
            )
        if not (math.isfinite(noise_intensity) and noise_intensity > 0.0):
            raise ValueError(f"noise_intensity must be > 0, got {noise_intensity!r}")
        poles = np.roots(den_a)
        if np.any(poles.real >= 0.0):
            raise ValueError(f"den must be stable (all roots with negative real part), roots are {poles!r}")
        num_a = num_a / den_a[0]
        den_a = den_a / den_a[0]
        n = den_a.size - 1
        # Controllable canonical form: x1^(n-1) ... chain, y = sum_k b_k x_k (see e.g. scipy.signal.tf2ss).
        a = np.zeros((n, n))
        a[0, :] = -den_a[1:]
        a[1:, :-1] = np.eye(n - 1)
        b = np.zeros((n, 1))
        b[0, 0] = 1.0
        c = np.zeros((1, n))
        c[0, n - num_a.size :] = num_a
        # Diagonal similarity T = diag(scale): A' = T^-1 A T, B' = T^-1 B, C' = C T (keeps H(s)).
        _, (scale, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
        self.A = a * scale[None, :] / scale[:, None]
        self.B = b / scale[:, None]
        self.C = c * scale[None, :]
        self.num = num_a
        self.den = den_a
        self.noise_intensity = float(noise_intensity)

    @property
    def order(self) -> int:
        """Number of states n."""
        return self.A.shape[0]

    def transfer(self, omega_radps: np.ndarray) -> np.ndarray:
        """``H(j omega)``, complex, same shape as ``omega_radps`` (rad/s); evaluated from the polynomials."""
        s = 1j * np.asarray(omega_radps, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def stationary_covariance(self) -> np.ndarray:
        """P, (n, n): the solution of ``A P + P A^T + B S0 B^T = 0``."""
        return stationary_covariance(self.A, self.noise_intensity * (self.B @ self.B.T))

    def stationary_variance(self) -> float:
        """``C P C^T``, the output's stationary variance, (m/s)^2 for a gust filter."""
        return float((self.C @ self.stationary_covariance() @ self.C.T)[0, 0])

    def discretise(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order discretisation of the stochastic system at step ``dt_s`` (Van Loan 1978,
        ``estimators.wind.shaping.van_loan`` with ``Qc = B S0 B^T``), so that
        ``x_{k+1} = Phi x_k + w_k`` with ``w_k ~ N(0, Qd)``, ``Qd = integral_0^dt e^{A s} B S0 B^T e^{A^T s} ds``.

        Returns
        -------
        Phi : (n, n) ndarray
        Qd : (n, n) ndarray, symmetric
        """
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        return van_loan(self.A, self.noise_intensity * (self.B @ self.B.T), dt_s)

    def sampler(self, dt_s: float) -> "GustSampler":
        """A sampler of the output at step ``dt_s`` that is exact in distribution (no Euler error).

        The Van Loan recursion ``x_{k+1} = Phi x_k + chol(Qd) xi_k``, ``y_k = C x_k``, started from the stationary
        distribution ``x_0 ~ N(0, P)``: n random numbers per sample.
        """
        phi, qd = self.discretise(dt_s)
        x0_factor = _noise_factor(self.stationary_covariance())
        return GustSampler(phi, _noise_factor(qd), self.C[0].copy(), x0_factor)

    def __repr__(self) -> str:
        return f"ShapingFilter(num={self.num.tolist()!r}, den={self.den.tolist()!r}, S0={self.noise_intensity!r})"


def von_karman_filters(params: TurbulenceParams) -> tuple[ShapingFilter, ShapingFilter]:
    """MIL-F-8785C rational Von Karman filters (MATLAB "Von Karman Wind Turbulence Model (Continuous)"), S0 = pi.

    ::

        H_u(s) = sigma_u sqrt(2 L_u / (pi V)) (1 + 0.25 T s) / (1 + 1.357 T s + 0.1987 T^2 s^2),      T = L_u / V
        H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + 2.7478 T s + 0.3398 T^2 s^2)
                 / (1 + 2.9958 T s + 1.9754 T^2 s^2 + 0.1539 T^3 s^3),                                    T = L_w / V

    ``|H|^2`` follows the true spectrum :func:`von_karman_psd` within about 0.2 dB for omega L / V <= 10; the
    filters carry about 96.9 % (u) and 96.2 % (w) of sigma^2 (they roll off faster than omega^-5/3 above).

    Returns
    -------
    (H_u, H_w)
    """
    v = params.airspeed_mps
    t_u = params.length_u_m / v
    k_u = params.sigma_u_mps * math.sqrt(2.0 * params.length_u_m / (math.pi * v))
    h_u = ShapingFilter([k_u * 0.25 * t_u, k_u], [0.1987 * t_u**2, 1.357 * t_u, 1.0])
    t_w = params.length_w_m / v
    k_w = params.sigma_w_mps * math.sqrt(params.length_w_m / (math.pi * v))
    h_w = ShapingFilter(
        [k_w * 0.3398 * t_w**2, k_w * 2.7478 * t_w, k_w],
        [0.1539 * t_w**3, 1.9754 * t_w**2, 2.9958 * t_w, 1.0],
    )
    return h_u, h_w


def dryden_filters(params: TurbulenceParams) -> tuple[ShapingFilter, ShapingFilter]:
    """MIL-F-8785C Dryden filters with the same parameters, S0 = pi (for cross-checks against other tools).

    ::

        H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + T s),                           T = L_u / V
        H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) T s) / (1 + T s)^2,          T = L_w / V

    Both have stationary variance exactly sigma^2.
    """
    v = params.airspeed_mps
    t_u = params.length_u_m / v
    k_u = params.sigma_u_mps * math.sqrt(2.0 * params.length_u_m / (math.pi * v))
    h_u = ShapingFilter([k_u], [t_u, 1.0])
    t_w = params.length_w_m / v
    k_w = params.sigma_w_mps * math.sqrt(params.length_w_m / (math.pi * v))
    h_w = ShapingFilter([k_w * math.sqrt(3.0) * t_w, k_w], [t_w**2, 2.0 * t_w, 1.0])
    return h_u, h_w


def paper_default_wn_radps(params: TurbulenceParams, zeta: float) -> tuple[float, float]:
    """Natural frequencies that give the paper's second-order form the Von Karman low-frequency level.

    The paper does not state zeta or omega_n.  With the gain ``K = 2 sigma sqrt(zeta wn^3 / S0)`` the variance is
    sigma^2 whatever the choice, so one more condition fixes wn.  We match the spectrum at omega = 0, which is the
    same as matching the integral time scale (``integral_0^inf rho(tau) d tau = pi Phi(0) / (2 sigma^2)``): the
    quantity that sets how far a hovering vehicle is pushed by the slow part of the gusts.

    ``(S0/pi)|H(0)|^2 = 4 sigma^2 zeta / (pi wn)`` equated to ``Phi_u(0) = sigma_u^2 2 L_u / (pi V)`` and
    ``Phi_w(0) = sigma_w^2 L_w / (pi V)`` gives::

        wn_u = 2 zeta V / L_u,     wn_w = 4 zeta V / L_w

    Returns
    -------
    (wn_u, wn_w) : rad/s
    """
    v = params.airspeed_mps
    return 2.0 * zeta * v / params.length_u_m, 4.0 * zeta * v / params.length_w_m


def _valid_zeta(zeta: float) -> bool:
    return math.isfinite(zeta) and zeta > 0.0


def paper_filters(
    params: TurbulenceParams,
    *,
    zeta: float = 1.0 / math.sqrt(2.0),
    wn_radps: tuple[float, float] | None = None,
) -> tuple[ShapingFilter, ShapingFilter]:
    """The paper's second-order form with the corrected gain, S0 = pi.

    ``ug'' + 2 zeta wn ug' + wn^2 ug = K n``, ``H(s) = K / (s^2 + 2 zeta wn s + wn^2)``, with
    ``K = 2 sigma sqrt(zeta wn^3 / S0)`` (the paper's right-hand side ``wn^2 sigma^2 n`` has the wrong units).
    The stationary variance is ``S0 K^2 / (4 zeta wn^3) = sigma^2`` exactly.

    Parameters
    ----------
    zeta : float
        Damping ratio, > 0.  Default 1/sqrt(2): the flattest |H| without a resonant peak (turbulence spectra are
        monotone, so zeta < 1/sqrt(2) would add a spurious peak).
    wn_radps : (wn_u, wn_w), rad/s, optional
        Natural frequencies.  Default :func:`paper_default_wn_radps` (match the Von Karman level at omega = 0);
        for the paper's case (V = 70 m/s) that is 1.47 rad/s (u) and 19.8 rad/s (w).
    """
    if not _valid_zeta(zeta):
        raise ValueError(f"zeta must be > 0, got {zeta!r}")
    if wn_radps is None:
        wn_radps = paper_default_wn_radps(params, zeta)
    if len(wn_radps) != 2 or not all(math.isfinite(w) and w > 0.0 for w in wn_radps):
        raise ValueError(f"wn_radps must be two numbers > 0 (wn_u, wn_w), got {wn_radps!r}")
    filters = []
    for sigma, wn in ((params.sigma_u_mps, wn_radps[0]), (params.sigma_w_mps, wn_radps[1])):
        gain = 2.0 * sigma * math.sqrt(zeta * wn**3 / S0_PI)
        filters.append(ShapingFilter([gain], [1.0, 2.0 * zeta * wn, wn**2], noise_intensity=S0_PI))
    return filters[0], filters[1]



def _noise_factor(qd: np.ndarray) -> np.ndarray:
    """G with G G^T = Qd: Cholesky, or a symmetric square root if Qd is numerically semi-definite."""
    try:
        return np.linalg.cholesky(qd)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(qd)
        return v * np.sqrt(np.clip(w, 0.0, None))[None, :]


class GustSampler(NamedTuple):
    """One gust component discretised at one step, as ``x_{k+1} = Phi x_k + G xi_k``, ``y_k = C x_k``.

    ``xi_k`` is standard normal (p components) and the initial state is ``x_0 = X0 z`` with z standard normal
    (n components).  Built by :meth:`ShapingFilter.sampler`.

    Attributes
    ----------
    phi : (n, n) ndarray
    g : (n, p) ndarray
    c : (n,) ndarray
    x0_factor : (n, n) ndarray
    """

    phi: np.ndarray
    g: np.ndarray
    c: np.ndarray
    x0_factor: np.ndarray

