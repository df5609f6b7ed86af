"""The oracle: a "filter" that knows the true state. Flown with a closed-loop controller it is the ceiling every
estimator is judged against (the vehicle flies on the truth itself).

The trial gives every filter that ``ReadsTruth`` (``estimators.capabilities``) the true state of each step before its predict and
update (``EstimatorRun.step``); the oracle's estimate is that state, its covariance a negligible 1e-12 on each
state (zero error, kept positive definite so that the scores and statuses stay defined), and its innovation the
position reading against the truth with the sensor's own covariance, so its NIS is the sensor's.
"""

from __future__ import annotations

import numpy as np

from estimators.capabilities import ReadsTruth
from estimators.model import STATE_NAMES
from quadsim.filters.entries import FilterEntry
from quadsim.registry import FILTERS

#: the oracle's stated variance of each state (its error is zero)
ORACLE_VARIANCE = 1e-12


class Oracle(ReadsTruth):
    """The true vehicle state as the estimate (set through ``truth`` by the trial)."""

    state_names = STATE_NAMES

    def __init__(self, params, model):
        self.x = np.array(params.x0, dtype=float)
        self.P = ORACLE_VARIANCE * np.eye(len(STATE_NAMES))
        self.y, self.S = np.full(2, np.nan), np.full((2, 2), np.nan)

    @property
    def truth(self) -> np.ndarray:
        return self.x

    @truth.setter
    def truth(self, state: np.ndarray) -> None:
        self.x = np.array(state, dtype=float)

    def predict(self, u: np.ndarray) -> None:
        pass  # the truth arrives with each step

    def update(self, measurement) -> None:
        self.y = measurement.z - measurement.model.h(self.x)
        self.S = np.array(measurement.R)


FILTERS.register("oracle", FilterEntry(
    "oracle", lambda p, m, rng: Oracle(p, m), tunable=(), colour=(240, 228, 66), estimator=False,
    description="the true state: the ceiling of closed-loop flight"))
