"""The sensor moment of the loop for one vehicle: each sensor's channel through a flight (``SensorChannel``)."""

from __future__ import annotations

import numpy as np

from quadsim.seeding import stream
from quadsim.world.sensors import NOISE_CHUNK, Sample, Sensor, SensorRecord


def _sensor_stream(seed: int, name: str) -> np.random.Generator:
    # the paper's position fix keeps the stream it always had ("sensor"); every other sensor gets its own
    return stream(seed, "sensor" if name == "position" else f"sensor/{name}")


class SensorChannel:
    """One sensor through one flight: its sample steps and times, when each reading is delivered, which are lost,
    its noise, and the readings taken so far. A sensor samples at its ``sample_steps`` and draws its noise from
    its ``noise_source``, fed from the seed's stream of its name."""

    def __init__(self, sensor: Sensor, seed: int, n: int, substeps: int, dt_s: float, physics_step_s: float):
        self.sensor = s = sensor
        self.rng = _sensor_stream(seed, s.name)
        steps = s.sample_steps(n * substeps, physics_step_s)
        self.steps = steps.tolist()
        # sample times on the truth's grid: a sample at the end of control step k is at exactly truth.time_s[k + 1]
        self.times = ((steps // substeps) * dt_s + (steps % substeps) * physics_step_s).tolist()
        latency = float(s.latency_s)
        taken_in = (steps - 1) // substeps  # the control step during which each sample is taken
        if latency > 0:
            # the first control step whose end (k + 1) dt is at or after t + latency
            due = np.ceil((np.asarray(self.times) + latency) / dt_s - 1e-9).astype(np.int64) - 1
            self.deliver = np.maximum(due, taken_in).tolist()
        else:
            self.deliver = taken_in.tolist()
        self.lost = s.dropped(np.asarray(self.times), stream(seed, f"sensor/{s.name}/dropout")).tolist()
        self.noise = s.noise_source(self.rng)
        self._buffer, self._used = np.empty((0, s.size)), 0
        self.needs_imu, self.needs_air = bool(s.needs_imu), bool(s.needs_air)
        self.i = 0  # the next sample
        count = len(self.steps)  # the kept readings, in the order taken: their values, times and delivery steps
        self.z, self.t, self.due = np.empty((count, s.size)), np.empty(count), np.empty(count, dtype=np.int64)
        self.kept = 0
        self.delivered = 0

    @property
    def next_step(self) -> int | None:
        return self.steps[self.i] if self.i < len(self.steps) else None

    def _next_noise(self) -> np.ndarray:
        if self._used == len(self._buffer):
            self._buffer, self._used = self.noise.take(NOISE_CHUNK), 0
        self._used += 1
        return self._buffer[self._used - 1]

    def take(self, sample: Sample) -> None:
        """The reading of the current sample (whose step has been reached), kept unless it is lost."""
        i = self.i
        self.i += 1
        z = self.sensor.read(sample, self._next_noise())
        if not self.lost[i]:
            j = self.kept
            self.z[j], self.t[j], self.due[j] = z, self.times[i], self.deliver[i]
            self.kept = j + 1

    def arrivals(self, k: int) -> list:
        """``(name, z, sample_time_s)`` of each reading delivered after control step ``k``, oldest first."""
        out = []
        while self.delivered < self.kept and self.due[self.delivered] <= k:
            j = self.delivered
            out.append((self.sensor.name, self.z[j], float(self.t[j])))
            self.delivered += 1
        return out

    def record(self) -> SensorRecord:
        """The readings delivered (those due after the flight's last step are not)."""
        k = self.delivered
        return SensorRecord(self.sensor.name, self.due[:k].copy(), self.t[:k].copy(), self.z[:k].copy())
