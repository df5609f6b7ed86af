"""The accelerometer as the wind model explains it (``DragAccelerometer``): the drag is what an IMU senses
beyond the commanded thrust, which makes the gusts observable."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .params import N_V

if TYPE_CHECKING:
    from .model import WindModel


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
    gusts at x: in severe turbulence the vertical gust moves within a few milliseconds by far more than the IMU's
    noise (``benchmarks/gust_floor.py``).

    With the rotor drag or the inflow (``WindParams.rotor_terms``, ``needs_thrust``) the body accelerations of
    ``WindModel._rotor_body`` add to ``h``: the rotor drag to ``f_x``, the inflow's change of the thrust to
    ``f_z + F / m`` (what is left of the thrust once the commanded part is taken off). Both depend on the thrust of
    the reading, ``thrust_n``: the commanded F as the reading saw it (the trial sets it per reading, the thrust
    ``ImuSensor.at_step_end`` took off; without it ``h`` raises).

    With a motor lag (``WindParams.motor_lag``) the rotors deliver the lagged thrust, not the command: ``f_z + F / m``
    gains ``(F - F_seen) / m`` (F the thrust the reading took off, ``thrust_n``), and the rotor terms take
    ``F_seen`` and ``tau_act``. ``F_seen`` is the delivered thrust when the reading saw the air, ``age_s`` before
    the state's ``F_act``, the lag run back under the command F held: ``F + (F_act - F) exp(age / T)`` (in 5 ms a
    30 ms lag closes 15 % of the gap, more than the drag model's noise). The pitch rate, which the trial carries to the
    step's end under the commanded torque ``torque_n`` (``ImuSensor.at_step_end``), was turned by the delivered one:
    ``h_q = q - (tau_act - tau) T (exp(age / T) - 1) / J`` (the same lag run back; ``needs_torque``). Without a lag the momentum inflow takes the rotors at ``F / 2`` each (the reading
    carries no torque)."""

    model: "WindModel"
    R: np.ndarray
    name: str = "imu"
    age_s: float = 0.0
    #: How long before the filter's state the reading's samples were taken, on average (``ImuSensor.mean_age_s``):
    #: the age of what changes smoothly over the reading (the motor lag's gap, the rotors' moments), which an
    #: averaging reading sees at the mean of its samples' times. ``age_s`` is the gusts' (a random walk's
    #: effective age, shorter). None: ``age_s`` for both.
    lag_age_s: float | None = None
    thrust_n: float | None = None
    torque_n: float | None = None
    on_filter_state = True

    @property
    def batched_jacobian(self) -> bool:
        """Whether ``jacobian`` and ``R_at`` take a batch of states (the batched filters read a population in one
        call): not with the model's momentum inflow, motor lag or per-rotor drag (``WindModel.takes_batches``)."""
        return self.model.takes_batches

    @property
    def needs_thrust(self) -> bool:
        """Whether ``h`` needs ``thrust_n`` (the model's rotor drag or inflow, or its motor lag)."""
        return self.model.params.rotor_terms or self.model.params.motor_lag

    @property
    def needs_torque(self) -> bool:
        """Whether ``h`` needs ``torque_n``, the commanded torque of the reading's step (the model's motor lag)."""
        return self.model.params.motor_lag

    @property
    def needs_lag_age(self) -> bool:
        """Whether ``h`` reads ``lag_age_s``, the reading's mean sample age (the model's motor lag, or the rotors'
        own moments)."""
        return self.model.params.motor_lag or self._moments

    def h(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        model = self.model
        wind = model._wind(x[..., model._gust_slice])
        an, au, _ = model._drag_world(x[..., :N_V], *wind)  # the drag alone (drag_accel without the rotor terms)
        s, c = np.sin(x[..., 4]), np.cos(x[..., 4])
        bx, bz = an * c + au * s, an * s - au * c
        lag = model._lag_slice
        thrust, torque, q = self.thrust_n, 0.0, x[..., 5]
        if lag is not None:  # the thrust taken off less the one delivered when the reading saw the air
            thrust = self._seen(x[..., lag.start])
            torque = x[..., lag.start + 1]
            bz = bz + (model.thrust_per_mass(self.thrust_n) - thrust / model.params.vehicle.mass_kg)
            if model.params.clips_lag:  # the lag heads for the clipped torque, the carry took the commanded one
                target = self._target[1]
                torque = self._seen_torque(torque)
                q = q - (x[..., lag.start + 1] - target) * self._turn - (target - self._torque) * self._carry
            else:
                q = q - (torque - self._torque) * self._turn
        if model.params.rotor_terms:  # added in the body frame, where they act (not turned to the world and back)
            rx, rz, pieces = model._rotor_body(x[..., :N_V], model.thrust_per_mass(thrust), *wind, torque)
            bx, bz = bx + rx, bz + rz
            if self._moments:  # the trial carried the rate under the commanded torque alone, not these moments
                moment = pieces[-1][-1] if model.params.momentum_inflow else 0.0
                if model.params.per_rotor_drag:
                    moment = moment + model._drag_moment(rx)
                q = q - moment * self._lag_age
        return np.stack([bx, bz, q], axis=-1)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """``dh/dx`` ``(..., 3, n)`` at states ``x`` ``(..., n)`` (one, or a batch: ``batched_jacobian``): the drag's
        derivatives through the air velocity and the turn into the body frame."""
        x = np.asarray(x, dtype=float)
        model = self.model
        wind_x, wind_z = model._wind(x[..., model._gust_slice])
        an, au, (s, c, vx, vz, rx, rz, kx, kz) = model._drag_world(x[..., :N_V], wind_x, wind_z)
        dan, dau = -2.0 * kx * np.abs(rx), -2.0 * kz * np.abs(rz)  # d a / d r per axis
        # d r / d [u, w, theta] (rx = u c + w s - wind_x, rz = u s - w c - wind_z)
        drx, drz = np.stack([c, s, -vz], axis=-1), np.stack([s, -c, vx], axis=-1)
        J = np.zeros(x.shape[:-1] + (3, model.n_x))
        dn, du = dan[..., None] * drx, dau[..., None] * drz  # d a_n, d a_up / d [u, w, theta]
        J[..., 0, 2:5] = dn * c[..., None] + du * s[..., None]
        J[..., 1, 2:5] = dn * s[..., None] - du * c[..., None]
        J[..., 0, 4] += -an * s + au * c
        J[..., 1, 4] += an * c + au * s
        if model.gust_index is not None:  # wind_x = u_g + mean, wind_z = -w_g
            J[..., 0, N_V], J[..., 1, N_V] = -dan * c, -dan * s
            J[..., 0, N_V + 1], J[..., 1, N_V + 1] = dau * s, -dau * c
        J[..., 2, 5] = 1.0
        lag = model._lag_slice
        age = self._lag_age
        if lag is None:
            if model.params.rotor_terms:
                rotor = model.rotor_jacobian(x, self.thrust_n)
                J[..., :2, :] += rotor[..., :2, :]
                if self._moments:
                    J[..., 2, :] -= age * rotor[..., 2, :]
            return J
        if x.ndim != 1:
            raise ValueError(f"DragAccelerometer.jacobian takes one state (n,) with the model's motor lag "
                             f"(motor_time_constant_s > 0), got states of shape {x.shape}")
        i, decay = lag.start, self._decay
        if model.params.rotor_terms:  # at the thrust seen; its column by F_act through d F_seen / d F_act
            seen = x.copy()
            seen[i] = self._seen(x[i])
            if model.params.clips_lag:
                seen[i + 1] = self._seen_torque(x[i + 1])
            rotor = model.rotor_jacobian(seen, None)
            rotor[:, i] *= decay
            if model.params.clips_lag:
                rotor[:, i + 1] *= decay
            J[:2] += rotor[:2]
            if self._moments:
                J[2] -= age * rotor[2]
        J[1, i] += -decay / model.params.vehicle.mass_kg
        J[2, i + 1] += -self._turn
        return J

    @property
    def _lag_age(self) -> float:
        """The age (s, >= 0) the lag's run back and the rotors' moments take: ``lag_age_s``, else ``age_s``."""
        return max(self.age_s if self.lag_age_s is None else self.lag_age_s, 0.0)

    @property
    def _moments(self) -> bool:
        """Whether the model's rotors turn the vehicle of themselves (the momentum inflow's thrust difference, the
        per-rotor drag's lever arm): their moment, held over the reading's age, is what the pitch rate the trial
        carried to the step's end under the commanded torque alone misses, so ``h_q`` takes it off
        (``q - q'_rotors age``)."""
        p = self.model.params
        return p.momentum_inflow or p.per_rotor_drag

    @property
    def _torque(self) -> float:
        if self.torque_n is None:
            raise ValueError("the wind model's motor lag (motor_time_constant_s) needs the commanded torque of the "
                             "IMU reading's step, and none was given")
        return float(self.torque_n)

    @property
    def _turn(self) -> float:
        """``T (exp(age / T) - 1) / J``: the pitch rate per N m of torque gap over the reading's age."""
        tc = self.model.params.motor_time_constant_s
        return tc * (self._decay - 1.0) / self.model.params.vehicle.pitch_inertia_kgm2

    @property
    def _decay(self) -> float:
        """``exp(age / T)``: how the gap of the delivered thrust to the command was larger ``age_s`` earlier."""
        return math.exp(self._lag_age / self.model.params.motor_time_constant_s)

    def _seen(self, f_act):
        """The delivered thrust when the reading saw the air (class docstring), of the state's ``f_act``: the lag run
        back towards its target, the command (clipped per rotor with ``WindParams.max_rotor_thrust_n``)."""
        if self.model.params.clips_lag:
            command = self._target[0]
        else:
            command = float(self.model.thrust_per_mass(self.thrust_n)) * self.model.params.vehicle.mass_kg
        return command + (f_act - command) * self._decay

    def _seen_torque(self, tau_act):
        """The delivered torque when the reading saw the air, the lag run back as ``_seen`` (clipped lag only)."""
        target = self._target[1]
        return target + (tau_act - target) * self._decay

    @property
    def _target(self) -> tuple[float, float]:
        """The lag's target ``(F, tau)`` under the reading's thrust and the step's torque (``WindModel.lag_target``):
        the readings of one step share the step's torque, their thrust the one the reading took off."""
        thrust = float(self.model.thrust_per_mass(self.thrust_n)) * self.model.params.vehicle.mass_kg
        target = self.model.lag_target(np.array([thrust, self._torque]))
        return float(target[0]), float(target[1])

    @property
    def _carry(self) -> float:
        """``age / J``: the pitch rate per N m of a steady torque gap over the reading's age (the clipped torque the
        rotors head for against the commanded one the trial carried the rate under)."""
        return self._lag_age / self.model.params.vehicle.pitch_inertia_kgm2

    def R_at(self, x: np.ndarray) -> np.ndarray:
        """The noise covariance for a filter at ``x`` (n,) (or each of a batch (..., n)): ``R + J_g C J_g^T``, C the
        gusts' change over the reading's age (``WindModel.gust_change_covariance``) and J_g the drag's sensitivity to
        u_g, w_g at x. The reading saw the gusts earlier than the state the filter holds; the faster the gusts and
        the higher the air speed, the less it tells of them now."""
        index = self.model.gust_index
        if index is None or self.age_s <= 0:
            return self.R
        J = self.jacobian(x)[..., :, index]  # (..., 3, 2)
        return self.R + J @ self.model.gust_change_covariance(self.age_s) @ np.swapaxes(J, -1, -2)
