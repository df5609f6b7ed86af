"""The world and sensor moments of the loop, one vehicle at a time: a vehicle flown in MuJoCo (``Vehicle``; a
population of them shares one compiled model and one wind, ``population``) and a flight already flown, played
back (``RecordedVehicle``). The loop (``quadsim.experiment.loop``) steps either the same way."""

from __future__ import annotations

import hashlib

import numpy as np

from quadsim.config import ScenarioConfig
from quadsim.experiment.air import StreamedAir, streamed_digest, streamed_record
from quadsim.experiment.channels import SensorChannel
from quadsim.experiment.records import ExitStatus, FlightRecord, TruthRecord
from quadsim.seeding import stream
from quadsim.wind import gust_model
from quadsim.world import aero, substeps
from quadsim.world.fleet import CLEAR, WorldFleet
from quadsim.world.aero import WindForce, gust_to_world_wind
from quadsim.world.rotors import RotorAero, rotor_aero
from quadsim.world.sensors import Sample, SensorRecord, sensors_of
from quadsim.world.truth import TruthWorld


def _calm(config: ScenarioConfig) -> bool:
    w = config.wind
    return w.model == "none" and w.mean_wind_mps == 0.0 and not w.discrete_gusts


def gust_record(config: ScenarioConfig, seed: int, n_steps: int) -> np.ndarray | None:
    """The gusts ``[u_g, w_g]`` (m/s, w_g positive down) at every physics step of an ``n_steps``-step flight in the
    wind of ``seed`` (``(n_steps * substeps + 1, 2)``), the same for every vehicle of that seed whenever it lands;
    None in calm air. A streamed wind's flight holds a chunk at a time; this holds them all."""
    if _calm(config):
        return None
    if config.wind.streamed:
        return streamed_record(config, seed, n_steps)
    return gust_model(config.wind).generate(n_steps * config.timing.substeps + 1, config.timing.physics_step_s,
                                            stream(seed, "wind"))


def gust_digest(config: ScenarioConfig, seed: int, n_steps: int) -> str:
    """sha256 (16 hex digits) of :func:`gust_record`'s bytes (of nothing in calm air), a streamed wind's computed
    chunk by chunk: what every vehicle of ``seed`` flies in."""
    if config.wind.streamed and not _calm(config):
        return streamed_digest(config, seed, n_steps)
    gust = gust_record(config, seed, n_steps)
    return hashlib.sha256(b"" if gust is None else gust.tobytes()).hexdigest()[:16]



class Vehicle:
    """One vehicle through one flight, the world and sensor moments of the loop: its MuJoCo world, the wind's
    force hook, its sensors' channels (each with its own random streams) and the truth flown so far, in the
    world's layout (``TruthWorld.state_names``, ``command_names``). Vehicles of one ``population`` fly side by
    side, each exactly as it would fly alone."""

    def __init__(self, config: ScenarioConfig, seed: int, n: int, world: TruthWorld, sensors: list,
                 gust: np.ndarray | None, wind_xz: np.ndarray | None, hook: WindForce | RotorAero | None,
                 air: StreamedAir | None = None):
        timing = config.timing
        self.world, self.gust, self.wind_xz, self.hook, self.air = world, gust, wind_xz, hook, air
        # the rotors' effects, whose vortex-ring count the truth reports
        self.rotors = hook.rotors if isinstance(hook, (aero.WindForce, RotorAero)) else None
        self.substeps, self.h, self.dt = world.substeps, timing.physics_step_s, timing.control_step_s
        self.channels = [SensorChannel(s, seed, n, self.substeps, self.dt, self.h) for s in sensors]
        # physics steps inside a control step at which some sensor samples (the ends of control steps are read after)
        self.inner = sorted({j for c in self.channels for j in c.steps if j % self.substeps})
        self.next_inner = 0
        self.states = np.empty((n + 1, len(world.state_names)))
        self.commands = np.empty((n, len(world.command_names)))
        self.height = world.state_names.index("h")
        self.states[0] = world.state()
        self.status, self.event_time_s, self.detail = ExitStatus.COMPLETE, None, ""
        self.planned = self.n = n  # control steps to fly; flown, once the flight has ended

    def sample(self, j: int, x: np.ndarray | None = None) -> None:
        """Every sensor that samples at physics step j reads the world now."""
        due = [c for c in self.channels if c.next_step == j]
        if not due:
            return
        world, wind_xz, substeps = self.world, self.wind_xz, self.substeps
        if x is None:
            x = world.state()
        imu = None
        if any(c.needs_imu for c in due):  # the interval's mean (an averaging IMU) or the instant's value
            imu = world.imu_mean() if world.averaging_imu else world.imu()
        air = (0.0, 0.0)
        if any(c.needs_air for c in due):
            vx, vz = world.world_velocity()
            if wind_xz is not None:
                air = (vx - wind_xz[j, 0], vz - wind_xz[j, 1])
            elif self.air is not None:  # streamed: the chunk that holds step j
                wind_x, wind_z = self.air.at(j)
                air = (vx - wind_x, vz - wind_z)
            else:
                air = (vx, vz)
        now = Sample(j * self.h if j % substeps else (j // substeps) * self.dt, x, air, imu)
        for c in due:
            c.take(now)

    def step(self, k: int, u: np.ndarray) -> ExitStatus:
        """The world and sensor moments of control step ``k`` under command ``u``; the truth's status after it
        (a status other than complete ends the flight here)."""
        stops = self.begin(k, u)
        # world: physics substeps under the wind's force, stopping where a sensor samples
        self.world.step(u, self.hook, stops=stops, at=self.sample)
        return self.end(k, self.world.state())

    def begin(self, k: int, u: np.ndarray) -> list[int]:
        """Control step ``k`` starts under command ``u``: the physics steps inside it at which a sensor samples."""
        self.commands[k] = u
        end = (k + 1) * self.substeps
        inner, first = self.inner, self.next_inner
        while self.next_inner < len(inner) and inner[self.next_inner] < end:
            self.next_inner += 1
        return inner[first:self.next_inner]

    def end(self, k: int, x: np.ndarray, clear: bool = False) -> ExitStatus:
        """Control step ``k`` has been flown to the truth state ``x``: the truth's check (unless the world has
        found nothing to look at, ``clear``) and the sensors that sample at the step's end; the truth's status."""
        self.states[k + 1] = x
        x = self.states[k + 1]
        if clear:
            self.status = ExitStatus.COMPLETE
        else:
            self.status, self.event_time_s, self.detail = _truth_check(self.world, self.states[k], x, k * self.dt,
                                                                       self.dt, self.height)
        self.sample((k + 1) * self.substeps, x)  # sensors: those that sample at the end of this step
        if self.status is not ExitStatus.COMPLETE:
            self.n = k + 1
        return self.status

    def abort(self, k: int, detail: str) -> ExitStatus:
        """End the flight after control step ``k``: its controller has no usable estimate (``ExitStatus.ABORTED``)."""
        self.status, self.event_time_s, self.detail = ExitStatus.ABORTED, (k + 1) * self.dt, detail
        self.n = k + 1
        return self.status

    def arrivals(self, k: int) -> list:
        """The readings ``(name, z, sample_time_s)`` delivered after control step ``k``, oldest first (one
        instant's in the order of the sensors)."""
        now = [r for c in self.channels for r in c.arrivals(k)]
        if len(now) > 1:
            now.sort(key=lambda r: r[2])
        return now

    def result(self) -> tuple[TruthRecord, dict[str, SensorRecord]]:
        """The truth flown and each sensor's delivered readings."""
        n, substeps = self.n, self.substeps
        time_s = np.arange(n + 1) * self.dt
        if self.air is not None:  # streamed: filled as the flight went
            force, gust_at_steps = self.hook.control_step_forces(n, substeps), self.air.gust_at_control_steps(n)
        elif self.gust is not None:
            force = self.hook.force_xz[: n * substeps].reshape(n, substeps, 2).mean(axis=1)
            gust_at_steps = self.gust[::substeps][: n + 1]
        else:
            force, gust_at_steps = np.zeros((n, 2)), np.zeros((n + 1, 2))
        vortex = None
        if self.rotors is not None and self.rotors.inflow:
            vortex = self.rotors.vortex_ring_steps / (n * substeps) if n else 0.0
        truth = TruthRecord(time_s=time_s, state=self.states[: n + 1], command=self.commands[:n], status=self.status,
                            gust=gust_at_steps, wind_force=force, event_time_s=self.event_time_s,
                            status_detail=self.detail, state_names=self.world.state_names,
                            command_names=self.world.command_names, vortex_ring_fraction=vortex)
        return truth, {c.sensor.name: c.record() for c in self.channels}


def _world(config: ScenarioConfig, sensors: list, model=None) -> TruthWorld:
    """A vehicle's MuJoCo world for a flight with ``sensors``, at the configured initial state (``model``: the
    compiled model of another vehicle of the population to share)."""
    world = TruthWorld(config.vehicle, config.timing, imu=any(s.needs_imu for s in sensors), model=model)
    world.averaging_imu = any(s.needs_imu and s.averaging for s in sensors)
    world.reset(config.initial_state.as_array())
    return world


def _wind(config: ScenarioConfig, seed: int, n: int, world: TruthWorld, flights: int = 1):
    """``(gust, wind_xz, hook, air)`` of an ``n``-step flight in the wind of ``seed``: the gusts (``gust_record``)
    and the world-frame wind at each physics step, the hook on ``world`` (the drag and the rotors' effects,
    ``rotor_aero``), and a streamed wind's source (``StreamedAir``, which replaces the first two: None). In calm air
    all but the hook are None, and so is the hook unless a rotor effect is on. ``flights``: how many vehicles fly
    such a flight in this process (the hook's substeps are compiled when they are worth it)."""
    rotors = rotor_aero(world, config.vehicle, air_density_kgpm3=config.wind.air_density_kgpm3)
    if _calm(config):  # calm air: without the rotors' effects no hook, MuJoCo steps a control step at a time
        return None, None, rotors, None
    w = config.wind
    forces = {"air_density_kgpm3": w.air_density_kgpm3, "cda_x_m2": w.cda_x_m2, "cda_z_m2": w.cda_z_m2,
            "cop_offset_m": w.cop_offset_m, "rotors": rotors,
            "compiled": substeps.worth_compiling(flights * n * world.substeps)}
    if w.streamed:  # drawn as the flight goes: nothing per physics step is kept for the whole flight
        air = StreamedAir(config, seed, n)
        return None, None, WindForce(world, air, **forces), air
    gust = gust_record(config, seed, n)
    wind_xz = gust_to_world_wind(gust, mean_wind_x_mps=w.mean_wind_mps)  # world [x, z] at each physics step
    return gust, wind_xz, WindForce(world, wind_xz, **forces), None


def _truth_check(world: TruthWorld, before: np.ndarray, after: np.ndarray, t_s: float, dt_s: float, h: int):
    """Status after the control step from ``t_s`` (state ``before``) to ``t_s + dt_s`` (``after``)."""
    warnings = world.warnings()
    if warnings:
        counts = ", ".join(f"{name} x{count}" for name, count in warnings.items())
        return (ExitStatus.UNSTABLE, t_s + dt_s,
                f"MuJoCo reported an unstable simulation ({counts}) by t = {t_s + dt_s:.3f} s")
    if not np.isfinite(after).all():
        return ExitStatus.NONFINITE, t_s + dt_s, f"the truth state is not finite at t = {t_s + dt_s:.3f} s"
    if after[h] <= 0.0:
        # touchdown between the two states, linearly interpolated on h
        t_hit = t_s + dt_s * before[h] / (before[h] - after[h]) if before[h] > 0 else t_s
        return (ExitStatus.CRASHED, t_hit,
                f"the vehicle reached the ground (h = 0) at t = {t_hit:.2f} s, descending at "
                f"{-world.world_velocity()[1]:.1f} m/s")
    return ExitStatus.COMPLETE, None, ""


def population(config: ScenarioConfig, seed: int, n: int, count: int) -> list[Vehicle]:
    """``count`` vehicles for an ``n``-step flight in the wind of ``seed``: one compiled ``MjModel``, an ``MjData``
    each, the same gusts and each its own sensors with their own copies of the seed's streams, so that every
    vehicle flies as it would fly alone."""
    sensors = [sensors_of(config) for _ in range(count)]
    first = _world(config, sensors[0])
    worlds = [first] + [_world(config, own, first.model) for own in sensors[1:]]
    gust, wind_xz, hook, air = _wind(config, seed, n, first, count)
    vehicles = []
    for i, world in enumerate(worlds):
        own = hook
        if hook is not None and i:  # the siblings share the wind and the model's indices, each its own force
            own = hook.sibling(world)
        vehicles.append(Vehicle(config, seed, n, world, sensors[i], gust, wind_xz, own, air))
    return vehicles


def seed_population(config: ScenarioConfig, seeds, n: int) -> list[Vehicle]:
    """One vehicle per seed of ``seeds`` for an ``n``-step flight, each in the wind of its seed with its own sensors
    and that seed's streams, all on one compiled ``MjModel``: vehicle i flies as ``population(config, seeds[i], n,
    1)[0]`` would."""
    sensors = [sensors_of(config) for _ in seeds]
    first = _world(config, sensors[0])
    worlds = [first] + [_world(config, own, first.model) for own in sensors[1:]]
    return [Vehicle(config, seed, n, world, own, *_wind(config, seed, n, world, len(seeds)))
            for seed, world, own in zip(seeds, worlds, sensors)]


class RecordedVehicle:
    """A flight already flown, played back through the loop: its commands and truth as they were, each sensor's
    readings delivered after the control step they were delivered after then (``FlightRecord.arrivals``). Its
    command is the recorded one, whatever a controller asks."""

    def __init__(self, flight: FlightRecord):
        truth = self.truth = flight.truth
        self.flight = flight
        self.planned = self.n = truth.n_steps
        self.states, self.commands = truth.state, truth.command
        self._arrivals = flight.arrivals
        self.status = ExitStatus.COMPLETE

    def step(self, k: int, u: np.ndarray) -> ExitStatus:
        """The status after step ``k``: the record's own at its last step."""
        if k + 1 == self.n:
            self.status = self.truth.status
        return self.status

    def abort(self, k: int, detail: str) -> ExitStatus:
        raise RuntimeError("a recorded flight cannot be steered: its commands never read an estimate")

    def arrivals(self, k: int) -> list:
        return self._arrivals[k]

    def result(self) -> tuple[TruthRecord, dict[str, SensorRecord]]:
        return self.truth, self.flight.sensors


class Fleet:
    """The world and sensor moments of a population's vehicles (``population``, ``seed_population``) flown side by
    side: their physics substeps in one compiled call per run between sensor samples (``quadsim.world.fleet``),
    each vehicle's sensors and truth check as ``Vehicle.step`` takes them; each flies as it would alone, bit for
    bit. ``of`` gives None for vehicles that cannot (``quadsim.world.fleet.WorldFleet.of``, or sensors sampling at
    different physics steps)."""

    def __init__(self, vehicles: list[Vehicle], worlds):
        self.vehicles, self.worlds = vehicles, worlds
        self.commands = np.zeros((len(vehicles), 2))
        self._flying, self._rows = None, None

    @classmethod
    def of(cls, vehicles) -> Fleet | None:
        if not vehicles or not all(type(v) is Vehicle for v in vehicles):
            return None
        if any(v.inner != vehicles[0].inner or v.substeps != vehicles[0].substeps for v in vehicles):
            return None
        worlds = WorldFleet.of([v.world for v in vehicles], [v.hook for v in vehicles])
        return None if worlds is None else cls(vehicles, worlds)

    def step(self, k: int, commands, flying: list[int]) -> list[int]:
        """Control step ``k`` of the vehicles ``flying`` under ``commands`` (row or item i vehicle i's); the
        vehicles whose flight ends with it."""
        if flying is not self._flying:  # the loop's list changes only when a vehicle stops
            self._flying, self._rows = flying, np.array(flying, dtype=np.int64)
        rows, vehicles, worlds = self._rows, self.vehicles, self.worlds
        if not isinstance(commands, np.ndarray):
            for i in flying:
                self.commands[i] = commands[i]
            commands = self.commands
        stops = []
        for i in flying:
            stops = vehicles[i].begin(k, commands[i])
        j, first = k * vehicles[flying[0]].substeps, True
        for stop in stops:  # the same for every vehicle
            worlds.step(rows, commands, j, stop, first)
            j, first = stop, False
            for i in flying:
                vehicles[i].sample(stop)
        worlds.step(rows, commands, j, (k + 1) * vehicles[flying[0]].substeps, first)
        worlds.end(rows)
        states, flags = worlds.states, worlds.flags.tolist()
        return [i for i in flying
                if vehicles[i].end(k, states[i], flags[i] == CLEAR) is not ExitStatus.COMPLETE]
