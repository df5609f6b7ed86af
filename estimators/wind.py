"""The wind-augmented process model: the vehicle's six states, gust states from a shaping filter, and the gusts'
quadratic drag in the vehicle's dynamics.

State ``[p_n, h, u, w, theta, q, u_g, w_g (, w_g_aux) (, b_baro)]``. The gusts ``[u_g, w_g]`` (m/s) are along
+p_n (north) and positive DOWN, like the body velocity w. Their dynamics are a shaping filter driven by white
noise, chosen by ``WindParams.gust_model``:

* ``"gauss_markov"``: first-order Gauss-Markov per axis, ``g' = -g / tau + noise``, tau = L / V, stationary std
  sigma (states u_g, w_g);
* ``"dryden"``: the MIL-F-8785C Dryden filters' own states: u_g is first order (the same as Gauss-Markov), w_g the
  output of ``sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) T s) / (1 + T s)^2`` (T = L_w / V) in observable canonical
  form, states w_g and its auxiliary w_g_aux;
* ``"none"``: no gust states (the vehicle's six; drag of the vehicle's own air speed and the mean wind only).

The drag is the truth's equation per WORLD axis (x north, z up): ``a_i = -(1/2 rho CdA_i / m) |v_air,i| v_air,i``
with ``v_air = v - wind``, ``wind = [mean_wind + u_g, -w_g]``; it enters the body accelerations u', w' rotated by
the pitch. The vehicle part is ``estimators.model.f`` plus that drag (one copy of the vehicle's dynamics).

Discretisation, per filter step dt: the gust states are linear and autonomous, so they move exactly,
``x_g(t + s) = expm(A_g s) x_g(t)``, and their process noise is the exact (Van Loan) discrete covariance; the
vehicle states are integrated by textbook RK4 (``estimators.model.rk4_step``) driven by that exact gust at the
stage times 0, dt/2, dt. The EKF's transition is the 4th-order Taylor series of the augmented Jacobian (as for the
six states), with the gust block replaced by its exact expm(A_g dt). The gusts' noise within one step reaches the
velocity only at second order in dt; the filter's vehicle Q covers it with everything else unmodelled.

The accelerometer makes the gusts observable: the drag is what it senses beyond the thrust. ``DragAccelerometer``
is an IMU reading ``[f_x, f_z, q]`` with the commanded thrust's part taken off (``f_z + F / m``; body x forward, z
down) as this model explains it: the drag acceleration turned into the body frame, and the pitch rate. The wind
filters fuse an IMU through it (``measurement_model_for``), on their whole state.

A barometer whose bias drifts (``WindParams.baro_bias_walk_m_per_rts`` or ``baro_bias_std_m`` above 0; a trial
sets them from the scenario's barometer) adds a last state ``b_baro``, a random walk, which the barometer's reading
``h + b_baro`` reads (its ``bias_state``). Without it a filter that fuses a 50 Hz barometer averages the drift
away as if it were noise, and its altitude covariance shrinks below the drift: ``ukf_wind``'s median NEES at MIL
severe with px4_like was 29 for this reason (30 seeds; on seeds 3, 5 and 7 45 to 67, and 2.3 to 3.0 with the drift
switched off), and is 3.7 with the state.

``WindModel.full_params`` turns ``FilterParams`` of the vehicle's six states into the filter's own: the gust block
of Q is the exact discrete noise, of P0 the stationary covariance, of x0 zero (the gusts have zero mean); the
bias's block of Q is the walk's variance over a step, of P0 its starting variance plus that.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import linalg

from .capabilities import EstimatesDisturbance, ModelsItsSensors
from .base import FilterParams
from .ekf import EKF
from .model import STATE_NAMES, QuadrotorParams, f, jacobian, rk4_step, taylor_transition
from .ukf import UKF

GUST_MODELS = ("gauss_markov", "dryden", "none")
N_V = len(STATE_NAMES)


@dataclass(frozen=True)
class WindParams:
    """What the wind-augmented model assumes about the vehicle and the air (it may differ from the truth).

    vehicle : mass (kg), gravity, pitch inertia (``QuadrotorParams``).
    air_density_kgpm3 : rho.
    cda_x_m2, cda_z_m2 : drag coefficient times area along world x and z.
    sigma_u_mps, sigma_w_mps : stationary gust std per axis.
    length_u_m, length_w_m, airspeed_mps : scale lengths L and the speed V of the frozen field (tau = L / V).
    mean_wind_mps : mean wind along +p_n (known, not estimated).
    gust_model : one of ``GUST_MODELS``.
    baro_bias_walk_m_per_rts, baro_bias_std_m : the barometer's bias, a random walk (m per root second) from
        ``N(0, std^2)``; either above 0 adds the state ``b_baro`` (module docstring).
    drag_noise_mps2 : std (m/s^2, per body axis) of the drag model's error as an accelerometer sees it, beyond the
        IMU's own noise and the gusts' change since the reading (``DragAccelerometer``): the gusts are not the
        shaping filter's and the air speed changes within a reading too, so a model this simple cannot explain
        the drag to the IMU's 0.01 m/s^2 (PX4's EKF2 fuses its drag model with a noise of its own too,
        ``EKF2_DRAG_NOISE``).
    """

    vehicle: QuadrotorParams = QuadrotorParams()
    air_density_kgpm3: float = 1.225
    cda_x_m2: float = 0.05
    cda_z_m2: float = 0.1
    sigma_u_mps: float = 1.0
    sigma_w_mps: float = 1.0
    length_u_m: float = 100.0
    length_w_m: float = 10.0
    airspeed_mps: float = 10.0
    mean_wind_mps: float = 0.0
    gust_model: str = "gauss_markov"
    drag_noise_mps2: float = 0.3
    baro_bias_walk_m_per_rts: float = 0.0
    baro_bias_std_m: float = 0.0

    def __post_init__(self):
        if self.gust_model not in GUST_MODELS:
            raise ValueError(f"gust_model must be one of {GUST_MODELS}, got {self.gust_model!r}")
        for name in ("air_density_kgpm3", "length_u_m", "length_w_m", "airspeed_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("cda_x_m2", "cda_z_m2", "sigma_u_mps", "sigma_w_mps", "drag_noise_mps2",
                     "baro_bias_walk_m_per_rts", "baro_bias_std_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not math.isfinite(self.mean_wind_mps):
            raise ValueError(f"mean_wind_mps must be finite, got {self.mean_wind_mps!r}")
        if self.gust_model != "none" and min(self.sigma_u_mps, self.sigma_w_mps) <= 0:
            raise ValueError(f"gust_model {self.gust_model!r} needs sigma_u_mps and sigma_w_mps > 0 (a gust state "
                             f"without noise has no covariance), got {self.sigma_u_mps!r}, {self.sigma_w_mps!r}; "
                             "use gust_model 'none' for no gust states")

    @property
    def tau_s(self) -> tuple[float, float]:
        """Correlation times (L_u / V, L_w / V), s."""
        return self.length_u_m / self.airspeed_mps, self.length_w_m / self.airspeed_mps

    @property
    def drag_per_mass(self) -> tuple[float, float]:
        """``1/2 rho CdA_i / m`` along x and z, 1/m."""
        k = 0.5 * self.air_density_kgpm3 / self.vehicle.mass_kg
        return k * self.cda_x_m2, k * self.cda_z_m2


#: Settings a ``FilterParams.model_settings`` may give a wind model (``WindModel.with_settings``): a field of
#: ``WindParams`` set to a value, ``mass_kg``, or a scale of the scenario's value per axis [u, w].
SCALES = ("gust_sigma_scale", "gust_tau_scale")
ABSOLUTE = ("air_density_kgpm3", "cda_x_m2", "cda_z_m2", "sigma_u_mps", "sigma_w_mps", "length_u_m", "length_w_m",
            "airspeed_mps", "mean_wind_mps", "gust_model", "mass_kg", "drag_noise_mps2")
SETTINGS = ABSOLUTE + SCALES


def _gust_system(p: WindParams) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """``(A_g, Qc_g, names)``: the gust states' continuous dynamics ``x_g' = A_g x_g + noise`` with noise intensity
    ``Qc_g``, scaled so that the stationary std of u_g and w_g is sigma_u and sigma_w."""
    if p.gust_model == "none":
        return np.zeros((0, 0)), np.zeros((0, 0)), ()
    tau_u, tau_w = p.tau_s
    blocks = [(np.array([[-1.0 / tau_u]]), np.array([1.0]), p.sigma_u_mps)]
    if p.gust_model == "gauss_markov":
        blocks.append((np.array([[-1.0 / tau_w]]), np.array([1.0]), p.sigma_w_mps))
        names = ("u_g", "w_g")
    else:  # Dryden w: (1 + sqrt(3) T s) / (1 + T s)^2 = (b1 s + b0) / (s^2 + a1 s + a0), observable canonical form
        t = tau_w
        b1, b0, a1, a0 = math.sqrt(3.0) / t, 1.0 / t**2, 2.0 / t, 1.0 / t**2
        blocks.append((np.array([[-a1, 1.0], [-a0, 0.0]]), np.array([b1, b0]), p.sigma_w_mps))
        names = ("u_g", "w_g", "w_g_aux")
    A = linalg.block_diag(*(a for a, _, _ in blocks))
    Qc = np.zeros_like(A)
    i = 0
    for a, b, sigma in blocks:
        k = len(b)
        unit = linalg.solve_continuous_lyapunov(a, -np.outer(b, b))  # stationary covariance for unit intensity
        Qc[i:i + k, i:i + k] = np.outer(b, b) * sigma**2 / unit[0, 0]  # its first state (the gust) has std sigma
        i += k
    return A, Qc, names


def _van_loan(A: np.ndarray, Qc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation ``(expm(A dt), integral_0^dt expm(A s) Qc expm(A s)^T ds)``."""
    n = len(A)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, Qc, A.T
    E = linalg.expm(M * dt_s)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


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
        A, Qc, names = _gust_system(self.params)
        h = self.dt_s
        if not names:
            empty = np.zeros((0, 0))
            return A, names, {0.0: empty, 0.5 * h: empty, h: empty}, empty, empty
        Phi, Qd = _van_loan(A, Qc, h)
        stages = {0.0: np.eye(len(A)), 0.5 * h: linalg.expm(A * 0.5 * h), h: Phi}
        P_stat = linalg.solve_continuous_lyapunov(A, -Qc)
        return A, names, stages, Qd, 0.5 * (P_stat + P_stat.T)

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
        return STATE_NAMES + self._gusts[1] + (("b_baro",) if self.baro_bias else ())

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
                A, Qc, _ = _gust_system(self.params)
                i = np.array(self.gust_index) - N_V
                hit = _van_loan(A, Qc, age_s)[1][np.ix_(i, i)]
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
            elif key == "gust_model":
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
        Q = linalg.block_diag(params.Q, self.gust_process_noise, bias_q)
        P0 = linalg.block_diag(params.P0, self.gust_stationary_covariance, bias_p0)
        x0 = np.concatenate([params.x0, np.zeros(n - N_V)])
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

    def _vehicle_derivative(self, xv: np.ndarray, u: np.ndarray, wind_x, wind_z) -> np.ndarray:
        """``estimators.model.f`` plus the drag, rotated into the body accelerations u', w'."""
        d = f(xv, u, self.params.vehicle)
        ax, az, (s, c, *_) = self._drag_world(xv, wind_x, wind_z)
        d[..., 2] += ax * c + az * s
        d[..., 3] += ax * s - az * c
        return d

    def propagate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State after one step: gusts exact, the vehicle by RK4 driven by the gusts at the stage times."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        gusts = self._gust_slice
        xv, xg = x[..., :N_V], x[..., gusts]
        stages = self._gusts[2]
        winds = {s: self._wind(xg @ T.T) for s, T in stages.items()}

        def derivative(offset_s, state):
            return self._vehicle_derivative(state, u, *winds[offset_s])

        out = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (x.shape[-1],)))
        out[..., :N_V] = rk4_step(derivative, xv, self.dt_s)
        out[..., gusts] = xg @ stages[self.dt_s].T
        out[..., gusts.stop:] = x[..., gusts.stop:]  # the barometer's bias: a random walk
        return out

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Continuous Jacobian of the augmented dynamics at one state ``x`` (n,), shape (n, n)."""
        x = np.asarray(x, dtype=float)
        n = self.n_x
        gusts = self._gust_slice
        xv, xg = x[:N_V], x[gusts]
        A = np.zeros((n, n))
        A[:N_V, :N_V] = jacobian(xv, self.params.vehicle)
        ax, az, (s, c, vx, vz, rx, rz, kx, kz) = self._drag_world(xv, *self._wind(xg))
        dax, daz = -2.0 * kx * abs(rx), -2.0 * kz * abs(rz)  # d a / d v_air (|r| r is C1)
        # v_air's derivatives: rx by (u, w, theta) = (c, s, -vz), rz = (s, -c, vx); rx by u_g -1, rz by w_g +1
        dax_v = dax * np.array([c, s, -vz])
        daz_v = daz * np.array([s, -c, vx])
        A[2, 2:5] += dax_v * c + daz_v * s
        A[3, 2:5] += dax_v * s - daz_v * c
        A[2, 4] += -ax * s + az * c  # the rotation's own derivative
        A[3, 4] += ax * c + az * s
        if self._gusts[1]:
            iu, iw = self.gust_index
            A[2, iu], A[3, iu] = -dax * c, -dax * s
            A[2, iw], A[3, iw] = daz * s, -daz * c
            A[gusts, gusts] = self._gusts[0]
        return A

    def transition_matrix(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """4th-order Taylor series of expm(A dt) (as ``estimators.model.transition_matrix``), the gust block
        exact."""
        Phi = taylor_transition(self.jacobian(x) * self.dt_s)
        if self._gusts[1]:
            Phi[self._gust_slice, self._gust_slice] = self.gust_transition
        return Phi

    def drag_accel(self, x: np.ndarray) -> np.ndarray:
        """World drag acceleration ``[a_x, a_z]`` (north, up; m/s^2) at states ``x`` (..., n)."""
        x = np.asarray(x, dtype=float)
        ax, az, _ = self._drag_world(x[..., :N_V], *self._wind(x[..., self._gust_slice]))
        return np.stack([ax, az], axis=-1)


#: The components of an IMU reading, as a sensor names them: specific force along body x and z, pitch rate
IMU_FIELDS = ("f_x", "f_z", "q")


@dataclass(frozen=True, eq=False)
class DragAccelerometer:
    """An IMU reading less the commanded thrust, ``z = [f_x, f_z + F / m, q]`` (body x forward, z down), as the
    wind model explains it: ``h(x) = [R(theta)^T a_drag(x), q]``, the world drag acceleration ``[a_n, a_up]`` of
    ``WindModel.drag_accel`` in the body frame, ``b_x = a_n cos(theta) + a_up sin(theta)``,
    ``b_z = a_n sin(theta) - a_up cos(theta)``. It acts on the wind filter's whole state (``on_filter_state``);
    R ``(3, 3)`` is the reading's noise covariance with the drag model's error (``WindParams.drag_noise_mps2``).

    ``age_s``: how long before the filter's state the reading saw the gusts (0: at the same instant; a trial sets
    it per reading, ``ImuSensor.seen_age_s``). In that time the gusts moved on, by
    ``WindModel.gust_change_covariance(age_s)``, and ``R_at(x)`` adds that, through the drag's sensitivity to the
    gusts at x: at Category 5 the vertical gust moves by 0.26 of its sigma in 2 ms, far more than the IMU's noise
    (``benchmarks/gust_floor.py``)."""

    model: "WindModel"
    R: np.ndarray
    name: str = "imu"
    age_s: float = 0.0
    on_filter_state = True

    def h(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        a = self.model.drag_accel(x)
        s, c = np.sin(x[..., 4]), np.cos(x[..., 4])
        an, au = a[..., 0], a[..., 1]
        return np.stack([an * c + au * s, an * s - au * c, x[..., 5]], axis=-1)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """``dh/dx`` ``(3, n)`` at one state ``x`` ``(n,)``: the drag's derivatives through the air velocity and
        the turn into the body frame."""
        x = np.asarray(x, dtype=float)
        model = self.model
        wind_x, wind_z = model._wind(x[model._gust_slice])
        an, au, (s, c, vx, vz, rx, rz, kx, kz) = model._drag_world(x[:N_V], wind_x, wind_z)
        dan, dau = -2.0 * kx * abs(rx), -2.0 * kz * abs(rz)  # d a / d r per axis
        # d r / d [u, w, theta] (rx = u c + w s - wind_x, rz = u s - w c - wind_z)
        drx, drz = np.array([c, s, -vz]), np.array([s, -c, vx])
        J = np.zeros((3, model.n_x))
        dn, du = dan * drx, dau * drz  # d a_n, d a_up / d [u, w, theta]
        J[0, 2:5] = dn * c + du * s
        J[1, 2:5] = dn * s - du * c
        J[0, 4] += -an * s + au * c
        J[1, 4] += an * c + au * s
        if model.gust_index is not None:  # wind_x = u_g + mean, wind_z = -w_g
            J[0, N_V], J[1, N_V] = -dan * c, -dan * s
            J[0, N_V + 1], J[1, N_V + 1] = dau * s, -dau * c
        J[2, 5] = 1.0
        return J

    def R_at(self, x: np.ndarray) -> np.ndarray:
        """The noise covariance for a filter at ``x`` (n,): ``R + J_g C J_g^T``, C the gusts' change over the
        reading's age (``WindModel.gust_change_covariance``) and J_g the drag's sensitivity to u_g, w_g at x. The
        reading saw the gusts earlier than the state the filter holds; the faster the gusts and the higher the air
        speed, the less it tells of them now."""
        index = self.model.gust_index
        if index is None or self.age_s <= 0:
            return self.R
        J = self.jacobian(x)[:, index]  # (3, 2)
        return self.R + J @ self.model.gust_change_covariance(self.age_s) @ J.T


class _DisturbanceEstimate(ModelsItsSensors, EstimatesDisturbance):
    """What the wind filters add to the EKF and UKF: the model must be a ``WindModel``, and
    ``disturbance_accel`` is the drag acceleration of the current estimate."""

    def _check_model(self, model) -> None:
        if not hasattr(model, "drag_accel"):
            raise ValueError(f"{self.name} needs a wind-augmented process model (estimators.wind.WindModel), got "
                             f"{type(model).__name__}")

    @property
    def disturbance_accel(self) -> np.ndarray:
        """World drag acceleration ``[a_x, a_z]`` (north, up; m/s^2) at the current estimate x: what the air does
        to the vehicle beyond gravity and thrust, for a controller's feed-forward."""
        return self.model.drag_accel(self.x)

    def measurement_model_for(self, fields: tuple[str, ...], R: np.ndarray):
        """This filter's own view of a sensor whose readings have these ``fields``, or None to take the sensor's: an
        IMU (``IMU_FIELDS``) as ``DragAccelerometer``, its reading less the commanded thrust."""
        if tuple(fields) != IMU_FIELDS:
            return None
        drag = self.model.params.drag_noise_mps2**2
        return DragAccelerometer(self.model, np.asarray(R, dtype=float) + np.diag([drag, drag, 0.0]))


class WindEKF(_DisturbanceEstimate, EKF):
    """The EKF on the wind-augmented model (``WindModel``): gust states, drag in the dynamics."""

    name = "ekf_wind"

    def __init__(self, params: FilterParams, model: WindModel):
        self._check_model(model)
        super().__init__(params, model)


class WindUKF(_DisturbanceEstimate, UKF):
    """The UKF on the wind-augmented model (``WindModel``): gust states, drag in the dynamics."""

    name = "ukf_wind"

    def __init__(self, params: FilterParams, model: WindModel):
        self._check_model(model)
        super().__init__(params, model)
