"""Compiled kernels (numba) for the particle filters' steps, and the plain-numpy helpers they need.

The bootstrap PF's predict is the quadrotor's RK4 step and the process noise, for every particle. In numpy both
are memory-bound chains of whole-array operations (~130 for the RK4 step); the kernels do the same arithmetic in
one pass each, with the same operations in the same order, so the same numbers.

* ``compiler``: numba, when it is there (``AVAILABLE``; ``QUADSIM_NO_NUMBA=1`` turns the kernels off);
* ``normals``: the process-noise stream (``noise_stream``, SFC64) and its normals drawn by numpy's own ziggurat
  (``fill_normals``, ``normals``, ``live_state``), bit for bit;
* ``rk4``: the quadrotor's RK4 stage and step (one copy), ``quadrotor_step`` (the step plus ``noise * q_std``,
  particle by particle: ``estimators.model._rk4_step_rows`` bit for bit), ``quadrotor_step_each`` (states under
  inputs of their own: a population of flights) and ``half_angle_tangents``;
* ``moments``: ``weighted_moments``, the weighted mean and covariance of a six-state cloud (to rounding);
* ``gather``: ``systematic_gather``, systematic resampling and the gather of the resampled cloud in one pass;
* ``rbpf``: the Rao-Blackwellised filter's predict and linear update (``rbpf_quadrotor_predict``,
  ``rbpf_linear_update``; the numpy path's numbers to rounding).

Without numba (``AVAILABLE`` False) each kernel is None and the filters run the numpy path, which stays the
tested reference.
"""

from __future__ import annotations

from .compiler import AVAILABLE
from .gather import systematic_gather
from .moments import weighted_moments
from .normals import fill_normals, live_state, noise_stream, normals
from .rbpf import rbpf_linear_update, rbpf_quadrotor_predict
from .rk4 import half_angle_tangents, quadrotor_step, quadrotor_step_each

__all__ = ["AVAILABLE", "fill_normals", "half_angle_tangents", "live_state", "noise_stream", "normals",
           "quadrotor_step", "quadrotor_step_each", "rbpf_linear_update", "rbpf_quadrotor_predict", "systematic_gather",
           "weighted_moments"]
