"""The wind-augmented process model (``WindModel``): the vehicle's six states, the gust states of a shaping filter
(``estimators.wind.shaping``) and the gusts' quadratic drag in the vehicle's dynamics; see ``estimators.wind``."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import linalg

from ..base import FilterParams
from ..model import STATE_NAMES, f, jacobian, rk4_step, taylor_transition
from .inflow import inflow_thrust, kappa_hover, thrust_slope
from .params import N_V, SCALES, SETTINGS, WindParams
from .shaping import gust_system, stationary_covariance, van_loan

#: The motor-lag states' process noise per step (std: N, N m) and starting std (N, N m) about the hover command:
#: the noise small, for what a first-order lag leaves out (the rotors' thrust clip, the lag's own error); the start
#: the spread of a first command about hover.
MOTOR_Q_STD = (0.01, 0.001)
MOTOR_P0_STD = (0.5, 0.02)
LAG_NAMES = ("F_act", "tau_act")


@dataclass(frozen=True)
class WindModel:
    """The wind-augmented model bound to a filter step (see the module docstring); a process model for every
    filter in ``estimators`` (``propagate``, ``transition_matrix``, ``state_names``, ``dt_s``)."""

    params: WindParams = WindParams()
    dt_s: float = 0.01

    def __post_init__(self):
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ValueError(f"dt_s must be > 0, got {self.dt_s!r}")

    @cached_property
    def _gusts(self):
        A, Qc, names = gust_system(self.params)
        h = self.dt_s
        if not names:
            empty = np.zeros((0, 0))
            return A, names, {0.0: empty, 0.5 * h: empty, h: empty}, empty, empty
        Phi, Qd = van_loan(A, Qc, h)
        stages = {0.0: np.eye(len(A)), 0.5 * h: linalg.expm(A * 0.5 * h), h: Phi}
        return A, names, stages, Qd, stationary_covariance(A, Qc)

    @property
    def baro_bias(self) -> bool:
        """Whether the state carries the barometer's bias ``b_baro`` (last)."""
        return self.params.baro_bias_walk_m_per_rts > 0 or self.params.baro_bias_std_m > 0

    @cached_property
    def _gust_slice(self) -> slice:
        """Where the gust states are in the state."""
        return slice(N_V, N_V + len(self._gusts[1]))

    @property
    def state_names(self) -> tuple[str, ...]:
        return (STATE_NAMES + self._gusts[1] + (("b_baro",) if self.baro_bias else ())
                + (LAG_NAMES if self.params.motor_lag else ()))

    @cached_property
    def _lag_slice(self) -> slice | None:
        """Where the delivered thrust and torque ``F_act, tau_act`` are in the state (last), None without a lag."""
        if not self.params.motor_lag:
            return None
        n = len(self.state_names)
        return slice(n - 2, n)

    @property
    def takes_batches(self) -> bool:
        """Whether ``rotor_jacobian`` (and so ``jacobian`` with the rotor terms, and the accelerometer's) takes a
        batch of states: not with the momentum inflow, a motor lag or the per-rotor drag, whose terms are written
        for one state."""
        return not (self.params.momentum_inflow or self.params.motor_lag or self.params.per_rotor_drag)

    @cached_property
    def _kappa_h(self) -> float:
        """The momentum inflow's blade-element slope at the hover rotor speed (``estimators.wind.inflow``)."""
        p = self.params
        return kappa_hover(0.5 * p.vehicle.mass_kg * p.vehicle.gravity_mps2, p.inflow_c, p.rotor_pitch_speed_mps)

    @property
    def n_x(self) -> int:
        return len(self.state_names)

    @property
    def gust_index(self) -> tuple[int, int] | None:
        """Positions of u_g and w_g in the state (None without gust states)."""
        names = self.state_names
        return (names.index("u_g"), names.index("w_g")) if "u_g" in names else None

    @property
    def gust_process_noise(self) -> np.ndarray:
        """Exact discrete process-noise covariance of the gust states over one step."""
        return self._gusts[3]

    @property
    def gust_stationary_covariance(self) -> np.ndarray:
        return self._gusts[4]

    def gust_change_covariance(self, age_s: float) -> np.ndarray:
        """Covariance (2, 2) of how far u_g and w_g move in ``age_s``: the gust states' exact process noise over
        that time (Van Loan), ``sigma^2 (1 - exp(-2 age / tau))`` per axis for Gauss-Markov gusts; zeros
        without gust states or at age 0. Kept per age (a trial's readings have a few ages)."""
        cache = self.__dict__.setdefault("_gust_change", {})  # a frozen dataclass: its own memo, as cached_property
        hit = cache.get(age_s)
        if hit is None:
            if not self._gusts[1] or age_s <= 0:
                hit = np.zeros((2, 2))
            else:
                A, Qc, _ = gust_system(self.params)
                i = np.array(self.gust_index) - N_V
                hit = van_loan(A, Qc, age_s)[1][np.ix_(i, i)]
            hit.setflags(write=False)
            if len(cache) < 64:
                cache[age_s] = hit
        return hit

    @property
    def gust_transition(self) -> np.ndarray:
        """``expm(A_g dt)``: the gust states' exact one-step transition."""
        return self._gusts[2][self.dt_s]

    def with_settings(self, settings) -> "WindModel":
        """This model with ``settings`` (name -> value, ``SETTINGS``) applied: a ``WindParams`` field (or
        ``mass_kg``) takes the value; ``gust_sigma_scale`` and ``gust_tau_scale`` ([u, w]) multiply sigma and L."""
        if not settings:
            return self
        p = self.params
        changes, vehicle = {}, p.vehicle
        for key, value in dict(settings).items():
            if key not in SETTINGS:
                raise ValueError(f"unknown model setting {key!r} for the wind model; known: {', '.join(SETTINGS)}")
            if key in SCALES:
                scale = np.broadcast_to(np.asarray(value, dtype=float), (2,))
                if not np.all(np.isfinite(scale) & (scale > 0)):
                    raise ValueError(f"model setting {key} must be positive scales [u, w], got {value!r}")
                if key == "gust_sigma_scale":
                    changes["sigma_u_mps"] = changes.get("sigma_u_mps", p.sigma_u_mps) * scale[0]
                    changes["sigma_w_mps"] = changes.get("sigma_w_mps", p.sigma_w_mps) * scale[1]
                else:
                    changes["length_u_m"] = changes.get("length_u_m", p.length_u_m) * scale[0]
                    changes["length_w_m"] = changes.get("length_w_m", p.length_w_m) * scale[1]
            elif key == "mass_kg":
                vehicle = dataclasses.replace(vehicle, mass_kg=float(value))
            elif key in ("gust_model", "inflow_model", "rotor_drag_model"):
                changes[key] = str(value)
            else:
                if key in changes:  # a scale given before its absolute value: the value comes first
                    raise ValueError(f"model setting {key} given with a scale of it; give one")
                changes[key] = float(value)
        try:
            new = dataclasses.replace(p, vehicle=vehicle, **changes)
        except ValueError as err:
            raise ValueError(f"model settings {dict(settings)}: {err}") from None
        if not vehicle.mass_kg > 0:
            raise ValueError(f"model setting mass_kg must be > 0, got {vehicle.mass_kg!r}")
        return dataclasses.replace(self, params=new)

    def full_params(self, params: FilterParams) -> FilterParams:
        """``params`` for this model's whole state: as given when they already have ``n_x`` states; from the
        vehicle's six, the gust blocks added (Q: exact discrete noise, P0: stationary covariance, x0: 0)."""
        n, k = self.n_x, params.n_x
        if k == n:
            return params
        if k != N_V:
            raise ValueError(f"the wind model has {n} states {self.state_names}; params must have {N_V} (the "
                             f"vehicle's, the gust blocks added) or {n}, got {k}")
        walk = self.params.baro_bias_walk_m_per_rts**2 * self.dt_s  # the bias's variance over one step
        bias_q = np.full((1, 1), walk) if self.baro_bias else np.zeros((0, 0))
        bias_p0 = bias_q + self.params.baro_bias_std_m**2
        lag = self.params.motor_lag
        lag_q = np.diag(np.square(MOTOR_Q_STD)) if lag else np.zeros((0, 0))
        lag_p0 = np.diag(np.square(MOTOR_P0_STD)) if lag else np.zeros((0, 0))
        Q = linalg.block_diag(params.Q, self.gust_process_noise, bias_q, lag_q)
        P0 = linalg.block_diag(params.P0, self.gust_stationary_covariance, bias_p0, lag_p0)
        x0 = np.concatenate([params.x0, np.zeros(n - N_V - 2 * lag)]
                            + ([self.params.vehicle.hover_input()] if lag else []))
        return params.replace(Q=Q, P0=P0, x0=x0)

    # --- dynamics ---------------------------------------------------------------------------------------------

    def _wind(self, xg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World wind ``(x, z)`` (z up) of gust states ``xg`` (..., n_g)."""
        m = self.params.mean_wind_mps
        if xg.shape[-1] == 0:
            zero = np.zeros(xg.shape[:-1])
            return zero + m, zero
        return xg[..., 0] + m, -xg[..., 1]

    def _drag_world(self, xv: np.ndarray, wind_x, wind_z):
        """World drag acceleration ``(a_x, a_z)`` and the pieces of its Jacobian."""
        u, w, th = xv[..., 2], xv[..., 3], xv[..., 4]
        s, c = np.sin(th), np.cos(th)
        vx, vz = u * c + w * s, u * s - w * c
        rx, rz = vx - wind_x, vz - wind_z
        kx, kz = self.params.drag_per_mass
        return -kx * np.abs(rx) * rx, -kz * np.abs(rz) * rz, (s, c, vx, vz, rx, rz, kx, kz)

    def _rotor_body(self, xv: np.ndarray, thrust_mps2, wind_x, wind_z, torque_n=0.0):
        """Body accelerations ``(a_x, a_z)`` (x forward, z down) of the rotor drag and of the inflow's change of the
        thrust, at the commanded thrust per mass ``thrust_mps2`` (F / m), and the pieces of their Jacobian.

        Both act on the air velocity in the body frame, ``u_air = u - wind_bx``, ``w_air = w - wind_bz``. The rotor
        drag is PX4's momentum drag, the two rotors together: ``a_x = -k_r sqrt(max(F, 0) / (m g)) u_air``. The
        inflow scales the thrust by ``clip(1 - k_i V_c, 0, 2)`` with the climb speed ``V_c = -w_air``, so the body
        z acceleration gains ``-(F / m) (clip(1 + k_i w_air, 0, 2) - 1)``. The rotor drag takes the commanded F, not
        the inflow's: their product is second order in two small effects. With ``inflow_model: "momentum"`` the
        inflow's part is ``_momentum``'s, at the torque ``torque_n`` (N m) too, and the last piece its pieces."""
        p = self.params
        u, w, th = xv[..., 2], xv[..., 3], xv[..., 4]
        s, c = np.sin(th), np.cos(th)
        gx, gz = wind_x * c + wind_z * s, wind_x * s - wind_z * c  # the wind along body x and z
        ua, wa = u - gx, w - gz
        if p.per_rotor_drag:  # each rotor at its own thrust, both at the rotors' height (WindParams)
            dx = self._per_rotor_drag_slope(thrust_mps2, torque_n)
            ua = ua - xv[..., 5] * p.rotor_height_m
        else:
            dx = -p.rotor_drag_per_s * np.sqrt(np.maximum(thrust_mps2, 0.0) / p.vehicle.gravity_mps2)  # d a_x / d u_air
        if p.momentum_inflow:
            az, _, pieces = self._momentum(xv, thrust_mps2 * p.vehicle.mass_kg, torque_n, wa)  # pieces[-1]: moment
            return dx * ua, az, (s, c, gx, gz, dx, pieces)
        factor = 1.0 + p.inflow_per_mps * wa
        az = -thrust_mps2 * (np.clip(factor, 0.0, 2.0) - 1.0)
        dz = np.where((factor > 0.0) & (factor < 2.0), -thrust_mps2 * p.inflow_per_mps, 0.0)  # d a_z / d w_air
        return dx * ua, az, (s, c, gx, gz, dx, dz)

    def _per_rotor_drag_slope(self, thrust_mps2, torque_n):
        """``d a_x / d v_par`` of the per-rotor drag (``WindParams.rotor_drag_model``): ``-(k / 2) sum_i sqrt(max(T_i,
        0) / T_ref)``, the rotors at ``F / 2 +- tau / (2 l)`` and ``T_ref = m g / 2``."""
        p = self.params
        m, arm = p.vehicle.mass_kg, p.rotor_arm_m
        half = 0.5 * np.asarray(thrust_mps2, dtype=float) * m
        split = np.asarray(torque_n, dtype=float) / (2.0 * arm) if arm > 0 else 0.0
        ref = 0.5 * m * p.vehicle.gravity_mps2
        root = np.sqrt(np.maximum(half + split, 0.0) / ref) + np.sqrt(np.maximum(half - split, 0.0) / ref)
        return -0.5 * p.rotor_drag_per_s * root

    def _drag_moment(self, bx):
        """q' (nose-up) of the per-rotor drag's body-x specific force ``bx`` acting at the rotors' height:
        ``-h m bx / J`` (a force backwards above the centre of mass pitches the nose up)."""
        p = self.params
        return -p.rotor_height_m * p.vehicle.mass_kg * bx / p.vehicle.pitch_inertia_kgm2

    def _rotor_accels(self, x: np.ndarray, thrust_n, torque_n) -> np.ndarray:
        """``[a_x, a_z, q'_extra]`` of the rotor terms at one state ``x`` (n,) (the lag states' thrust and torque
        with a motor lag, else ``thrust_n``, ``torque_n``): what ``rotor_jacobian`` differentiates numerically with
        the per-rotor drag."""
        lag = self._lag_slice
        if lag is not None:
            thrust_n, torque_n = x[lag.start], x[lag.start + 1]
        p = self.params
        bx, bz, pieces = self._rotor_body(x[:N_V], self.thrust_per_mass(thrust_n), *self._wind(x[self._gust_slice]),
                                          torque_n)
        moment = pieces[-1][-1] if p.momentum_inflow else 0.0
        if p.per_rotor_drag:
            moment = moment + self._drag_moment(bx)
        return np.array([bx, bz, moment], dtype=float)

    def lag_target(self, u):
        """The ``[F, tau]`` the motor lag heads for under the command ``u`` (..., 2): ``u`` itself, or with a finite
        ``WindParams.max_rotor_thrust_n`` the command mixed into front and rear thrusts, each clipped to ``[0,
        max]`` and mixed back (``F = T_f + T_r``, ``tau = l (T_f - T_r)``), as the actuators clip before their lag."""
        if not self.params.clips_lag:
            return u
        u = np.asarray(u, dtype=float)
        arm, top = self.params.rotor_arm_m, self.params.max_rotor_thrust_n
        half, split = 0.5 * u[..., 0], 0.5 * u[..., 1] / arm
        front, rear = half + split, half - split
        clipped_f, clipped_r = np.clip(front, 0.0, top), np.clip(rear, 0.0, top)
        mixed = np.stack([clipped_f + clipped_r, arm * (clipped_f - clipped_r)], axis=-1)
        # a command within the limits is its own target, bit for bit (mixing back would round it)
        within = (clipped_f == front) & (clipped_r == rear)
        return np.where(within[..., None], u, mixed)

    def _momentum(self, xv: np.ndarray, thrust_n, torque_n, w_air):
        """``(a_z, q'_extra, pieces)`` of the momentum inflow (``WindParams.inflow_model``): the rotors at
        ``F / 2 +- tau / (2 l)`` and climb speeds ``-w_air +- q l`` (front +, rear -; ``l = rotor_arm_m``), each
        thrust ``T_i`` by ``estimators.wind.inflow.inflow_thrust``; ``a_z = -(dT_f + dT_r) / m`` along body z (down)
        and the moment ``l (dT_f - dT_r) / J`` on q' (nose-up), ``dT_i = T_i - F_i``."""
        p = self.params
        arm = p.rotor_arm_m
        half = 0.5 * np.asarray(thrust_n, dtype=float)
        if arm > 0:
            split, turn = np.asarray(torque_n, dtype=float) / (2.0 * arm), xv[..., 5] * arm
        else:
            split = turn = 0.0
        front, rear = half + split, half - split
        vc = -w_air
        args = (p.inflow_c, self._kappa_h, p.rotor_pitch_speed_mps)
        t_f, slope_f, _ = inflow_thrust(front, vc + turn, *args)
        t_r, slope_r, _ = inflow_thrust(rear, vc - turn, *args)
        d_f, d_r = t_f - front, t_r - rear
        moment = arm * (d_f - d_r) / p.vehicle.pitch_inertia_kgm2
        return -(d_f + d_r) / p.vehicle.mass_kg, moment, (front, rear, vc + turn, vc - turn, slope_f, slope_r, moment)

    def delivered(self, x: np.ndarray, u) -> tuple:
        """``(F, tau)`` the rotors deliver at states ``x``: the lag states with a motor lag, else the command ``u``
        ``[F, tau]`` (None: no command, for which the rotor terms raise)."""
        lag = self._lag_slice
        if lag is not None:
            return x[..., lag.start], x[..., lag.start + 1]
        if u is None:
            return None, 0.0
        u = np.asarray(u, dtype=float)
        return u[..., 0], u[..., 1]

    def rotor_jacobian(self, x: np.ndarray, thrust_n, torque_n: float = 0.0) -> np.ndarray:
        """``d [a_x, a_z, q'] / dx`` ``(..., 3, n)`` of the body accelerations of ``_rotor_body`` (and the momentum
        inflow's moment on q') at states ``x`` (..., n) and thrusts ``thrust_n`` (N; one, or one per state; with a
        motor lag the state's F_act and tau_act instead); with the momentum inflow or a motor lag at one state
        ``x`` (n,) only (``takes_batches``): through ``u_air`` and ``w_air``, whose derivatives by ``[u, w, theta, u_g,
        w_g]`` are ``[1, 0, wind_bz, -cos, sin]`` and ``[0, 1, -wind_bx, -sin, -cos]``; the momentum inflow's slope
        by the climb speed analytic, by the rotor's thrust (the lag states) central differences
        (``estimators.wind.inflow.thrust_slope``)."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 1 and not self.takes_batches:
            raise ValueError(f"WindModel.rotor_jacobian takes one state (n,) with the momentum inflow, a motor lag or "
                             f"the per-rotor drag (inflow_model: momentum, motor_time_constant_s > 0, "
                             f"rotor_drag_model: per_rotor), got states of shape {x.shape}")
        if self.params.per_rotor_drag:  # central differences of the rotor terms (one state: takes_batches)
            J = np.zeros((3, self.n_x))
            for j in range(self.n_x):
                step = 1e-6 * max(abs(x[j]), 1.0)
                up, down = x.copy(), x.copy()
                up[j] += step
                down[j] -= step
                J[:, j] = (self._rotor_accels(up, thrust_n, torque_n)
                           - self._rotor_accels(down, thrust_n, torque_n)) / (2.0 * step)
            return J
        lag = self._lag_slice
        if lag is not None:
            thrust_n, torque_n = x[lag.start], x[lag.start + 1]
        thrust = self.thrust_per_mass(thrust_n)
        *_, (s, c, gx, gz, dx, dz) = self._rotor_body(x[..., :N_V], thrust, *self._wind(x[..., self._gust_slice]),
                                                      torque_n)
        J = np.zeros(x.shape[:-1] + (3, self.n_x))
        if self.params.momentum_inflow:
            return self._momentum_jacobian(J, x, thrust_n, (s, c, gx, gz, dx), dz)
        J[..., 0, 2], J[..., 0, 4] = dx, dx * gz
        J[..., 1, 3], J[..., 1, 4] = dz, -dz * gx
        if self._gusts[1]:
            iu, iw = self.gust_index
            J[..., 0, iu], J[..., 0, iw] = -dx * c, dx * s
            J[..., 1, iu], J[..., 1, iw] = -dz * s, -dz * c
        if lag is not None:  # the rotor drag's root of the delivered thrust, the inflow's factor times it
            if thrust_n > 0:
                J[0, lag.start] = 0.5 * dx / thrust_n * (x[2] - gx)
            factor = 1.0 + self.params.inflow_per_mps * (x[3] - gz)
            J[1, lag.start] = -(min(max(factor, 0.0), 2.0) - 1.0) / self.params.vehicle.mass_kg
        return J

    def _momentum_jacobian(self, J: np.ndarray, x: np.ndarray, thrust_n, drag, pieces) -> np.ndarray:
        """``rotor_jacobian`` with the momentum inflow: the rotor drag's row as the linear model's, then a_z and
        q' through ``w_air`` (the climb speeds fall by it), q (they move by +-l) and, with a lag, F_act, tau_act."""
        p = self.params
        s, c, gx, gz, dx = drag
        front, rear, v_f, v_r, slope_f, slope_r, _ = pieces
        m, inertia, arm = p.vehicle.mass_kg, p.vehicle.pitch_inertia_kgm2, p.rotor_arm_m
        J[0, 2], J[0, 4] = dx, dx * gz
        dz, dq = (slope_f + slope_r) / m, -arm * (slope_f - slope_r) / inertia  # d (a_z, q') / d w_air
        J[1, 3], J[1, 4] = dz, -dz * gx
        J[2, 3], J[2, 4] = dq, -dq * gx
        J[1, 5] = -arm * (slope_f - slope_r) / m  # d / d q: V_c,f = -w_air + q l, V_c,r = -w_air - q l
        J[2, 5] = arm * arm * (slope_f + slope_r) / inertia
        if self._gusts[1]:
            iu, iw = self.gust_index
            J[0, iu], J[0, iw] = -dx * c, dx * s
            J[1:, iu], J[1:, iw] = -np.array([dz, dq]) * s, -np.array([dz, dq]) * c
        lag = self._lag_slice
        if lag is not None:
            args = (p.inflow_c, self._kappa_h, p.rotor_pitch_speed_mps)
            g_f = thrust_slope(front, v_f, *args) - 1.0  # d dT_i / d F_i
            g_r = thrust_slope(rear, v_r, *args) - 1.0
            if thrust_n > 0:
                J[0, lag.start] = 0.5 * dx / thrust_n * (x[2] - gx)
            J[1, lag.start] = -0.5 * (g_f + g_r) / m  # F_i = F / 2 +- tau / (2 l)
            J[2, lag.start] = 0.5 * arm * (g_f - g_r) / inertia
            if arm > 0:
                J[1, lag.start + 1] = -(g_f - g_r) / (2.0 * arm * m)
                J[2, lag.start + 1] = (g_f + g_r) / (2.0 * inertia)
        return J

    def thrust_per_mass(self, thrust_n) -> np.ndarray:
        """``F / m`` of a commanded thrust (N), for the rotor terms; a clear error without one."""
        if thrust_n is None:
            raise ValueError("the wind model's rotor drag and inflow (rotor_drag_per_s, inflow_per_mps) need the "
                             "commanded thrust, and none was given")
        return np.asarray(thrust_n, dtype=float) / self.params.vehicle.mass_kg

    def _vehicle_derivative(self, xv: np.ndarray, u: np.ndarray, wind_x, wind_z) -> np.ndarray:
        """``estimators.model.f`` plus the drag, rotated into the body accelerations u', w', plus the rotor drag
        and the inflow (``_rotor_body``) when the model has them."""
        d = f(xv, u, self.params.vehicle)
        ax, az, (s, c, *_) = self._drag_world(xv, wind_x, wind_z)
        d[..., 2] += ax * c + az * s
        d[..., 3] += ax * s - az * c
        if self.params.rotor_terms:  # skipped, not added as zeros: without them the arithmetic is the drag's alone
            p = self.params
            if p.momentum_inflow:
                bx, bz, pieces = self._rotor_body(xv, u[..., 0] / p.vehicle.mass_kg, wind_x, wind_z, u[..., 1])
                d[..., 5] += pieces[-1][-1]  # the rotors' moment
            elif p.per_rotor_drag:
                bx, bz, _ = self._rotor_body(xv, u[..., 0] / p.vehicle.mass_kg, wind_x, wind_z, u[..., 1])
            else:
                bx, bz, _ = self._rotor_body(xv, u[..., 0] / p.vehicle.mass_kg, wind_x, wind_z)
            if p.per_rotor_drag:
                d[..., 5] += self._drag_moment(bx)
            d[..., 2] += bx
            d[..., 3] += bz
        return d

    def propagate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State after one step: gusts exact, the vehicle by RK4 driven by the gusts at the stage times."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        gusts = self._gust_slice
        xv, xg = x[..., :N_V], x[..., gusts]
        stages = self._gusts[2]
        winds = {s: self._wind(xg @ T.T) for s, T in stages.items()}

        lag = self._lag_slice
        if lag is None:
            def derivative(offset_s, state):
                return self._vehicle_derivative(state, u, *winds[offset_s])
        else:  # the delivered [F, tau] at the stage times, exactly: u + (act - u) exp(-s / T), the command held
            act, target = x[..., lag], self.lag_target(u)
            delivered = {s: target + (act - target) * decay for s, decay in self._lag_decay.items()}

            def derivative(offset_s, state):
                return self._vehicle_derivative(state, delivered[offset_s], *winds[offset_s])

        out = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (x.shape[-1],)))
        out[..., :N_V] = rk4_step(derivative, xv, self.dt_s)
        out[..., gusts] = xg @ stages[self.dt_s].T
        out[..., gusts.stop:] = x[..., gusts.stop:]  # the barometer's bias: a random walk
        if lag is not None:
            out[..., lag] = delivered[self.dt_s]
        return out

    @cached_property
    def _lag_decay(self) -> dict[float, float]:
        """``exp(-s / T)`` of the motor lag at RK4's stage times s = 0, dt/2, dt."""
        h, tc = self.dt_s, self.params.motor_time_constant_s
        return {0.0: 1.0, 0.5 * h: math.exp(-0.5 * h / tc), h: math.exp(-h / tc)}

    def jacobian(self, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Continuous Jacobian of the augmented dynamics at states ``x`` (..., n), shape (..., n, n); the command
        ``u`` ``[F, tau]`` (one, or one per state) is needed only by the rotor drag and the inflow
        (``WindParams.rotor_terms``)."""
        x = np.asarray(x, dtype=float)
        n = self.n_x
        gusts = self._gust_slice
        xv, xg = x[..., :N_V], x[..., gusts]
        A = np.zeros(x.shape[:-1] + (n, n))
        A[..., :N_V, :N_V] = jacobian(xv, self.params.vehicle)
        ax, az, (s, c, vx, vz, rx, rz, kx, kz) = self._drag_world(xv, *self._wind(xg))
        dax, daz = -2.0 * kx * np.abs(rx), -2.0 * kz * np.abs(rz)  # d a / d v_air (|r| r is C1)
        # v_air's derivatives: rx by (u, w, theta) = (c, s, -vz), rz = (s, -c, vx); rx by u_g -1, rz by w_g +1
        dax_v = dax[..., None] * np.stack([c, s, -vz], axis=-1)
        daz_v = daz[..., None] * np.stack([s, -c, vx], axis=-1)
        A[..., 2, 2:5] += dax_v * c[..., None] + daz_v * s[..., None]
        A[..., 3, 2:5] += dax_v * s[..., None] - daz_v * c[..., None]
        A[..., 2, 4] += -ax * s + az * c  # the rotation's own derivative
        A[..., 3, 4] += ax * c + az * s
        if self._gusts[1]:
            iu, iw = self.gust_index
            A[..., 2, iu], A[..., 3, iu] = -dax * c, -dax * s
            A[..., 2, iw], A[..., 3, iw] = daz * s, -daz * c
            A[..., gusts, gusts] = self._gusts[0]
        lag = self._lag_slice
        if self.params.rotor_terms:
            thrust, torque = self.delivered(x, u)
            J = self.rotor_jacobian(x, thrust, torque)
            A[..., 2:4, :] += J[..., :2, :]
            if self.params.momentum_inflow or self.params.per_rotor_drag:  # the rotors' moment on q'
                A[..., 5, :] += J[..., 2, :]
        if lag is not None:  # w' = ... - F_act / m, q' = tau_act / J, F_act' = (F - F_act) / T
            i = lag.start
            A[..., 3, i] += -1.0 / self.params.vehicle.mass_kg
            A[..., 5, i + 1] += 1.0 / self.params.vehicle.pitch_inertia_kgm2
            A[..., lag, lag] = -np.eye(2) / self.params.motor_time_constant_s
        return A

    def transition_matrix(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """4th-order Taylor series of expm(A dt) (as ``estimators.model.transition_matrix``), the gust block
        exact; states ``x`` (..., n), shape (..., n, n)."""
        Phi = taylor_transition(self.jacobian(x, u) * self.dt_s)
        if self._gusts[1]:
            Phi[..., self._gust_slice, self._gust_slice] = self.gust_transition
        if self._lag_slice is not None:
            Phi[..., self._lag_slice, self._lag_slice] = np.eye(2) * self._lag_decay[self.dt_s]
        return Phi

    def drag_accel(self, x: np.ndarray, thrust_n=None) -> np.ndarray:
        """World drag acceleration ``[a_x, a_z]`` (north, up; m/s^2) at states ``x`` (..., n): the drag, and with
        the rotor terms (``WindParams.rotor_terms``, which need the commanded thrust ``thrust_n``, N) the rotor
        drag and the inflow's change of the thrust, turned from the body frame into the world's."""
        x = np.asarray(x, dtype=float)
        wind = self._wind(x[..., self._gust_slice])
        ax, az, _ = self._drag_world(x[..., :N_V], *wind)
        if self.params.rotor_terms:
            thrust_n, torque_n = self.delivered(x, None) if self._lag_slice is not None else (thrust_n, 0.0)
            bx, bz, (s, c, *_) = self._rotor_body(x[..., :N_V], self.thrust_per_mass(thrust_n), *wind, torque_n)
            ax, az = ax + bx * c + bz * s, az + bx * s - bz * c
        return np.stack([ax, az], axis=-1)
