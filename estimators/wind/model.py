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
from .params import N_V, SCALES, SETTINGS, WindParams
from .shaping import gust_system, stationary_covariance, van_loan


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
