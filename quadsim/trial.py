"""One trial: the single place where the simulation loop lives.

``simulate_truth`` steps MuJoCo under the open-loop command and returns time-major arrays. The commands do not
depend on the estimates (the paper's scenario is open-loop hover), so the filters run afterwards over the same
truth and measurements: every filter sees identical data, and tuning can replay it.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from estimators import FilterParams, default_params, make_filter
from estimators.model import QuadrotorModel, QuadrotorParams
from quadsim.config import ScenarioConfig
from quadsim.metrics import FilterScore, rmse, score
from quadsim.sensors import measure_positions
from quadsim.seeding import stream
from quadsim.sim import TruthWorld
from quadsim.wind import gust_model, turbulence_params
from quadsim.world.aero import WindForce, gust_to_world_wind

#: ``command(t_s, k) -> (2,) [F, tau]`` for control step k starting at time t_s.
CommandFn = Callable[[float, int], np.ndarray]


class ExitStatus(enum.Enum):
    COMPLETE = "complete"
    NONFINITE = "non-finite state"


@dataclass(frozen=True)
class TruthRecord:
    """Truth of one run, time-major. ``state[k]`` is the state at ``time_s[k]``; ``command[k]`` is held over
    ``[time_s[k], time_s[k+1])``."""

    time_s: np.ndarray  # (n + 1,)
    state: np.ndarray  # (n + 1, 6) [p_n, h, u, w, theta, q]
    command: np.ndarray  # (n, 2) [F, tau]
    status: ExitStatus
    gust: np.ndarray  # (n + 1, 2) [u_g, w_g] at time_s, m/s, w_g positive down
    wind_force: np.ndarray  # (n, 2) world [x, z] drag, N, averaged over each control step

    @property
    def n_steps(self) -> int:
        return len(self.command)


def model_params(config: ScenarioConfig) -> QuadrotorParams:
    """The analytic model's constants for the configured vehicle."""
    v = config.vehicle
    return QuadrotorParams(mass_kg=v.mass_kg, gravity_mps2=v.gravity_mps2, pitch_inertia_kgm2=v.pitch_inertia_kgm2)


def hover_command(config: ScenarioConfig) -> CommandFn:
    """Open-loop hover F = m g, tau = 0 (the paper's input)."""
    u = model_params(config).hover_input()
    return lambda t_s, k: u


def simulate_truth(config: ScenarioConfig, *, seed: int = 0, duration_s: float | None = None,
                   command: CommandFn | None = None,
                   progress: Callable[[int, int], None] | None = None) -> TruthRecord:
    """Run MuJoCo for ``duration_s`` (default: the config's) from the configured initial state, in the
    configured wind drawn from ``seed``'s wind stream."""
    timing = config.timing
    n = timing.n_control_steps(duration_s)
    command = command or hover_command(config)
    world = TruthWorld(config.vehicle, timing)
    world.reset(config.initial_state.as_array())
    n_physics = n * world.substeps
    hook, w = None, config.wind
    if w.model != "none" or w.mean_wind_mps != 0.0:  # calm air: no hook, MuJoCo steps a control step at a time
        gust = gust_model(w).generate(n_physics + 1, timing.physics_step_s, stream(seed, "wind"))
        hook = WindForce(world, gust_to_world_wind(gust, mean_wind_x_mps=w.mean_wind_mps),
                         air_density_kgpm3=w.air_density_kgpm3, cda_x_m2=w.cda_x_m2, cda_z_m2=w.cda_z_m2,
                         cop_offset_m=w.cop_offset_m)
    states = np.empty((n + 1, 6))
    commands = np.empty((n, 2))
    states[0] = world.state()
    status = ExitStatus.COMPLETE
    for k in range(n):
        commands[k] = command(k * timing.control_step_s, k)
        world.step(commands[k], hook)
        states[k + 1] = world.state()
        if progress is not None and ((k + 1) % 1000 == 0 or k + 1 == n):
            progress(k + 1, n)
        if not np.isfinite(states[k + 1]).all():
            status = ExitStatus.NONFINITE
            states, commands, n = states[: k + 2], commands[: k + 1], k + 1
            break
    time_s = np.arange(n + 1) * timing.control_step_s
    if hook is not None:
        force = hook.force_xz[: n * world.substeps].reshape(n, world.substeps, 2).mean(axis=1)
        gust_at_steps = gust[:: world.substeps][: n + 1]
    else:
        force, gust_at_steps = np.zeros((n, 2)), np.zeros((n + 1, 2))
    return TruthRecord(time_s=time_s, state=states, command=commands, status=status, gust=gust_at_steps,
                       wind_force=force)


# --- estimation ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FilterRecord:
    """One filter's run over a trial, time-major at ``truth.time_s[1:]`` (after each update)."""

    name: str
    x: np.ndarray  # (n, 6) posterior estimate
    P: np.ndarray  # (n, 6, 6) posterior covariance
    y: np.ndarray  # (n, 2) innovation
    S: np.ndarray  # (n, 2, 2) innovation covariance
    step_time_s: np.ndarray  # (n,) wall time of predict + update
    n_degenerate_updates: int = 0  # PF updates in which no particle could explain the measurement (prior kept)
    n_underflow_updates: int = 0  # PF updates with every particle beyond ~37 sigma of the measurement (lost track)


@dataclass(frozen=True)
class TrialResult:
    """Truth, measurements and every filter's estimate of one (scenario, seed)."""

    config: ScenarioConfig
    seed: int
    truth: TruthRecord
    measurement: np.ndarray  # (n, 2) [p_n, h] at truth.time_s[1:]
    filters: dict[str, FilterRecord]
    scores: dict[str, FilterScore]

    @property
    def measurement_rmse(self) -> np.ndarray:
        """(2,) RMSE of the raw measurements against the true position, m."""
        return rmse(self.measurement, self.truth.state[1:, :2])


def unmodelled_wind(config: ScenarioConfig) -> dict[str, float]:
    """What the default Q is sized to (``estimators.defaults``): the drag acceleration of a one-sigma gust on
    the hovering vehicle (m/s^2, along x and z) and the gusts' correlation times L / V (s). In calm air a floor of
    0.01 m/s^2 over one control step keeps Q positive definite."""
    w, m, dt = config.wind, config.vehicle.mass_kg, config.timing.control_step_s
    if w.model == "none":
        sigma, tau = np.zeros(2), (dt, dt)
    else:
        p = turbulence_params(w)
        sigma, tau = gust_model(w).stationary_std(), (p.length_u_m / p.airspeed_mps, p.length_w_m / p.airspeed_mps)
    half_rho = 0.5 * w.air_density_kgpm3
    speed_x2 = sigma[0] ** 2 + w.mean_wind_mps**2
    return {"accel_x_mps2": max(half_rho * w.cda_x_m2 * speed_x2 / m, 0.01),
            "accel_z_mps2": max(half_rho * w.cda_z_m2 * sigma[1] ** 2 / m, 0.01),
            "tau_x_s": tau[0], "tau_z_s": tau[1]}


def default_filter_params(config: ScenarioConfig) -> FilterParams:
    """R = the true measurement covariance; Q sized to the scenario's wind; x0 = the scenario's nominal start."""
    return default_params(config.timing.control_step_s, **unmodelled_wind(config),
                          measurement_var_m2=config.sensors.position_std_m**2, x0=config.initial_state.as_array())


def filter_model(config: ScenarioConfig) -> QuadrotorModel:
    """The analytic model the filters use: one RK4 step per filter step."""
    return QuadrotorModel(params=model_params(config), dt_s=config.timing.control_step_s)


def run_filter(name: str, params: FilterParams, config: ScenarioConfig, truth: TruthRecord,
               measurement: np.ndarray, *, seed: int, progress: Callable[[int], None] | None = None) -> FilterRecord:
    """Run one filter over the commands and measurements of a trial (never the truth)."""
    f = make_filter(name, params, filter_model(config), rng=stream(seed, name))
    n = truth.n_steps
    x, P = np.empty((n, 6)), np.empty((n, 6, 6))
    y, S = np.empty((n, 2)), np.empty((n, 2, 2))
    step_time = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        f.predict(truth.command[k])
        f.update(measurement[k])
        step_time[k] = clock() - t0
        x[k], P[k], y[k], S[k] = f.x, f.P, f.y, f.S
        if progress is not None and (k + 1) % 500 == 0:
            progress(500)
    return FilterRecord(name=name, x=x, P=P, y=y, S=S, step_time_s=step_time,
                        n_degenerate_updates=int(getattr(f, "n_degenerate_updates", 0)),
                        n_underflow_updates=int(getattr(f, "n_underflow_updates", 0)))


def run_trial(config: ScenarioConfig, *, seed: int = 0, duration_s: float | None = None,
              filters: dict[str, FilterParams] | None = None, progress=None) -> TrialResult:
    """Truth from MuJoCo, one measurement per control step, then every filter on the same data."""
    truth = simulate_truth(config, seed=seed, duration_s=duration_s,
                           progress=None if progress is None else lambda k, n: progress("truth", k, n))
    measurement = measure_positions(truth.state[1:], config.sensors.position_std_m, stream(seed, "sensor"))
    records, scores = {}, {}
    for name, params in (filters or {}).items():
        done = [0]

        def tick(k, name=name, done=done):
            done[0] += k
            progress(name, done[0], truth.n_steps)

        record = run_filter(name, params, config, truth, measurement, seed=seed,
                            progress=None if progress is None else tick)
        records[name] = record
        scores[name] = score(record.x, record.P, record.y, record.S, truth.state[1:], measurement,
                             record.step_time_s)
    return TrialResult(config=config, seed=seed, truth=truth, measurement=measurement, filters=records,
                       scores=scores)
