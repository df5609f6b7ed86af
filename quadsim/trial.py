"""One trial: the single place where the simulation loop lives.

``simulate_truth`` steps MuJoCo under the open-loop command and returns time-major arrays. The commands do not
depend on the estimates (the paper's scenario is open-loop hover), so the filters run afterwards over the same
truth and measurements: every filter sees identical data, and tuning can replay it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Callable

import numpy as np

from estimators.model import QuadrotorParams
from quadsim.config import ScenarioConfig
from quadsim.seeding import stream
from quadsim.sim import TruthWorld, WindForce
from quadsim.wind import gust_to_world_wind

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
    gust = config.wind.turbulence().generate(n_physics + 1, timing.physics_step_s, stream(seed, "wind"))
    hook = None
    if config.wind.model != "none" or config.wind.mean_wind_mps != 0.0:
        w = config.wind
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
    force = (hook.force_xz[: n * world.substeps].reshape(n, world.substeps, 2).mean(axis=1) if hook is not None
             else np.zeros((n, 2)))
    return TruthRecord(time_s=time_s, state=states, command=commands, status=status,
                       gust=gust[:: world.substeps][: n + 1], wind_force=force)
