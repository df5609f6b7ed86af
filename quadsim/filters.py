"""The filter registry's entries: how to build a filter, a population of it, what can be tuned, how it looks.

A filter is any class with the interface of ``estimators.base.Filter`` built as ``cls(params, model)`` or
``cls(params, model, rng)``; ``FilterEntry.of`` wraps such a class, so a user's filter needs no quadsim code::

    python -m quadsim.run --filter examples.cv_filter:ConstantVelocityKF

The package's own filters are registered at the bottom of this module. An installed package registers its own
under the entry-point group ``quadsim.filters`` (the entry point names a class or a ``FilterEntry``).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from estimators import (EKF, UKF, FilterParams, Measurement, ParticleFilter, ParticlePopulation,
                        RegularisedParticleFilter, RegularisedParticlePopulation, position_measurement)
from estimators.batched import BatchedEKF, BatchedUKF, run_population
from quadsim.registry import FILTERS


@dataclass(frozen=True)
class Tunable:
    """One block of a filter's search space: ``size`` numbers, each searched within ``bounds`` (a ``--tuning``
    file overrides the bounds under ``name``); ``get(params) -> (size,)`` reads them, ``put(params, values)``
    returns new params with them."""

    name: str
    bounds: tuple[float, float]
    size: Callable[[FilterParams], int]
    get: Callable[[FilterParams], np.ndarray]
    put: Callable[[FilterParams, np.ndarray], FilterParams]


def _diagonal(attribute: str) -> Tunable:
    return Tunable(f"log10_{attribute.lower()}", (-20.0, 1.0) if attribute == "Q" else (-4.0, 1.0),
                   size=lambda p: getattr(p, attribute).shape[0],
                   get=lambda p: np.log10(np.diag(getattr(p, attribute))),
                   put=lambda p, v: p.replace(**{attribute: np.diag(10.0 ** np.asarray(v, dtype=float))}))


def _scalar(name: str, bounds: tuple[float, float]) -> Tunable:
    return Tunable(name, bounds, size=lambda p: 1, get=lambda p: np.array([getattr(p, name)]),
                   put=lambda p, v: p.replace(**{name: float(v[0])}))


#: log10 of the diagonals of Q and R: what every FilterParams-driven filter can tune (the paper's q1..q6, r1, r2)
NOISE = (_diagonal("Q"), _diagonal("R"))
#: the UKF's sigma-point scaling (van der Merwe)
SIGMA_POINTS = (_scalar("alpha", (0.01, 1.0)), _scalar("beta", (0.0, 4.0)), _scalar("kappa", (-3.0, 3.0)))
#: the regularised PF's kernel bandwidth, a multiple of the optimal one (0: the bootstrap filter)
BANDWIDTH = (_scalar("bandwidth_scale", (0.0, 2.0)),)


@dataclass(frozen=True)
class FilterEntry:
    """What the commands need to know about one filter.

    build(params, model, rng) -> a filter; ``rng`` is the filter's own random stream (ignored by deterministic
        filters).
    population(candidates, model, commands, measurements, rng) -> (P, n_steps, n) posterior estimates of a whole
        GA population on fixed data in one pass, or None (tuning then runs the candidates one at a time).
    tunable : the search space of ``quadsim.tune``.
    colour : RGB of its traces in the recording (None: one is derived from the name). The package's filters use
        Okabe-Ito colours (orange, sky blue, reddish purple, bluish green), told apart on a dark background and
        with the common colour-vision deficiencies.
    particles : whether it uses ``n_particles``, ``resampling`` and ``resample_threshold`` of its params
        (tuning then keeps the particle count fixed and writes them to the params file).
    estimator : False for an entry that does not estimate (the oracle, which is given the true state): it is left
        out of ``estimator_names``, what "all filters" means.
    """

    name: str
    build: Callable[[FilterParams, Any, np.random.Generator], Any]
    population: Callable[..., np.ndarray] | None = None
    tunable: tuple[Tunable, ...] = NOISE
    colour: tuple[int, int, int] | None = None
    particles: bool = False
    description: str = ""
    estimator: bool = True

    @classmethod
    def of(cls, name: str, obj: Any) -> "FilterEntry":
        """``obj`` as an entry: an entry as it is, or a filter class built as ``cls(params, model[, rng])``."""
        if isinstance(obj, FilterEntry):
            return obj
        if not callable(obj):
            raise TypeError(f"{name} is neither a FilterEntry nor a filter class")
        try:
            takes_rng = len(inspect.signature(obj).parameters) >= 3
        except (TypeError, ValueError):
            takes_rng = False
        build = (lambda p, m, rng: obj(p, m, rng)) if takes_rng else (lambda p, m, rng: obj(p, m))
        doc = (inspect.getdoc(obj) or "").split("\n")[0]
        return cls(name=name, build=build, description=doc)

    def run_population(self, candidates: Sequence[FilterParams], model: Any, commands: np.ndarray,
                       measurements: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(P, n_steps, n) posterior estimates of every candidate: the batched pass when the entry has one,
        otherwise each candidate built and run in turn, from a copy of ``rng`` (common random numbers); a
        candidate that breaks down is NaN from there on."""
        if self.population is not None:
            return self.population(candidates, model, commands, measurements, rng)
        rows = []
        for params in candidates:
            f = self.build(params, model, _copy(rng))
            position = position_measurement(params.R)  # the candidate's own R, as the batched forms read a bare z
            est = np.full((len(commands), np.asarray(f.x).size), np.nan)
            with np.errstate(all="ignore"):
                for k, (u, z) in enumerate(zip(commands, measurements)):
                    try:
                        f.predict(u)
                        f.update(Measurement((k + 1) * model.dt_s, z, position))
                    except Exception:  # a breakdown ends that candidate (NaN from there), as in a trial
                        break
                    est[k] = f.x
            rows.append(est)
        return np.stack(rows)


def _copy(rng: np.random.Generator) -> np.random.Generator:
    g = np.random.Generator(type(rng.bit_generator)())
    g.bit_generator.state = rng.bit_generator.state
    return g


def _batched(kind: type):
    def population(candidates, model, commands, measurements, rng):
        return run_population(kind, candidates, model, commands, measurements, seed=rng)
    return population


def resolve(name: str) -> FilterEntry:
    """The entry for a registered name (a class an installed package registered becomes one) or a
    ``module:attribute``; ``registry.UnknownName`` otherwise."""
    return FilterEntry.of(name, FILTERS.resolve(name))


def estimator_names() -> tuple[str, ...]:
    """The registered filters that estimate, in registration order: every one but the oracle."""
    return tuple(name for name in FILTERS.names() if resolve(name).estimator)


def filter_option(value: str) -> str:
    """argparse type of a filter option: a registered name or a loadable ``module:attribute``, else one line."""
    import argparse

    try:
        resolve(value)
    except (ValueError, TypeError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return value


FILTERS.register("ekf", FilterEntry(
    "ekf", lambda p, m, rng: EKF(p, m), _batched(BatchedEKF), colour=(230, 159, 0),
    description="extended Kalman filter (filterpy; RK4 mean, 4th-order Taylor transition)"))
FILTERS.register("ukf", FilterEntry(
    "ukf", lambda p, m, rng: UKF(p, m), _batched(BatchedUKF), tunable=NOISE + SIGMA_POINTS, colour=(86, 180, 233),
    description="unscented Kalman filter (filterpy; Merwe sigma points)"))
FILTERS.register("pf", FilterEntry(
    "pf", lambda p, m, rng: ParticleFilter(p, m, rng), _batched(ParticlePopulation), colour=(204, 121, 167),
    particles=True,
    description="bootstrap particle filter (vectorised over particles)"))
FILTERS.register("rpf", FilterEntry(
    "rpf", lambda p, m, rng: RegularisedParticleFilter(p, m, rng), _batched(RegularisedParticlePopulation),
    tunable=NOISE + BANDWIDTH, colour=(0, 158, 115), particles=True,
    description="regularised particle filter (Gaussian kernel jitter after each resampling)"))


# Rao-Blackwellised PF (estimators.rbpf): particles on the pitch pair, a Kalman filter per particle on the rest
from estimators.rbpf import RaoBlackwellisedParticleFilter, RaoBlackwellisedPopulation  # noqa: E402

FILTERS.register("rbpf", FilterEntry(
    "rbpf", lambda p, m, rng: RaoBlackwellisedParticleFilter(p, m, rng), _batched(RaoBlackwellisedPopulation),
    colour=(240, 228, 66), particles=True,
    description="Rao-Blackwellised particle filter (particles on pitch, a Kalman filter per particle on the rest)"))
