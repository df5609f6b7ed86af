"""The turbulence a scenario flies in and how the air pushes the vehicle."""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadsim.config.bounds import BOUNDS, _check_bounds
from quadsim.config.errors import _non_negative, _positive, require

_DIRECT_TURBULENCE = ("sigma_u_mps", "sigma_w_mps", "length_u_m", "length_w_m")


@dataclass(frozen=True)
class WindConfig:
    """Turbulence and how it pushes the vehicle (quadratic drag of the air speed, optionally a pitching moment;
    ``quadsim.world.aero``).

    ``model`` names a gust model of ``quadsim.registry.GUST_MODELS``; ``quadsim.wind.gust_model`` builds it.
    Parameters come from ``altitude_m`` and ``w20_mps`` (MIL-F-8785C low altitude) unless all four of
    ``sigma_u_mps, sigma_w_mps, length_u_m, length_w_m`` are given. ``airspeed_mps`` (V, the speed at which the
    frozen field passes) defaults to W20.

    Checked ranges (:data:`BOUNDS`): W20 0 to 120 m/s; air density 0.01 to 10 kg/m^3; each drag area 0 to 5 m^2;
    mean wind -120 to 120 m/s; centre-of-pressure offset -2 to 2 m; altitude_m 1 to 304.8 m; V 0.1 to 120 m/s (W20
    too when V defaults to it); each sigma 0 to 120 m/s; each length 1 to 1000 m.
    """

    model: str = "none"
    altitude_m: float = 10.0
    w20_mps: float = 0.0
    airspeed_mps: float | None = None
    sigma_u_mps: float | None = None
    sigma_w_mps: float | None = None
    length_u_m: float | None = None
    length_w_m: float | None = None
    paper_zeta: float = 0.7071067811865476  # damping of the paper's second-order form
    air_density_kgpm3: float = 1.225
    cda_x_m2: float = 0.05
    cda_z_m2: float = 0.1
    mean_wind_mps: float = 0.0  # along +p_n; 0 in the paper's scenario, which applies only the gusts
    cop_offset_m: float = 0.0  # centre of pressure above the centre of mass along body z: adds a pitching moment

    def __post_init__(self):
        _check_bounds(self, "wind")
        if self.model != "none" and self.airspeed_mps is None and self.w20_mps > 0:  # V defaults to W20: bound it so
            require(BOUNDS["wind.airspeed_mps"].holds(self.w20_mps), "w20_mps", self.w20_mps, "is also V (airspeed_mps "
                    f"defaults to it), which {BOUNDS['wind.airspeed_mps'].describe()}; give airspeed_mps")
        _positive(self, "air_density_kgpm3")
        _non_negative(self, "cda_x_m2", "cda_z_m2")
        require(math.isfinite(self.mean_wind_mps), "mean_wind_mps", self.mean_wind_mps, "must be finite")
        require(math.isfinite(self.cop_offset_m), "cop_offset_m", self.cop_offset_m, "must be finite")
        given = [getattr(self, k) is not None for k in _DIRECT_TURBULENCE]
        require(all(given) or not any(given), "sigma_u_mps", self.sigma_u_mps,
                 f"give all of {', '.join(_DIRECT_TURBULENCE)} or none of them")
