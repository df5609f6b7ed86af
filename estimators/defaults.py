"""Default filter tuning derived from the physics of the testbed, not from a search.

R: the true measurement covariance, diag(0.01, 0.01) m^2 (position noise std 0.1 m).

Q: the filters' model has no wind, so the wind's drag is an unmodelled acceleration. ``default_params`` takes its
size and time scale as arguments; ``quadsim.experiment.trial.default_filter_params`` (what ``python -m quadsim.run`` and the
other commands use when no ``--params`` is given) computes them from the scenario. The figures below are the
paper's case, ``configs/hurricane_cat5.yaml`` (h = 10 m, W20 = V = 70 m/s, no mean wind).

1. Its size: the drag on a hovering vehicle at a one-sigma gust, a = rho CdA v^2 / (2 m), rho = 1.225 kg/m^3,
   m = 1.5 kg, with v the standard deviation of the gust record the scenario really generates (the rational Von
   Karman filters carry 96.9 % and 96.2 % of sigma^2: 13.01 and 6.87 m/s for the nominal 13.22 and 7.00):

       along x: CdA_x = 0.05 m^2, v = 13.01 m/s:  a_x = 1.225 * 0.05 * 13.01^2 / 3 = 3.457 m/s^2
       along z: CdA_z = 0.10 m^2, v = 6.87 m/s:   a_z = 1.225 * 0.10 * 6.87^2 / 3  = 1.925 m/s^2

   (the RMS of the quadratic drag k u|u| over Gaussian gusts is sqrt(3) times larger: 5.99 and 3.33 m/s^2).

2. Its time scale: the gusts are correlated over tau = L / V (frozen field passing at V = W20 = 70 m/s):
   tau_x = L_u / V = 67.37 / 70 = 0.962 s and tau_z = L_w / V = 10.0 / 70 = 0.143 s, many filter steps.

3. Discretisation (``kind="white_noise"``, the default). The filter's model makes each velocity a random
   walk. A random walk that drifts as much as the real velocity over times longer than tau needs the
   white-noise intensity equal to the acceleration's low-frequency spectral density, q_c = 2 a^2 tau
   (for an autocorrelation a^2 exp(-|t|/tau)). The continuous white-noise-acceleration model then gives per
   step Q_vel = q_c dt, Q_pos = q_c dt^3/3 (the diagonal only: Q is diagonal here). At dt = 0.01 s:

       x: q_c = 2 * 3.457^2 * 0.962 = 23.0 m^2/s^3:   Q_pn = 7.67e-6 m^2,  Q_u = 0.230 (m/s)^2
       z: q_c = 2 * 1.925^2 * 0.143 = 1.06 m^2/s^3:   Q_h  = 3.53e-7 m^2,  Q_w = 1.06e-2 (m/s)^2

   ``kind="per_step"`` is the other common reading: the acceleration nearly constant over one step moves the
   velocity by a dt and the position by a dt^2/2, Q_vel = (a dt)^2, Q_pos = (a dt^2/2)^2 (at dt = 0.01 s:
   Q_u = 1.19e-3, Q_w = 3.7e-4; the paper's GA found 1.25e-3 and 1.86e-3 for its EKF). It is right for one
   step but, steps being treated as independent, it understates the drift over a correlation time
   by a factor ~2 tau/dt (190 along x here).

   Measured on hurricane_cat5 with the command line's Q (MuJoCo truth, Von Karman gusts, drag, open-loop hover,
   30 s, seeds 0 to 4; raw measurement RMSE 0.10 m per axis, 0.14 m in position): "white_noise" gave the EKF and
   UKF a position RMSE of 0.058-0.061 m with mean NEES 3.3-5.4 (6 expected) and NIS 1.86-1.96 (2 expected), and
   the 5000-particle PF 0.058-0.062 m; "per_step" gave the EKF 0.094-0.170 m, no better than the raw
   measurements, with mean NEES 74-229 (over-confident).

Pitch: this wind exerts no moment by default, so the pitch pair gets a floor that keeps Q positive definite
and lets the filter follow small torque-model errors: an angular acceleration of 0.1 rad/s^2 (a torque of
0.006 N m on J_y = 0.057 kg m^2), in the per-step form: Q_theta = (0.1 dt^2/2)^2 = 2.5e-11 rad^2 and
Q_q = (0.1 dt)^2 = 1e-6 (rad/s)^2 at dt = 0.01 s. The filters' model can explain a horizontal acceleration only
by pitch (u' = -g sin theta), so their pitch estimates wander (to 0.24-0.39 rad for the EKF and UKF in the
runs above) while the true pitch stays at zero. The bootstrap PF is over-confident on this weakly observed state: in the runs above its pitch standard
deviation fell below 1e-3 rad on three of five seeds while its pitch error was 0.1-0.35 rad, and its mean NEES
was 8.8-3540. A floor of 0.01 rad/s^2 leaves the EKF's position RMSE unchanged (within 0.3 mm) and does not
help the PF (pitch std down to 1e-4 rad, mean NEES 72 to 8e5 over the same seeds).

These are physically sized starting points; tuning (``python -m quadsim.tune``) should improve on them.
"""

from __future__ import annotations

import numpy as np

from .base import FilterParams

RHO_KGPM3 = 1.225
MASS_KG = 1.5
CDA_X_M2 = 0.05
CDA_Z_M2 = 0.10
SIGMA_U_MPS = 13.22  # nominal MIL-F-8785C sigmas at h = 10 m, W20 = 70 m/s (used when no scenario is given)
SIGMA_W_MPS = 7.00
L_U_M = 67.4
L_W_M = 10.0
V_MPS = 70.0

#: Drag acceleration at a nominal one-sigma gust, m/s^2: 3.568 along x, 2.001 along z. These module defaults use
#: the nominal sigmas; the command line's Q (``quadsim.experiment.trial.default_filter_params``) uses the generated gusts'
#: standard deviations instead, hence 3.457 and 1.925 in the module docstring.
ACCEL_X_MPS2 = RHO_KGPM3 * CDA_X_M2 * SIGMA_U_MPS**2 / (2.0 * MASS_KG)
ACCEL_Z_MPS2 = RHO_KGPM3 * CDA_Z_M2 * SIGMA_W_MPS**2 / (2.0 * MASS_KG)
#: Gust correlation times L/V, s: 0.963 along x, 0.143 along z.
TAU_X_S = L_U_M / V_MPS
TAU_Z_S = L_W_M / V_MPS
#: Floor on the unmodelled pitch acceleration, rad/s^2.
PITCH_ACCEL_RADPS2 = 0.1
#: True measurement variance, m^2 (std 0.1 m).
MEASUREMENT_VAR_M2 = 0.01

KINDS = ("white_noise", "per_step")


def default_q_diagonal(dt_s: float, *, accel_x_mps2: float = ACCEL_X_MPS2, accel_z_mps2: float = ACCEL_Z_MPS2,
                       tau_x_s: float = TAU_X_S, tau_z_s: float = TAU_Z_S,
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


def default_params(dt_s: float, *, accel_x_mps2: float = ACCEL_X_MPS2, accel_z_mps2: float = ACCEL_Z_MPS2,
                   tau_x_s: float = TAU_X_S, tau_z_s: float = TAU_Z_S,
                   pitch_accel_radps2: float = PITCH_ACCEL_RADPS2, kind: str = "white_noise",
                   measurement_var_m2: float = MEASUREMENT_VAR_M2, **options) -> FilterParams:
    """Physically sized ``FilterParams`` for a filter step of ``dt_s`` seconds (see the module docstring).

    ``options`` go to ``FilterParams.from_diagonals`` (x0, p0_diag, alpha, beta, kappa, n_particles,
    resampling, resample_threshold).
    """
    q = default_q_diagonal(dt_s, accel_x_mps2=accel_x_mps2, accel_z_mps2=accel_z_mps2, tau_x_s=tau_x_s,
                           tau_z_s=tau_z_s, pitch_accel_radps2=pitch_accel_radps2, kind=kind)
    r = np.full(2, float(measurement_var_m2))
    return FilterParams.from_diagonals(q, r, **options)
