"""What the wind-augmented model assumes about the vehicle and the air (``WindParams``), and the settings a
filter's params may change in it (``SETTINGS``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..model import STATE_NAMES, QuadrotorParams

GUST_MODELS = ("gauss_markov", "dryden", "none")
INFLOW_MODELS = ("linear", "momentum")
ROTOR_DRAG_MODELS = ("lumped", "per_rotor")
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
    rotor_drag_per_s : the rotors' momentum drag (1/s; PX4 EKF2's ``EKF2_MCOEF``): a specific force along body x of
        ``-rotor_drag_per_s sqrt(max(F, 0) / (m g)) u_air``, linear in the air-relative body-x velocity ``u_air``
        and growing as the root of the commanded thrust F (its value at hover thrust is the force per mass per m/s).
        0: none (the default).
    inflow_per_mps : the rotors' inflow (1/(m/s)): at fixed rotor speed the thrust falls as air flows up through
        the disc, linearised at hover, ``T = F clip(1 - inflow_per_mps V_c, 0, 2)`` with ``V_c = -w_air`` the
        climb speed through the air (``w_air`` the air-relative body-z velocity, positive down): the fractional
        thrust change per m/s. 0: none (the default).
    inflow_model : ``"linear"`` (the default: ``inflow_per_mps`` as above) or ``"momentum"``: the thrust of each of
        the two rotors at its own axial air speed by blade elements and momentum theory, as the simulator's truth
        has it (``estimators.wind.inflow``; ``inflow_per_mps`` is then not used). The rotors carry ``F / 2 +- tau /
        (2 l)`` and climb at ``V_c +- q l`` (``l = rotor_arm_m``), and the difference of their thrust changes
        turns the vehicle (``l (dT_f - dT_r) / J`` on q').
    rotor_disc_area_m2, rotor_pitch_speed_mps, rotor_arm_m : the momentum inflow's disc area A of each of the two
        rotors (each stands for half of the propellers), pitch speed ``V_p`` at the hover rotor speed (must exceed
        the hover induced velocity ``sqrt(m g / (4 rho A))``) and the rotors' distance from the centre of mass (0:
        both at the centre, no moment). Defaults: the simulator's default vehicle (four 10-inch propellers, 12.8
        m/s, 0.2 m). Used only by ``inflow_model: "momentum"``.
    motor_time_constant_s : the first-order lag (s) of the delivered thrust and torque behind the command; above 0
        adds the states ``F_act``, ``tau_act`` (last), which the vehicle's dynamics, the rotor terms and the
        accelerometer use in place of the command (``estimators.wind.model``). 0: they follow the command at once
        (the default).
    max_rotor_thrust_n : each rotor's thrust limit (N). With a motor lag the lag's target is the command mixed into
        front and rear thrusts, ``F / 2 +- tau / (2 l)``, each clipped to ``[0, max_rotor_thrust_n]`` and mixed back,
        as the vehicle's actuators clip before their lag: in strong turbulence the controller asks for more than
        the rotors give, and a lag that follows the unclipped command credits the vehicle with thrust and torque it
        never had. Without a motor lag it is not used (the command is taken as delivered, as before). Default inf:
        no clip.
    rotor_drag_model : ``"lumped"`` (the default: the rotor drag of ``rotor_drag_per_s`` at the total thrust and
        the centre of mass's air velocity) or ``"per_rotor"``: each rotor's drag at its own thrust (``F / 2 +- tau
        / (2 l)``, the lag states' with a motor lag) and at its own air velocity along body x, ``u_air - q h`` (the
        rotors ``h = rotor_height_m`` above the centre of mass), ``-(k / 2) sum_i sqrt(max(T_i, 0) / T_ref)
        (u_air - q h)`` with ``T_ref = m g / 2``, and the moment of that force at height h on q' (``-h m a_x / J``).
        The lumped form misses both when the rotors split the thrust unevenly (the root is concave) and when the
        drag's lever arm turns the vehicle, which the gyro sees.
    rotor_height_m : the rotor plane's height above the centre of mass along body z (m), for ``rotor_drag_model:
        "per_rotor"`` only.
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
    rotor_drag_per_s: float = 0.0
    inflow_per_mps: float = 0.0
    baro_bias_walk_m_per_rts: float = 0.0
    baro_bias_std_m: float = 0.0
    inflow_model: str = "linear"
    rotor_disc_area_m2: float = 2.0 * math.pi * 0.127**2
    rotor_pitch_speed_mps: float = 12.8
    rotor_arm_m: float = 0.2
    motor_time_constant_s: float = 0.0
    max_rotor_thrust_n: float = math.inf
    rotor_drag_model: str = "lumped"
    rotor_height_m: float = 0.0

    def __post_init__(self):
        if self.gust_model not in GUST_MODELS:
            raise ValueError(f"gust_model must be one of {GUST_MODELS}, got {self.gust_model!r}")
        for name in ("air_density_kgpm3", "length_u_m", "length_w_m", "airspeed_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("cda_x_m2", "cda_z_m2", "sigma_u_mps", "sigma_w_mps", "drag_noise_mps2",
                     "baro_bias_walk_m_per_rts", "baro_bias_std_m", "rotor_drag_per_s", "inflow_per_mps",
                     "rotor_arm_m", "motor_time_constant_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not self.max_rotor_thrust_n > 0:
            raise ValueError(f"max_rotor_thrust_n must be > 0, got {self.max_rotor_thrust_n!r}")
        if self.rotor_drag_model not in ROTOR_DRAG_MODELS:
            raise ValueError(f"rotor_drag_model must be one of {ROTOR_DRAG_MODELS}, got {self.rotor_drag_model!r}")
        if not math.isfinite(self.rotor_height_m):
            raise ValueError(f"rotor_height_m must be finite, got {self.rotor_height_m!r}")
        if self.inflow_model not in INFLOW_MODELS:
            raise ValueError(f"inflow_model must be one of {INFLOW_MODELS}, got {self.inflow_model!r}")
        for name in ("rotor_disc_area_m2", "rotor_pitch_speed_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if self.inflow_model == "momentum":
            v_h = math.sqrt(0.5 * self.vehicle.mass_kg * self.vehicle.gravity_mps2 / self.inflow_c)
            if not self.rotor_pitch_speed_mps > v_h:
                raise ValueError(f"rotor_pitch_speed_mps must exceed the hover induced velocity {v_h:.3g} m/s (rotor "
                                 f"disc area {self.rotor_disc_area_m2!r} m^2), got {self.rotor_pitch_speed_mps!r}")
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

    @property
    def rotor_terms(self) -> bool:
        """Whether the model has the rotor drag or the inflow (either needs the commanded thrust)."""
        return self.rotor_drag_per_s > 0 or self.inflow_per_mps > 0 or self.momentum_inflow

    @property
    def momentum_inflow(self) -> bool:
        """Whether the inflow is the per-rotor momentum one (``inflow_model: "momentum"``)."""
        return self.inflow_model == "momentum"

    @property
    def motor_lag(self) -> bool:
        """Whether the model carries the delivered thrust and torque as states (``motor_time_constant_s > 0``)."""
        return self.motor_time_constant_s > 0

    @property
    def per_rotor_drag(self) -> bool:
        """Whether the rotor drag is each rotor's at its own thrust and height (``rotor_drag_model: "per_rotor"``)."""
        return self.rotor_drag_model == "per_rotor" and self.rotor_drag_per_s > 0

    @property
    def clips_lag(self) -> bool:
        """Whether the motor lag's target is the clipped per-rotor thrusts (a lag and a finite limit)."""
        return self.motor_lag and math.isfinite(self.max_rotor_thrust_n)

    @property
    def inflow_c(self) -> float:
        """``c = 2 rho A`` of the momentum inflow, kg/m."""
        return 2.0 * self.air_density_kgpm3 * self.rotor_disc_area_m2


#: Settings a ``FilterParams.model_settings`` may give a wind model (``WindModel.with_settings``): a field of
#: ``WindParams`` set to a value, ``mass_kg``, or a scale of the scenario's value per axis [u, w].
SCALES = ("gust_sigma_scale", "gust_tau_scale")
ABSOLUTE = ("air_density_kgpm3", "cda_x_m2", "cda_z_m2", "sigma_u_mps", "sigma_w_mps", "length_u_m", "length_w_m",
            "airspeed_mps", "mean_wind_mps", "gust_model", "mass_kg", "drag_noise_mps2", "rotor_drag_per_s",
            "inflow_per_mps", "inflow_model", "rotor_disc_area_m2", "rotor_pitch_speed_mps", "rotor_arm_m",
            "motor_time_constant_s", "max_rotor_thrust_n", "rotor_drag_model", "rotor_height_m")
SETTINGS = ABSOLUTE + SCALES
