"""Filter-parameter files (``configs/filters/*.yaml``, ``--params``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from estimators import FilterParams
from estimators.wind import SETTINGS, WindModel
from quadsim.config.errors import ConfigError, require

#: (file key, ``estimators.FilterParams`` field). Each field's check there depends only on that field and the state
#: size, so applying them one at a time tells which key a rejected value came from.
_FILTER_FIELDS = (("q", "Q"), ("r", "R"), ("x0", "x0"), ("p0", "P0"), ("alpha", "alpha"), ("beta", "beta"),
                  ("kappa", "kappa"), ("n_particles", "n_particles"), ("resampling", "resampling"),
                  ("resample_threshold", "resample_threshold"), ("bandwidth_scale", "bandwidth_scale"))
MAX_PARTICLES = 10**7  # 480 MB for each copy of the particle states (6 float64 each)


@dataclass(frozen=True)
class FilterParamsFile:
    """A ``--params`` file: diagonals of Q (6) and R (2) per filter step, and the filter-specific options.
    ``model`` sets the wind filters' model (``estimators.wind.SETTINGS``): the mismatch between what they assume
    and the scenario's truth (the defaults are the scenario's values).

    Keys left out take the run's defaults (``quadsim.filters.default_filter_params``). ``filter`` names the
    filter the values were tuned for; the run warns when it differs. Every value is checked when the file is read,
    as ``estimators.FilterParams`` would check it, and ``n_particles`` is at most 10^7.
    """

    filter: str | None = None
    q: tuple[float, ...] | None = None
    r: tuple[float, ...] | None = None
    x0: tuple[float, ...] | None = None
    p0: tuple[float, ...] | None = None  # diagonal of P0
    alpha: float | None = None
    beta: float | None = None
    kappa: float | None = None
    n_particles: int | None = None
    resampling: str | None = None
    resample_threshold: float | None = None
    bandwidth_scale: float | None = None  # the regularised PF's kernel bandwidth, a multiple of the optimal one
    # the wind filters' model settings (estimators.wind.SETTINGS): what their model assumes, e.g. cda_x_m2: 0.04,
    # gust_sigma_scale: [1.0, 1.0], gust_model: dryden
    model: dict[str, Any] | None = None
    source: str = field(default="<defaults>", compare=False)

    def __post_init__(self):
        for key, n in (("q", 6), ("r", 2), ("x0", 6), ("p0", 6)):
            value = getattr(self, key)
            require(value is None or len(value) == n, key, value, f"must list {n} numbers")
        require(self.n_particles is None or self.n_particles <= MAX_PARTICLES, "n_particles", self.n_particles,
                f"must be at most {MAX_PARTICLES:.0e} (each copy of the particles would take "
                f"{48 * (self.n_particles or 0) / 1e9:.3g} GB)")
        if self.model is not None:
            for key, value in self.model.items():
                require(key in SETTINGS, f"model.{key}", value,
                        f"is not a model setting (known: {', '.join(SETTINGS)})")
            try:
                WindModel().with_settings(self.model)
            except ValueError as err:
                raise ConfigError("model", dict(self.model), str(err)) from None
        # Checked when the file is read, before any work, rather than when a run applies the file to its defaults.
        self.apply(FilterParams(Q=[[1.0 if i == j else 0.0 for j in range(6)] for i in range(6)],
                                R=[[1.0, 0.0], [0.0, 1.0]]))

    def apply(self, defaults):
        """``defaults`` (an ``estimators.FilterParams``) with this file's values in place; a ConfigError names the
        key of a value FilterParams rejects."""
        import numpy as np

        params = defaults
        for key, name in _FILTER_FIELDS:
            value = getattr(self, key)
            if value is None:
                continue
            if key in ("q", "r", "p0"):
                if not all(v > 0 for v in value):
                    raise ConfigError(key, list(value), "must hold positive variances (the covariance must be "
                                      "positive definite)", self.source)
                value = np.diag(value)
            try:
                params = params.replace(**{name: value})
            except ValueError as err:  # one field at a time: the key is known, the text is only the reason
                raise ConfigError(key, getattr(self, key), str(err), self.source) from None
        if self.model:
            try:
                params = params.replace(model_settings={**params.model_settings, **self.model})
            except ValueError as err:
                raise ConfigError("model", dict(self.model), str(err), self.source) from None
        return params
