"""References a closed-loop controller tracks: where the vehicle should be at time t, and how it should be moving.

Each reference's ``at(t_s)`` gives a :class:`Sample` in world coordinates ``[p_n, h]`` (north, up): position (m),
velocity (m/s) and acceleration (m/s^2). The controllers use the velocity and acceleration as feed-forward.
``REFERENCES`` maps each kind's name (the scenario's ``control.reference.kind``) to its class; every parameter is
a dataclass field with a default, and the position parameters default to the scenario's initial state.
"""

from __future__ import annotations

import functools

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Sample:
    """The reference at one instant, each ``(2,)`` ``[north, up]``."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


_ZERO = np.zeros(2)
_ZERO.setflags(write=False)


@dataclass(frozen=True)
class Hold:
    """Hold a setpoint: stay at ``(p_n_m, h_m)``."""

    p_n_m: float = 0.0
    h_m: float = 10.0

    def at(self, t_s: float) -> Sample:
        return self._sample

    @functools.cached_property
    def _sample(self) -> Sample:
        """The one sample of a hold (read-only: every step shares it)."""
        position = np.array([self.p_n_m, self.h_m])
        position.setflags(write=False)
        return Sample(position, _ZERO, _ZERO)


@dataclass(frozen=True)
class Step:
    """Hold ``(p_n_m, h_m)``, then from ``t_step_s`` on hold it moved by ``(dp_n_m, dh_m)`` (a jump of the setpoint,
    no feed-forward: how fast the vehicle gets there is the controller's own step response)."""

    p_n_m: float = 0.0
    h_m: float = 10.0
    dp_n_m: float = 1.0
    dh_m: float = 0.0
    t_step_s: float = 1.0

    def at(self, t_s: float) -> Sample:
        moved = t_s >= self.t_step_s
        return Sample(np.array([self.p_n_m + self.dp_n_m * moved, self.h_m + self.dh_m * moved]), _ZERO, _ZERO)


@dataclass(frozen=True)
class Figure8:
    """A figure-8 in the north-up plane about ``(p_n_m, h_m)``: ``p_n = p_n_m + A sin(w t)``,
    ``h = h_m + B sin(2 w t)``; the defaults A = 1.25 m, B = 0.75 m, w = 1 rad/s are the Neural-Fly wind-tunnel
    trajectory's."""

    p_n_m: float = 0.0
    h_m: float = 10.0
    a_m: float = 1.25
    b_m: float = 0.75
    omega_rps: float = 1.0

    def at(self, t_s: float) -> Sample:
        w, a, b = self.omega_rps, self.a_m, self.b_m
        s1, c1, s2, c2 = math.sin(w * t_s), math.cos(w * t_s), math.sin(2 * w * t_s), math.cos(2 * w * t_s)
        return Sample(np.array([self.p_n_m + a * s1, self.h_m + b * s2]),
                      np.array([a * w * c1, 2 * b * w * c2]),
                      np.array([-a * w * w * s1, -4 * b * w * w * s2]))


REFERENCES: dict[str, type] = {"hold": Hold, "step": Step, "figure8": Figure8}
