"""Open-loop commands: the paper's hover F = m g, tau = 0, and any fixed schedule of commands."""

from __future__ import annotations

from typing import Callable

import numpy as np

from estimators.model import QuadrotorParams
from quadsim.control.contract import Controller
from quadsim.registry import CONTROLLERS


class Schedule(Controller):
    """Commands from a function of time and step, ``fn(t_s, k) -> (2,)``: never from the estimate."""

    open_loop = True

    def __init__(self, fn: Callable[[float, int], np.ndarray], control_step_s: float):
        self._fn, self._dt = fn, control_step_s

    def command(self, t_s: float, estimate: np.ndarray | None = None) -> np.ndarray:
        k = int(round(t_s / self._dt))
        return np.asarray(self._fn(t_s, k), dtype=float)


@CONTROLLERS.register("open_loop")
class OpenLoopHover(Controller):
    """The paper's input: the hover thrust ``F = m g`` and no torque, whatever the vehicle does."""

    open_loop = True

    def __init__(self, config):
        v = config.vehicle
        self._u = QuadrotorParams(mass_kg=v.mass_kg, gravity_mps2=v.gravity_mps2,
                                  pitch_inertia_kgm2=v.pitch_inertia_kgm2).hover_input()

    def command(self, t_s: float, estimate: np.ndarray | None = None) -> np.ndarray:
        return self._u
