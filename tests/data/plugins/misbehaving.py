"""Plug-in filters that misbehave, each one way, loaded by ``module:attribute`` as a user's would be
(``tests.data.plugins.misbehaving:ShortState``). Each is the example constant-velocity filter (four states) with
one fault."""

import os
import signal

import numpy as np

from examples.cv_filter import ConstantVelocityKF


class ShortState(ConstantVelocityKF):
    """x has four entries, state_names names six."""

    def __init__(self, params, model):
        super().__init__(params, model)
        self.state_names = ("p_n", "h", "u", "w", "theta", "q")


class ExitsInPredict(ConstantVelocityKF):
    """Its predict calls sys.exit(0) at its fifth step."""

    def predict(self, u):
        self.k = getattr(self, "k", 0) + 1
        if self.k == 5:
            raise SystemExit(0)
        super().predict(u)


class InterruptsInUpdate(ConstantVelocityKF):
    """Raises KeyboardInterrupt of its own (no Ctrl-C behind it) at its third update."""

    def update(self, measurement):
        self.k = getattr(self, "k", 0) + 1
        if self.k == 3:
            raise KeyboardInterrupt
        super().update(measurement)


class CtrlCInPredict(ConstantVelocityKF):
    """The user presses Ctrl-C while its predict runs: SIGINT to this process at its third step."""

    def predict(self, u):
        self.k = getattr(self, "k", 0) + 1
        if self.k == 3:
            os.kill(os.getpid(), signal.SIGINT)
        super().predict(u)


class NaNEstimate(ConstantVelocityKF):
    """Its estimate becomes NaN after its tenth update (from t = 0.10 s at 10 ms steps)."""

    def update(self, measurement):
        super().update(measurement)
        self.k = getattr(self, "k", 0) + 1
        if self.k >= 10:
            self.x = np.full(4, np.nan)


class ShrinksMidRun(ConstantVelocityKF):
    """Its x loses an entry at its twentieth update."""

    def update(self, measurement):
        super().update(measurement)
        self.k = getattr(self, "k", 0) + 1
        if self.k == 20:
            self.x = self.x[:3]


def ReturnsNone(params, model):
    """A function that was meant to build a filter and returns None."""
    return None


class MissingUpdate:
    """Everything but update."""

    state_names = ("p_n", "h")

    def __init__(self, params, model):
        self.x, self.P = params.x0[:2].copy(), np.eye(2)
        self.y, self.S = np.zeros(2), np.eye(2)

    def predict(self, u):
        pass


class NaNStart(ConstantVelocityKF):
    """Its initial P is not finite."""

    def __init__(self, params, model):
        super().__init__(params, model)
        self.P = np.full((4, 4), np.nan)


class TurnsComplex(ConstantVelocityKF):
    """Its estimate becomes complex at its fifth update (a square root of a negative number, say)."""

    def update(self, measurement):
        super().update(measurement)
        self.k = getattr(self, "k", 0) + 1
        if self.k == 5:
            self.x = self.x + 0j
