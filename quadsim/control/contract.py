"""The contract of a controller, what the loop reads of every one (a plug-in controller subclasses ``Controller``;
its registry entry ``entry(config)`` builds it), and the one capability a controller may declare."""

from __future__ import annotations

import abc

import numpy as np


class Controller(abc.ABC):
    """What decides the command of each control step.

    * ``command(t_s, estimate) -> (2,) [F, tau]`` (N, N m) for the control step starting at ``t_s``; ``estimate`` is
      the flying filter's vehicle state ``[p_n, h, u, w, theta, q]`` after its last update (None before the first
      one, and in open loop);
    * ``open_loop``: True when its commands never depend on the estimate. The trial then flies one vehicle, whose
      flight every filter estimates (identical data for every filter, fixed data for tuning); otherwise every
      filter flies its own vehicle on its own estimate;
    * ``reset()``: start a new flight (the trial calls it before every flight);
    * ``reference``: what it tracks (``quadsim.control.references``), or None;
    * ``saturation_fraction``: the fraction of its commands the rotors could not give as asked, or None when it
      does not count them;
    * ``Gains``: the dataclass of its gains when it is built with gains and a reference (``entry(config, gains=...,
      reference=...)``), else None (built as ``entry(config)``)."""

    open_loop: bool = False
    reference = None
    #: a controller built with gains declares their dataclass here: ``entry(config, gains=..., reference=...)``
    Gains: type | None = None

    @abc.abstractmethod
    def command(self, t_s: float, estimate: np.ndarray | None) -> np.ndarray:
        """The command ``[F, tau]`` of the control step starting at ``t_s``."""

    def reset(self) -> None:
        """Start a new flight (a controller without state of its own has nothing to do)."""

    @property
    def saturation_fraction(self) -> float | None:
        return None


class FeedsForwardDisturbance:
    """A controller capability: before each command it is given the flying filter's estimated drag acceleration
    ``[north, up]`` (m/s^2) in ``disturbance_accel`` (None when the filter gives none), to cancel it."""

    disturbance_accel: np.ndarray | None = None


class CommandsTogether(abc.ABC):
    """A controller capability: controllers of one class flying vehicles side by side give all their commands in
    one call (``together``), each the command its own ``command`` would give, bit for bit."""

    @classmethod
    @abc.abstractmethod
    def together(cls, controllers: list) -> Commands | None:
        """The commands of ``controllers`` (all of this class, each reset for the flight) in one call, or None
        when they cannot be given together (they differ in gains, reference or vehicle, or nothing compiles)."""


class Commands(abc.ABC):
    """The controller moment of a population of vehicles in one call (``CommandsTogether.together``)."""

    @abc.abstractmethod
    def commands(self, t_s: float, estimates: list, flying: list[int]) -> np.ndarray:
        """``(vehicles, 2)``: row i the command ``[F, tau]`` of vehicle i's controller for the control step starting
        at ``t_s`` on ``estimates[i]``, for the vehicles ``flying`` (the other rows are to be ignored); each
        controller's ``disturbance_accel`` is read as its ``command`` would read it."""

    @abc.abstractmethod
    def finish(self) -> None:
        """After the flight: each controller's own state and counts as its commands have left them."""
