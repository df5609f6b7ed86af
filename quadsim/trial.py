"""One trial: the single place where the simulation loop lives.

``simulate_truth`` steps MuJoCo under the open-loop command and returns time-major arrays. The commands do not
depend on the estimates (the paper's scenario is open-loop hover), so the filters run afterwards over the same
truth and measurements: every filter sees identical data, and tuning can replay it.
"""

from __future__ import annotations

import enum
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from estimators import FilterParams, default_params, make_filter
from estimators.model import QuadrotorModel, QuadrotorParams
from quadsim.config import ConfigError, ScenarioConfig
from quadsim.metrics import FilterScore, FilterStatus, filter_status, rmse, score
from quadsim.sensors import measure_positions
from quadsim.seeding import stream
from quadsim.sim import TruthWorld
from quadsim.wind import gust_model, turbulence_params
from quadsim.world.aero import WindForce, gust_to_world_wind

#: ``command(t_s, k) -> (2,) [F, tau]`` for control step k starting at time t_s.
CommandFn = Callable[[float, int], np.ndarray]


class ExitStatus(enum.Enum):
    """How the truth run ended. ``complete`` ran the whole duration; the others stop the run where they happen:
    ``crashed`` the vehicle reached the ground (h = 0), a result; ``unstable`` MuJoCo reported an unstable
    simulation (its warning counters, e.g. a bad acceleration, after which it resets the state), and
    ``nonfinite`` a state that is not finite: both failures of the run, never results."""

    COMPLETE = "complete"
    CRASHED = "crashed"
    UNSTABLE = "unstable"
    NONFINITE = "nonfinite"

    @property
    def failed(self) -> bool:
        """True when the physics broke down (the run's numbers are not a result)."""
        return self in (ExitStatus.UNSTABLE, ExitStatus.NONFINITE)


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
    event_time_s: float | None = None  # when the run stopped early (crash: interpolated touchdown), else None
    status_detail: str = ""  # one line saying why, for statuses other than complete

    @property
    def n_steps(self) -> int:
        return len(self.command)


#: Memory a trial needs, measured with tracemalloc (hurricane scenario, 1 ms physics) and rounded up: the truth
#: and its wind per physics step, each filter's time-major records, scoring and recording per control step, and
#: a particle filter's working buffers per particle.
BYTES_PER_PHYSICS_STEP = 160
BYTES_PER_FILTER_STEP = 1000
BYTES_PER_PARTICLE = 800


def available_memory_bytes() -> int:
    """Memory the system can give without swapping (``MemAvailable``), or all physical memory if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(config: ScenarioConfig, n_steps: int, filters: dict[str, FilterParams], *,
                 duration_option: str = "timing.duration_s", params_source: str | None = None,
                 available_bytes: int | None = None) -> int:
    """Estimated bytes of a trial; ConfigError naming the option that makes it too big for this machine, before
    any work, rather than a MemoryError (or swapping) half-way through."""
    available = available_memory_bytes() if available_bytes is None else available_bytes
    steps = n_steps * (config.timing.substeps * BYTES_PER_PHYSICS_STEP + len(filters) * BYTES_PER_FILTER_STEP)
    particles = max((p.n_particles * BYTES_PER_PARTICLE for name, p in filters.items() if name == "pf"), default=0)
    need = steps + particles
    if need > 0.8 * available:
        gb = lambda b: f"{b / 2**30:.3g} GB"  # noqa: E731
        if steps >= particles:
            duration = n_steps * config.timing.control_step_s
            raise ConfigError(duration_option, duration, f"needs about {gb(need)} of memory, more than this "
                              f"machine can give ({gb(available)} available); run shorter", None)
        raise ConfigError("n_particles", max(p.n_particles for p in filters.values()),
                          f"needs about {gb(need)} of memory, more than this machine can give "
                          f"({gb(available)} available)", params_source)
    return need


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
    status, event_time_s, detail = ExitStatus.COMPLETE, None, ""
    dt = timing.control_step_s
    for k in range(n):
        commands[k] = command(k * dt, k)
        world.step(commands[k], hook)
        states[k + 1] = x = world.state()
        if progress is not None and ((k + 1) % 1000 == 0 or k + 1 == n):
            progress(k + 1, n)
        status, event_time_s, detail = _truth_check(world, states[k], x, k * dt, dt)
        if status is not ExitStatus.COMPLETE:
            states, commands, n = states[: k + 2], commands[: k + 1], k + 1
            break
    time_s = np.arange(n + 1) * dt
    if hook is not None:
        force = hook.force_xz[: n * world.substeps].reshape(n, world.substeps, 2).mean(axis=1)
        gust_at_steps = gust[:: world.substeps][: n + 1]
    else:
        force, gust_at_steps = np.zeros((n, 2)), np.zeros((n + 1, 2))
    return TruthRecord(time_s=time_s, state=states, command=commands, status=status, gust=gust_at_steps,
                       wind_force=force, event_time_s=event_time_s, status_detail=detail)


def _truth_check(world: TruthWorld, before: np.ndarray, after: np.ndarray, t_s: float, dt_s: float):
    """Status after the control step from ``t_s`` (state ``before``) to ``t_s + dt_s`` (``after``)."""
    warnings = world.warnings()
    if warnings:
        counts = ", ".join(f"{name} x{count}" for name, count in warnings.items())
        return (ExitStatus.UNSTABLE, t_s + dt_s,
                f"MuJoCo reported an unstable simulation ({counts}) by t = {t_s + dt_s:.3f} s")
    if not np.isfinite(after).all():
        return ExitStatus.NONFINITE, t_s + dt_s, f"the truth state is not finite at t = {t_s + dt_s:.3f} s"
    if after[1] <= 0.0:
        # touchdown between the two states, linearly interpolated on h
        t_hit = t_s + dt_s * before[1] / (before[1] - after[1]) if before[1] > 0 else t_s
        return (ExitStatus.CRASHED, t_hit,
                f"the vehicle reached the ground (h = 0) at t = {t_hit:.2f} s, {abs(after[3]):.1f} m/s")
    return ExitStatus.COMPLETE, None, ""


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
    ess: np.ndarray | None = None  # (n,) a particle filter's effective sample size after each update
    error: str | None = None  # what the filter raised, if it broke down (its later estimates are NaN)


@dataclass(frozen=True)
class TrialResult:
    """Truth, measurements and every filter's estimate of one (scenario, seed)."""

    config: ScenarioConfig
    seed: int
    truth: TruthRecord
    measurement: np.ndarray  # (n, 2) [p_n, h] at truth.time_s[1:]
    filters: dict[str, FilterRecord]
    scores: dict[str, FilterScore]
    statuses: dict[str, tuple[FilterStatus, str, float | None]] = field(default_factory=dict)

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
    ess = np.full(n, np.nan) if hasattr(f, "ess") else None
    clock = time.perf_counter
    error = None
    # A diverging filter overflows: its status says so (filter_status), numpy's warnings would only be noise.
    with np.errstate(all="ignore"):
        for k in range(n):
            t0 = clock()
            try:
                f.predict(truth.command[k])
                f.update(measurement[k])
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as err:
                # a numerical breakdown (e.g. a covariance that is no longer positive definite) ends this filter
                error = f"{type(err).__name__} at t = {(k + 1) * truth.time_s[1]:.2f} s: {err}".splitlines()[0]
                x[k:], P[k:], y[k:], S[k:], step_time[k:] = np.nan, np.nan, np.nan, np.nan, np.nan
                break
            step_time[k] = clock() - t0
            x[k], P[k], y[k], S[k] = f.x, f.P, f.y, f.S
            if ess is not None:
                ess[k] = f.ess
            if progress is not None and (k + 1) % 500 == 0:
                progress(500)
    return FilterRecord(name=name, x=x, P=P, y=y, S=S, step_time_s=step_time,
                        n_degenerate_updates=int(getattr(f, "n_degenerate_updates", 0)),
                        n_underflow_updates=int(getattr(f, "n_underflow_updates", 0)),
                        ess=ess, error=error)


def run_trial(config: ScenarioConfig, *, seed: int = 0, duration_s: float | None = None,
              filters: dict[str, FilterParams] | None = None, progress=None) -> TrialResult:
    """Truth from MuJoCo, one measurement per control step, then every filter on the same data."""
    truth = simulate_truth(config, seed=seed, duration_s=duration_s,
                           progress=None if progress is None else lambda k, n: progress("truth", k, n))
    measurement = measure_positions(truth.state[1:], config.sensors.position_std_m, stream(seed, "sensor"))
    records, scores, statuses = {}, {}, {}
    for name, params in (filters or {}).items():
        done = [0]

        def tick(k, name=name, done=done):
            done[0] += k
            progress(name, done[0], truth.n_steps)

        record = run_filter(name, params, config, truth, measurement, seed=seed,
                            progress=None if progress is None else tick)
        records[name] = record
        with np.errstate(all="ignore"):
            scores[name] = score(record.x, record.P, record.y, record.S, truth.state[1:], measurement,
                                 record.step_time_s)
            statuses[name] = filter_status(record.x - truth.state[1:], record.P,
                                           position_std_m=config.sensors.position_std_m,
                                           dt_s=config.timing.control_step_s, ess=record.ess)
        if record.error is not None:
            statuses[name] = FilterStatus.LOST, f"it raised {record.error}", statuses[name][2]
    return TrialResult(config=config, seed=seed, truth=truth, measurement=measurement, filters=records,
                       scores=scores, statuses=statuses)
