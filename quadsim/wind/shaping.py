"""Gust generation: shaping filters driven by white noise, discretised exactly, sampled from stationarity.

Each gust component is the output of a continuous shaping filter ``H(s)`` (:class:`ShapingFilter`) driven by white
noise: the rational Von Karman filters (:func:`von_karman_filters`), Dryden (:func:`dryden_filters`) or the
paper's second-order form with a corrected gain (:func:`paper_filters`). :class:`Turbulence` pairs a longitudinal
filter (u_g, along +p_n) with a vertical one (w_g, positive **down**, like the body velocity w), discretises them
exactly at the simulation step (Van Loan), starts them from their stationary (Lyapunov) covariance and generates
records, one or a batch at a time, with the recursion ``x_{k+1} = Phi x_k + chol(Qd) xi_k``, ``y_k = C x_k``.

The gust models of the registry :data:`quadsim.registry.GUST_MODELS` (``von_karman``, ``dryden``, ``paper``,
``none``) are registered below, each a function from a scenario's wind configuration to a :class:`GustModel`;
:func:`gust_model` builds the configured one.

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
from typing import TYPE_CHECKING, NamedTuple, Protocol, Sequence

import numpy as np
import scipy.linalg

from estimators.wind.shaping import stationary_covariance, van_loan
from quadsim.registry import GUST_MODELS
from quadsim.wind.mil8785c import TurbulenceParams, WindParameterError, turbulence_params

if TYPE_CHECKING:
    from quadsim.config import WindConfig

__all__ = [
    "GustModel",
    "GustSampler",
    "S0_PI",
    "ShapingFilter",
    "Turbulence",
    "check_config",
    "dryden_filters",
    "gust_model",
    "paper_default_wn_radps",
    "paper_filters",
    "von_karman_filters",
]

#: Two-sided white-noise intensity that makes ``|H|^2`` the one-sided spectrum per rad/s (see module docstring).
S0_PI = math.pi

class GustModel(Protocol):
    """What the simulation asks of a gust model (what a :data:`~quadsim.registry.GUST_MODELS` entry returns)."""

    def generate(self, n_steps: int, dt_s: float, rng: np.random.Generator, *,
                 n_records: int | None = None) -> np.ndarray:
        """Gusts ``[u_g, w_g]`` (m/s, u_g along +p_n, w_g positive down) at t = 0, dt, ...: ``(n_steps, 2)``, or
        ``(n_records, n_steps, 2)`` when ``n_records`` is given; ``rng`` is the only source of randomness."""
        ...

    def stationary_std(self) -> np.ndarray:
        """(2,) standard deviations of ``[u_g, w_g]``, m/s (what the filters' default Q is sized to)."""
        ...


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


# ----------------------------------------------------------------------------------------------------------------------
# Exact samplers of a filter's output, and the fast recursion x_{k+1} = Phi x_k + G xi_k, y_k = C x_k + D xi_k
# ----------------------------------------------------------------------------------------------------------------------

# Samples (records x steps) per chunk of noise drawn and propagated at once: bounds memory to a few tens of MB.
_CHUNK_SAMPLES = 1 << 20


def _noise_factor(qd: np.ndarray) -> np.ndarray:
    """G with G G^T = Qd: Cholesky, or a symmetric square root if Qd is numerically semi-definite."""
    try:
        return np.linalg.cholesky(qd)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(qd)
        return v * np.sqrt(np.clip(w, 0.0, None))[None, :]


def _block_len(n_steps: int) -> int:
    """Block length b ~ sqrt(n): the propagation costs ~ b + n / b Python-level iterations."""
    return max(1, int(math.isqrt(max(n_steps, 1))))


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


def _chunk_len(n_records: int) -> int:
    """Steps per record in one chunk: b * b with b = isqrt(budget / R), so blocks of b steps need no padding."""
    return max(1, math.isqrt(max(1, _CHUNK_SAMPLES // n_records))) ** 2


def _propagate(
    phi: np.ndarray, g: np.ndarray, c: np.ndarray, x0: np.ndarray, xi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Outputs of ``x_{k+1} = Phi x_k + G xi_k``, ``y_k = C x_k`` for k = 0 .. m-1, vectorised over records.

    The same result (up to rounding) as the plain loop, computed as a two-level block scan so that the Python-level
    iterations are ~2 sqrt(m) instead of m:

    1. split time into nb blocks of length b; run the recursion from a zero state inside every block at once
       (b iterations over arrays of n x (R nb) states), keeping ``C f_j`` and the end state ``f_b``;
    2. chain the block start states ``s_{i+1} = Phi^b s_i + f_b^(i)`` (nb iterations over n x R states);
    3. add the free response: ``y[i b + j] = C Phi^j s_i + C f_j^(i)`` (vectorised).

    Parameters
    ----------
    phi : (n, n) ndarray; g : (n, p) ndarray; c : (n,) ndarray
    x0 : (R, n) ndarray
        State at k = 0.
    xi : (R, m, p) ndarray
        Standard normal noise; ``xi[:, k]`` drives the step from k to k + 1.

    Returns
    -------
    y : (R, m) ndarray
    x_end : (R, n) ndarray
        The state at k = m (so that a following chunk can continue the record).
    """
    n_rec, m, p = xi.shape
    n = phi.shape[0]
    b = _block_len(m)
    nb = -(-m // b)
    m_pad = nb * b
    k_all = n_rec * nb
    xi_pad = xi
    if m_pad != m:
        xi_pad = np.concatenate([xi, np.zeros((n_rec, m_pad - m, p))], axis=1)
    # Layout (b, p, R * nb): step j of every block is one contiguous slab.
    xi_t = np.ascontiguousarray(xi_pad.reshape(n_rec, nb, b, p).transpose(2, 3, 0, 1)).reshape(b, p, k_all)
    # Step 1: zero-state responses inside all blocks at once.  States are columns,
    # f : (n, R * nb), column r * nb + i is block i of record r.
    # Preallocated buffers (f and f_next swap) keep the loop free of large temporaries.
    f = np.zeros((n, k_all))
    f_next = np.empty((n, k_all))
    tmp = np.empty((n, k_all))
    yf = np.empty((b, k_all))
    for j in range(b):
        np.matmul(c, f, out=yf[j])
        np.matmul(phi, f, out=f_next)
        if p == 1:  # an outer product through matmul is slow: broadcast instead
            np.multiply(g, xi_t[j], out=tmp)
        else:
            np.matmul(g, xi_t[j], out=tmp)
        f_next += tmp
        f, f_next = f_next, f
    f_end = f.reshape(n, n_rec, nb)
    # Step 2: block start states, s : (n, R), stored as starts : (n, R, nb) in the same column order as f.
    phi_b = np.linalg.matrix_power(phi, b)
    starts = np.empty((n, n_rec, nb))
    s = np.array(x0, dtype=float).T.copy()
    for i in range(nb):
        starts[:, :, i] = s
        s = phi_b @ s
        s += f_end[:, :, i]
    # Step 3: add the free response C Phi^j s_i.
    c_pow = np.empty((b, n))
    row = np.array(c, dtype=float)
    for j in range(b):
        c_pow[j] = row
        row = row @ phi
    yf += c_pow @ starts.reshape(n, k_all)
    y = yf.reshape(b, n_rec, nb).transpose(1, 2, 0).reshape(n_rec, m_pad)[:, :m]
    if m_pad == m:
        return np.ascontiguousarray(y), s.T.copy()
    # The padded steps used zero noise: run the true state at k = m from the last block start.
    i_last = nb - 1
    s = starts[:, :, i_last]
    for k in range(i_last * b, m):
        s = phi @ s + g @ xi[:, k].T
    return np.ascontiguousarray(y), s.T.copy()


# ----------------------------------------------------------------------------------------------------------------------
# Turbulence generator
# ----------------------------------------------------------------------------------------------------------------------


#: The filter pairs :class:`Turbulence` builds, by model name, from (params, paper_zeta, paper_wn_radps); "none"
#: builds none (zero wind).
_FILTER_PAIRS = {
    "von_karman": lambda params, zeta, wn_radps: von_karman_filters(params),
    "dryden": lambda params, zeta, wn_radps: dryden_filters(params),
    "paper": lambda params, zeta, wn_radps: paper_filters(params, zeta=zeta, wn_radps=wn_radps),
    "none": lambda params, zeta, wn_radps: None,
}


class Turbulence:
    """A pair of gust shaping filters, u_g (along +p_n) and w_g (vertical, positive **down**), and a generator.

    Parameters
    ----------
    model : {"von_karman", "dryden", "paper", "none"}
        ``von_karman`` (default): MIL-F-8785C rational Von Karman filters (:func:`von_karman_filters`);
        ``dryden``: :func:`dryden_filters`; ``paper``: the paper's corrected second-order form
        (:func:`paper_filters`); ``none``: zero wind.
    params : TurbulenceParams
    paper_zeta, paper_wn_radps
        Options of the ``paper`` model (see :func:`paper_filters`); ignored by the other models.

    Attributes
    ----------
    model : str
    params : TurbulenceParams
    filters : tuple[ShapingFilter, ShapingFilter] or None
        ``(H_u, H_w)``; None for ``model="none"``.
    """

    def __init__(
        self,
        model: str = "von_karman",
        params: TurbulenceParams | None = None,
        *,
        paper_zeta: float = 1.0 / math.sqrt(2.0),
        paper_wn_radps: tuple[float, float] | None = None,
    ) -> None:
        if model not in _FILTER_PAIRS:
            raise ValueError(f"model must be one of {tuple(_FILTER_PAIRS)}, got {model!r}")
        if params is None:
            if model != "none":
                raise ValueError(f"model {model!r} needs params (TurbulenceParams)")
        elif not isinstance(params, TurbulenceParams):
            raise TypeError(f"params must be a TurbulenceParams, got {type(params).__name__}")
        self.model = model
        self.params = params
        self.filters = _FILTER_PAIRS[model](params, paper_zeta, paper_wn_radps)
        self._samplers: dict[float, tuple[GustSampler, ...]] = {}

    def stationary_std(self) -> np.ndarray:
        """(2,) ndarray, m/s: the stationary standard deviations of ``[u_g, w_g]`` of the filters themselves."""
        if self.filters is None:
            return np.zeros(2)
        return np.sqrt([f.stationary_variance() for f in self.filters])

    def psd_per_hz(self, f_hz: np.ndarray) -> np.ndarray:
        """(2, ...) ndarray, (m/s)^2/Hz: the filters' one-sided spectra ``2 S0 |H(j 2 pi f)|^2`` of ``[u_g, w_g]``."""
        f_hz = np.asarray(f_hz, dtype=float)
        if self.filters is None:
            return np.zeros((2,) + f_hz.shape)
        return np.stack([2.0 * h.noise_intensity * np.abs(h.transfer(2.0 * math.pi * f_hz)) ** 2 for h in self.filters])

    def samplers(self, dt_s: float) -> tuple[GustSampler, ...]:
        """``(u_g, w_g)`` samplers at step ``dt_s`` (:meth:`ShapingFilter.sampler`), cached; empty for "none"."""
        key = float(dt_s)
        if key not in self._samplers:
            self._samplers[key] = tuple(h.sampler(key) for h in self.filters or ())
        return self._samplers[key]

    def generate(
        self,
        n_steps: int,
        dt_s: float,
        rng: np.random.Generator,
        *,
        n_records: int | None = None,
    ) -> np.ndarray:
        """Stationary gust record(s) ``[u_g, w_g]`` sampled every ``dt_s``.

        Exact discretisation of each filter at ``dt_s`` (:meth:`ShapingFilter.discretise`, Van Loan), started from
        the stationary distribution so that the record is stationary from t = 0; each sample path is the recursion
        ``x_{k+1} = Phi x_k + chol(Qd) xi_k``, ``y_k = C x_k`` (:meth:`ShapingFilter.sampler`).  u_g and w_g are
        independent.

        Parameters
        ----------
        n_steps : int
            Number of samples, at t = 0, dt, ..., (n_steps - 1) dt.
        dt_s : float, s
            Sample interval (the physics step, 1 ms in the paper's setup).
        rng : numpy.random.Generator
            The only source of randomness.  The same generator state and arguments give a bit-identical result.
            Draw order: the initial-state normals for u, (R, n_u), and for w, (R, n_w); then, per chunk of m steps,
            the u noise (R, m, p_u) and the w noise (R, m, p_w).  The chunk length m depends on n_steps and
            n_records only, so record r of a batch differs from a single record drawn from the same seed.
        n_records : int, optional
            Number of independent records generated together (vectorised: cheaper per sample than one record).

        Returns
        -------
        ndarray, m/s
            ``(n_steps, 2)``, or ``(n_records, n_steps, 2)`` when ``n_records`` is given; ``[..., 0]`` is u_g
            (along +p_n), ``[..., 1]`` is w_g (positive down).
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"n_steps must be an integer >= 0, got {n_steps!r}")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        if n_records is not None and (
            isinstance(n_records, bool) or not isinstance(n_records, (int, np.integer)) or n_records < 1
        ):
            raise ValueError(f"n_records must be an integer >= 1, got {n_records!r}")
        n_rec = 1 if n_records is None else int(n_records)
        n_steps = int(n_steps)
        out = np.zeros((n_rec, n_steps, 2))
        if self.filters is not None and n_steps > 0:
            samplers = self.samplers(dt_s)
            states = [rng.standard_normal((n_rec, smp.phi.shape[0])) @ smp.x0_factor.T for smp in samplers]
            chunk = _chunk_len(n_rec)
            for k0 in range(0, n_steps, chunk):
                m = min(chunk, n_steps - k0)
                for comp, smp in enumerate(samplers):
                    xi = rng.standard_normal((n_rec, m, smp.g.shape[1]))
                    y, states[comp] = _propagate(smp.phi, smp.g, smp.c, states[comp], xi)
                    out[:, k0 : k0 + m, comp] = y
        return out[0] if n_records is None else out

    def __repr__(self) -> str:
        return f"Turbulence(model={self.model!r}, params={self.params!r})"


# ----------------------------------------------------------------------------------------------------------------------
# The gust models of the registry: wind configuration -> gust model
# ----------------------------------------------------------------------------------------------------------------------


@GUST_MODELS.register("von_karman")
def von_karman_gusts(wind_config: "WindConfig") -> Turbulence:
    """MIL-F-8785C rational Von Karman filters (:func:`von_karman_filters`) with the configured parameters."""
    return Turbulence("von_karman", turbulence_params(wind_config))


@GUST_MODELS.register("dryden")
def dryden_gusts(wind_config: "WindConfig") -> Turbulence:
    """MIL-F-8785C Dryden filters (:func:`dryden_filters`) with the configured parameters."""
    return Turbulence("dryden", turbulence_params(wind_config))


@GUST_MODELS.register("paper")
def paper_gusts(wind_config: "WindConfig") -> Turbulence:
    """The paper's corrected second-order form (:func:`paper_filters`), damping ``paper_zeta``."""
    return Turbulence("paper", turbulence_params(wind_config), paper_zeta=wind_config.paper_zeta)


@GUST_MODELS.register("none")
def no_gusts(wind_config: "WindConfig") -> Turbulence:
    """Calm air: zero gusts (a mean wind may still blow)."""
    return Turbulence("none")


def gust_model(wind_config: "WindConfig") -> GustModel:
    """The gust model ``wind_config.model`` names in :data:`quadsim.registry.GUST_MODELS`, built from the
    configuration."""
    return GUST_MODELS[wind_config.model](wind_config)


def check_config(wind_config: "WindConfig") -> None:
    """Check the turbulence parameters of a wind configuration without building a filter.

    Every model but ``none`` takes the turbulence parameters (:func:`~quadsim.wind.mil8785c.turbulence_params`),
    so they must be valid; ``paper`` also needs ``paper_zeta > 0``. Raises :class:`WindParameterError` whose
    ``key`` is the configuration key at fault.
    """
    if wind_config.model == "none":
        return
    turbulence_params(wind_config)
    zeta = wind_config.paper_zeta
    if wind_config.model == "paper" and not _valid_zeta(zeta):
        raise WindParameterError("paper_zeta", zeta,
                                 f"paper_zeta (the damping of the paper's second-order form) must be > 0, got {zeta!r}")
