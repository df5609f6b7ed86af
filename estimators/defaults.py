"""Default filter tuning from the physics of the unmodelled disturbance, not from a search.

The filters' model has no wind, so the wind's drag is an unmodelled acceleration of size ``a`` (m/s^2) along each
axis, correlated over ``tau`` (s). This module knows no scenario: the caller gives ``a`` and ``tau`` per axis
(``quadsim.filters.default_filter_params`` computes them from the scenario: a one-sigma gust's drag
``rho CdA sigma^2 / (2 m)`` and ``tau = L / V``; docs/reference.md, "Default tuning", has the paper's figures).

Discretisation (``kind="white_noise"``, the default): each velocity is a random walk that must drift as much as
the real velocity over times longer than tau, so the white-noise intensity is the acceleration's low-frequency
spectral density ``q_c = 2 a^2 tau`` (for an autocorrelation ``a^2 exp(-|t| / tau)``); the continuous
white-noise-acceleration model gives per step ``Q_vel = q_c dt`` and ``Q_pos = q_c dt^3 / 3``. ``kind="per_step"``
is the other common reading, an acceleration constant over one step: ``Q_vel = (a dt)^2``,
``Q_pos = (a dt^2 / 2)^2``. Right for one step, it understates the drift over a correlation time by a factor
~2 tau / dt, since steps are treated as independent.

Pitch gets a floor that keeps Q positive definite and lets the filter follow small torque-model errors, an
angular acceleration ``pitch_accel_radps2`` in the per-step form (0.1 rad/s^2: Q_theta = 2.5e-11 rad^2 and
Q_q = 1e-6 (rad/s)^2 at dt = 0.01 s). x-axis values go to p_n and u, z-axis values to h and w (body = world at
hover). R is the caller's measurement variance. These are physically sized starting points; tuning
(``python -m quadsim.tune``) should improve on them.
"""

from __future__ import annotations

import numpy as np

from .base import FilterParams

#: Floor on the unmodelled pitch acceleration, rad/s^2 (a torque of 0.006 N m on the paper's J_y = 0.057 kg m^2).
PITCH_ACCEL_RADPS2 = 0.1

KINDS = ("white_noise", "per_step")


def default_q_diagonal(dt_s: float, *, accel_x_mps2: float, accel_z_mps2: float, tau_x_s: float, tau_z_s: float,
                       pitch_accel_radps2: float = PITCH_ACCEL_RADPS2, kind: str = "white_noise") -> np.ndarray:
    """Diagonal of Q, ``(6,)`` for ``[p_n, h, u, w, theta, q]``, per filter step of ``dt_s`` seconds.

    ``kind="white_noise"``: (q_c dt^3/3, q_c dt) per axis with q_c = 2 a^2 tau; ``kind="per_step"``:
    ((a dt^2/2)^2, (a dt)^2), tau unused. The pitch pair always gets the per-step form of
    ``pitch_accel_radps2``. x-axis values go to p_n and u, z-axis values to h and w (body = world at hover).
    """
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    values = np.array([accel_x_mps2, accel_z_mps2, tau_x_s, tau_z_s, pitch_accel_radps2], dtype=float)
    if not np.all(np.isfinite(values) & (values > 0)):
        raise ValueError(f"accelerations and correlation times must be positive, got {values.tolist()}")
    a_x, a_z, tau_x, tau_z, a_th = values

    def per_step(a):
        return (a * dt_s**2 / 2.0) ** 2, (a * dt_s) ** 2

    def white_noise(a, tau):
        q_c = 2.0 * a * a * tau  # two-sided spectral density at zero of a^2 exp(-|t|/tau)
        return q_c * dt_s**3 / 3.0, q_c * dt_s

    (pn, u), (h, w) = (per_step(a_x), per_step(a_z)) if kind == "per_step" else (white_noise(a_x, tau_x),
                                                                               white_noise(a_z, tau_z))
    th, q = per_step(a_th)
    return np.array([pn, h, u, w, th, q])


def default_params(dt_s: float, *, accel_x_mps2: float, accel_z_mps2: float, tau_x_s: float, tau_z_s: float,
                   measurement_var_m2: float, pitch_accel_radps2: float = PITCH_ACCEL_RADPS2,
                   kind: str = "white_noise", **options) -> FilterParams:
    """Physically sized ``FilterParams`` for a filter step of ``dt_s`` seconds (see the module docstring).

    ``options`` go to ``FilterParams.from_diagonals`` (x0, p0_diag, alpha, beta, kappa, n_particles,
    resampling, resample_threshold).
    """
    q = default_q_diagonal(dt_s, accel_x_mps2=accel_x_mps2, accel_z_mps2=accel_z_mps2, tau_x_s=tau_x_s,
                           tau_z_s=tau_z_s, pitch_accel_radps2=pitch_accel_radps2, kind=kind)
    r = np.full(2, float(measurement_var_m2))
    return FilterParams.from_diagonals(q, r, **options)
