"""What a sensor measures: measurement models and the measurements the filters fuse.

A ``Measurement(time_s, z, model)`` is one reading ``z`` ``(m,)`` of a sensor described by ``model``, a
``MeasurementModel``: its ``h(x)``, the reading expected in the vehicle state ``x``, its ``jacobian(x)``
(the EKF linearises with it) and ``R``, the noise covariance the filter assumes for it. A filter's
``update(measurement)`` uses the measurement's own model, so sensors of different sizes and kinds (position,
range, barometer, IMU) are fused by the same filters, each update with its own innovation ``y`` and ``S``
(so NIS is per sensor).

Measurement models act on the VEHICLE state ``x = [p_n, h, u, w, theta, q]`` (``estimators.model``'s
``STATE_NAMES``), whatever a filter's own state holds besides (gusts, biases): the filter hands them its
vehicle sub-state (``estimators.base.embed_measurement``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

#: Length of the vehicle state a measurement model acts on (``estimators.model.STATE_NAMES``).
N_VEHICLE = 6


def _as_spd(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a read-only float ``shape`` array, or ValueError if it is not symmetric positive definite."""
    M = np.array(value, dtype=float)
    if M.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be finite, got {M.tolist()}")
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * np.abs(M).max()):
        raise ValueError(f"{name} must be symmetric, got {M.tolist()}")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} must be positive definite; eigenvalues {np.linalg.eigvalsh(M).tolist()}") from None
    M.setflags(write=False)
    return M


def selected_rows(H: np.ndarray) -> np.ndarray | None:
    """Indices of the states that ``H`` picks when every row is a unit vector (the position sensor's
    [p_n, h]), so that ``H @ x`` is ``x[rows]`` (the same numbers: the other terms are exact zeros); None for
    any other H."""
    picks = (H == 1.0).sum(axis=1) == 1
    return np.argmax(H, axis=1) if np.all(picks) and np.count_nonzero(H) == H.shape[0] else None


@runtime_checkable
class MeasurementModel(Protocol):
    """A sensor as a filter sees it.

    name : what it measures (labels, logs).
    R : (m, m) the measurement-noise covariance the filter assumes.
    h(x) : the expected reading of vehicle states ``x`` ``(..., 6)``, batched over the leading axes, ``(..., m)``.
    jacobian(x) : ``dh/dx`` at one vehicle state ``x`` ``(6,)``, ``(m, 6)``.

    A model is immutable: a filter reads its R once and remembers the model by identity. A sensor whose noise
    changes from reading to reading gives each reading its own model.
    """

    name: str

    @property
    def R(self) -> np.ndarray: ...

    def h(self, x: np.ndarray) -> np.ndarray: ...

    def jacobian(self, x: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class LinearMeasurement:
    """A sensor that reads ``z = H x + v``, ``v ~ N(0, R)``: H ``(m, 6)``, R ``(m, m)`` (read-only copies).

    When every row of H picks one state (the position sensor), ``h`` indexes those states instead of
    multiplying: the same numbers as ``H @ x``. ``rows`` holds their indices then (None otherwise).
    """

    name: str
    H: np.ndarray
    R: np.ndarray
    #: a state of the filter's own that adds to every component of the reading when the filter carries one of that
    #: name (a barometer's drifting bias, ``b_baro``); a filter without it sees ``H x`` alone
    bias_state: str | None = None
    rows: np.ndarray | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        H = np.array(self.H, dtype=float)
        if H.ndim != 2 or H.shape[1] != N_VEHICLE or H.shape[0] == 0 or not np.all(np.isfinite(H)):
            raise ValueError(f"measurement {self.name!r}: H must be a finite (m, {N_VEHICLE}) matrix, got "
                             f"shape {H.shape}")
        H.setflags(write=False)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "R", _as_spd(f"measurement {self.name!r}: R", self.R, (H.shape[0],) * 2))
        rows = selected_rows(H)
        if rows is not None:
            rows.setflags(write=False)
        object.__setattr__(self, "rows", rows)

    @property
    def m(self) -> int:
        return self.H.shape[0]

    def h(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.rows is not None:
            return x.take(self.rows, axis=-1)
        return self.H @ x if x.ndim == 1 else x @ self.H.T

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return self.H


_POSITION_H = np.eye(2, N_VEHICLE)


def position_measurement(R) -> LinearMeasurement:
    """The position sensor, ``z = [p_n, h]`` (m) with noise covariance ``R`` (2, 2) (m^2)."""
    return LinearMeasurement("position", _POSITION_H, R)


@dataclass(frozen=True, eq=False)
class Measurement:
    """One reading ``z`` ``(m,)`` at ``time_s`` (s) of the sensor ``model``; ``z`` is a read-only copy."""

    time_s: float
    z: np.ndarray
    model: MeasurementModel

    def __post_init__(self) -> None:
        z = np.array(self.z, dtype=float)
        m = np.shape(self.model.R)[0]
        if z.shape != (m,):
            raise ValueError(f"measurement {self.model.name!r}: z must have shape ({m},) (the size of its R), "
                             f"got {z.shape}")
        z.setflags(write=False)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "time_s", float(self.time_s))

    @property
    def R(self) -> np.ndarray:
        """The noise covariance the filter assumes for this reading (its model's)."""
        return self.model.R
