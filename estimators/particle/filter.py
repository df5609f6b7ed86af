"""The single particle filters, bootstrap and regularised: each a population of one (``ParticlePopulation``,
``RegularisedParticlePopulation``) seen through the ``Filter`` interface, with its diagnostics."""

from __future__ import annotations

import numpy as np

from ..base import FilterParams, ProcessModel
from ..capabilities import ReportsParticles
from .population import ParticlePopulation
from .regularised import RegularisedParticlePopulation


class ParticleFilter(ReportsParticles):
    """Bootstrap particle filter (``estimators.particle``): a ``ParticlePopulation`` of one.

    Attributes besides the ``Filter`` interface: ``weights`` (N,) and ``particles`` (N, n), read-only views
    valid until the next step; ``ess`` of the last update (before resampling), ``resampled`` (whether the last
    update resampled), counters ``n_updates``, ``n_resamples``, ``n_degenerate_updates`` and
    ``n_underflow_updates``; ``rng`` (initial cloud), ``noise_rng`` (process noise) and ``resample_rng``
    (resampling draws).
    """

    name = "pf"

    def __init__(self, params: FilterParams, model: ProcessModel, rng: np.random.Generator, *,
                 compiled: bool | None = None):
        self._adopt(ParticlePopulation([params], model, rng, covariance=True, compiled=compiled), params, model,
                    rng)

    def _adopt(self, population: ParticlePopulation, params: FilterParams, model: ProcessModel,
               rng: np.random.Generator) -> None:
        """Wrap a population of one (this class's, or a subclass's own kind)."""
        self._pop = population
        self.model, self.params, self.rng = model, params, rng
        self.name = self._pop.name
        self.resample_rng, self.noise_rng = self._pop.resample_rngs[0], self._pop.noise_rng
        self.state_names, self.vehicle_index = self._pop.state_names, self._pop.vehicle_index
        self.default_measurement = self._pop.default_measurements[0]

    def predict(self, u: np.ndarray) -> None:
        self._pop.predict(u)

    def update(self, measurement) -> None:
        """Condition on a ``Measurement`` (or a bare position ``z``, read by ``default_measurement``)."""
        self._pop.update(measurement)

    x = property(lambda self: self._pop.x[0], doc="State estimate (n,).")
    P = property(lambda self: self._pop.P[0], doc="State covariance (n, n) of the weighted cloud.")
    x_prior = property(lambda self: self._pop.x_prior[0], doc="Mean (n,) of the predicted cloud of the last update.")
    P_prior = property(lambda self: self._pop.P_prior[0], doc="Covariance (n, n) of that predicted cloud.")
    y = property(lambda self: self._pop.y[0], doc="Innovation (m,) of the last update.")
    S = property(lambda self: self._pop.S[0], doc="Innovation covariance (m, m) of the last update.")
    ess = property(lambda self: float(self._pop.ess[0]), doc="Effective sample size of the last update.")
    resampled = property(lambda self: bool(self._pop.resampled[0]), doc="Whether the last update resampled.")
    n_updates = property(lambda self: int(self._pop.n_updates))
    n_resamples = property(lambda self: int(self._pop.n_resamples[0]))
    n_degenerate_updates = property(lambda self: int(self._pop.n_degenerate_updates[0]))
    n_underflow_updates = property(lambda self: int(self._pop.n_underflow_updates[0]))

    @property
    def weights(self) -> np.ndarray:
        """Normalised particle weights (N,), read-only."""
        v = self._pop.weights[0].view()
        v.setflags(write=False)
        return v

    @property
    def particles(self) -> np.ndarray:
        """Particles as an ``(N, n)`` view (state axis last), read-only."""
        return self._pop.particles(0)


class RegularisedParticleFilter(ParticleFilter):
    """The regularised particle filter (``estimators.particle.regularised``): a ``RegularisedParticlePopulation``
    of one; ``shrink`` False gives the plain kernel, which adds ``h^2 S`` to the covariance at every resampling.

    Attributes besides ``ParticleFilter``'s: ``kernel_rng`` (kernel draws), ``bandwidth`` (h) and
    ``n_kernel_fallbacks``.
    """

    name = "rpf"

    def __init__(self, params: FilterParams, model: ProcessModel, rng: np.random.Generator, *, shrink: bool = True,
                 compiled: bool | None = None):
        self._adopt(RegularisedParticlePopulation([params], model, rng, covariance=True, shrink=shrink,
                                                  compiled=compiled), params, model, rng)
        self.kernel_rng = self._pop.kernel_rngs[0]
        self.bandwidth = float(self._pop.bandwidth[0])

    n_kernel_fallbacks = property(lambda self: int(self._pop.n_kernel_fallbacks[0]),
                                  doc="Resamplings whose kernel took the prior cloud's covariance.")
