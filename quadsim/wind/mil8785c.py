"""MIL-F-8785C turbulence: the low-altitude parameters and the true Von Karman and Dryden spectra.

:class:`TurbulenceParams` holds the turbulence intensities sigma, the scale lengths L and the speed V at which the
frozen turbulence field passes the vehicle. :func:`low_altitude_params` evaluates the MIL-F-8785C low-altitude
formulas (h < 1000 ft) from the altitude and the wind speed W20 at 20 ft; :func:`turbulence_params` picks them, or
the directly given values, from a scenario's wind configuration. :func:`von_karman_psd` and :func:`dryden_psd` are
the spectra the shaping filters of :mod:`quadsim.wind.shaping` approximate (Von Karman) or reproduce (Dryden).

Spectra are one-sided, per rad/s of time frequency omega = V Omega (Taylor's frozen-field hypothesis), so that
``sigma^2 = integral_0^inf Phi(omega) d omega``.

A bad value raises :class:`WindParameterError`, whose ``key`` is the parameter's name, which is also its key in a
scenario's ``wind:`` section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from quadsim.config import WindConfig

__all__ = [
    "FT_PER_M",
    "TurbulenceParams",
    "WindParameterError",
    "dryden_psd",
    "low_altitude_params",
    "turbulence_params",
    "von_karman_psd",
]

#: Feet per metre (1 ft = 0.3048 m exactly).
FT_PER_M = 1.0 / 0.3048

# Upper end of the MIL-F-8785C low-altitude model, h < 1000 ft.
_LOW_ALTITUDE_MAX_M = 1000.0 / FT_PER_M


class WindParameterError(ValueError):
    """A wind parameter that cannot be used. ``key`` names it (as in a scenario's ``wind:`` section), ``value``
    is what was given; ``str()`` is the reason, naming the parameter too."""

    def __init__(self, key: str, value: Any, message: str):
        self.key, self.value = key, value
        super().__init__(message)


@dataclass(frozen=True)
class TurbulenceParams:
    """Intensities, scale lengths and passing speed of a frozen turbulence field (SI units).

    Attributes
    ----------
    sigma_u_mps, sigma_w_mps : float, m/s
        Turbulence intensities (standard deviations) of the longitudinal and vertical gusts, >= 0.
    length_u_m, length_w_m : float, m
        Scale lengths L_u, L_w, > 0.
    airspeed_mps : float, m/s
        V, the speed at which the frozen field passes the vehicle (Taylor's hypothesis, omega = V Omega), > 0.
        For a vehicle holding station it is the mean wind speed.
    """

    sigma_u_mps: float
    sigma_w_mps: float
    length_u_m: float
    length_w_m: float
    airspeed_mps: float

    def __post_init__(self) -> None:
        for name in ("sigma_u_mps", "sigma_w_mps", "length_u_m", "length_w_m", "airspeed_mps"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
                raise WindParameterError(name, value, f"TurbulenceParams.{name} must be a finite number, got {value!r}")
        for name in ("sigma_u_mps", "sigma_w_mps"):
            value = getattr(self, name)
            if value < 0.0:
                raise WindParameterError(name, value, f"TurbulenceParams.{name} must be >= 0, got {value!r}")
        for name in ("length_u_m", "length_w_m"):
            value = getattr(self, name)
            if value <= 0.0:
                raise WindParameterError(name, value, f"TurbulenceParams.{name} must be > 0, got {value!r}")
        if self.airspeed_mps <= 0.0:
            raise WindParameterError(
                "airspeed_mps", self.airspeed_mps,
                f"TurbulenceParams.airspeed_mps (V) must be > 0 for the frozen-field model, got {self.airspeed_mps!r}",
            )


def low_altitude_params(altitude_m: float, w20_mps: float, *, airspeed_mps: float | None = None) -> TurbulenceParams:
    """MIL-F-8785C low-altitude turbulence parameters (h < 1000 ft), in SI units.

    The standard writes, with h in **feet**::

        L_w = h,   L_u = h / (0.177 + 0.000823 h)^1.2
        sigma_w = 0.1 W20,   sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4

    The lengths are evaluated in feet and converted back to metres.  The sigmas are linear in W20, so they carry
    the unit of W20 (m/s here) directly.

    Parameters
    ----------
    altitude_m : float, m
        Height above ground, 0 < h < 304.8 m (1000 ft).  (MATLAB's blocks clamp h below 10 ft; this function does
        not, it evaluates the formulas as written.)
    w20_mps : float, m/s
        Wind speed 20 ft above ground, >= 0.
    airspeed_mps : float, m/s, optional
        V, the speed at which the field passes the vehicle.  Defaults to ``w20_mps`` (a vehicle holding station in
        that mean wind), which must then be > 0.

    Raises
    ------
    WindParameterError
        With ``key`` ``"altitude_m"``, ``"w20_mps"`` or ``"airspeed_mps"``.

    Examples
    --------
    The paper's case (h = 10 m, W20 = 70 m/s) gives sigma_w = 7.00, sigma_u = 13.22 m/s, L_w = 10.0, L_u = 67.4 m.
    """
    if not math.isfinite(altitude_m) or not 0.0 < altitude_m < _LOW_ALTITUDE_MAX_M:
        raise WindParameterError(
            "altitude_m", altitude_m,
            f"altitude_m must satisfy 0 < altitude_m < {_LOW_ALTITUDE_MAX_M:.1f} m (MIL-F-8785C low-altitude model, "
            f"h < 1000 ft), got {altitude_m!r}",
        )
    if not math.isfinite(w20_mps) or w20_mps < 0.0:
        raise WindParameterError("w20_mps", w20_mps, f"w20_mps must be a finite number >= 0, got {w20_mps!r}")
    if airspeed_mps is None:
        if w20_mps <= 0.0:
            raise WindParameterError(
                "airspeed_mps", airspeed_mps,
                f"airspeed_mps defaults to w20_mps, which is {w20_mps!r}; the frozen-field model needs V > 0: "
                "pass airspeed_mps explicitly",
            )
        airspeed_mps = w20_mps
    h_ft = altitude_m * FT_PER_M
    base = 0.177 + 0.000823 * h_ft  # MIL-F-8785C low-altitude model, h in ft
    length_w_ft = h_ft
    length_u_ft = h_ft / base**1.2
    sigma_w = 0.1 * w20_mps
    sigma_u = sigma_w / base**0.4
    return TurbulenceParams(
        sigma_u_mps=sigma_u,
        sigma_w_mps=sigma_w,
        length_u_m=length_u_ft / FT_PER_M,
        length_w_m=length_w_ft / FT_PER_M,
        airspeed_mps=float(airspeed_mps),
    )


def turbulence_params(wind_config: "WindConfig") -> TurbulenceParams:
    """The turbulence parameters of a scenario's wind: MIL-F-8785C low altitude from ``altitude_m`` and ``w20_mps``,
    unless ``sigma_u_mps, sigma_w_mps, length_u_m, length_w_m`` are given; V is ``airspeed_mps``, default W20.

    Computes numbers only (no filter is built), so it also serves as the check of these keys: a bad value raises
    :class:`WindParameterError` whose ``key`` is the ``wind:`` key at fault.
    """
    w = wind_config
    if w.sigma_u_mps is None:
        return low_altitude_params(w.altitude_m, w.w20_mps, airspeed_mps=w.airspeed_mps)
    airspeed = w.w20_mps if w.airspeed_mps is None else w.airspeed_mps
    return TurbulenceParams(w.sigma_u_mps, w.sigma_w_mps, w.length_u_m, w.length_w_m, airspeed)


def von_karman_psd(omega_radps: np.ndarray, params: TurbulenceParams) -> np.ndarray:
    """The true (irrational) Von Karman spectra, one-sided per rad/s of time frequency.

    ``Phi(omega) = Phi(Omega = omega / V) / V`` with the MIL-F-8785C spatial spectra::

        Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (1.339 L_u Omega)^2)^(5/6)
        Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 8/3 (1.339 L_w Omega)^2) / (1 + (1.339 L_w Omega)^2)^(11/6)

    so that ``sigma^2 = integral_0^inf Phi(omega) d omega``.

    Returns
    -------
    (2, ...) ndarray, (m/s)^2 / (rad/s)
        ``[Phi_u, Phi_w]`` at ``omega_radps``.
    """
    def spatial(big_omega):
        a_u = (1.339 * params.length_u_m * big_omega) ** 2
        a_w = (1.339 * params.length_w_m * big_omega) ** 2
        phi_u = params.sigma_u_mps**2 * (2.0 * params.length_u_m / math.pi) / (1.0 + a_u) ** (5.0 / 6.0)
        phi_w = (params.sigma_w_mps**2 * (params.length_w_m / math.pi) * (1.0 + 8.0 / 3.0 * a_w)
                 / (1.0 + a_w) ** (11.0 / 6.0))
        return phi_u, phi_w

    return _in_time(omega_radps, params, spatial)


def dryden_psd(omega_radps: np.ndarray, params: TurbulenceParams) -> np.ndarray:
    """The MIL-F-8785C Dryden spectra, one-sided per rad/s of time frequency (as :func:`von_karman_psd`)::

        Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
        Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 3 (L_w Omega)^2) / (1 + (L_w Omega)^2)^2

    Rational, so the Dryden shaping filters reproduce them exactly; ``sigma^2 = integral_0^inf Phi d omega``.

    Returns
    -------
    (2, ...) ndarray, (m/s)^2 / (rad/s)
        ``[Phi_u, Phi_w]`` at ``omega_radps``.
    """
    def spatial(big_omega):
        a_u = (params.length_u_m * big_omega) ** 2
        a_w = (params.length_w_m * big_omega) ** 2
        phi_u = params.sigma_u_mps**2 * (2.0 * params.length_u_m / math.pi) / (1.0 + a_u)
        phi_w = params.sigma_w_mps**2 * (params.length_w_m / math.pi) * (1.0 + 3.0 * a_w) / (1.0 + a_w) ** 2
        return phi_u, phi_w

    return _in_time(omega_radps, params, spatial)


def _in_time(omega_radps, params: TurbulenceParams, spatial) -> np.ndarray:
    """``[Phi_u, Phi_w]`` per rad/s of time frequency from the spatial spectra ``spatial(Omega)``: the frozen field
    passes at V, so ``Omega = omega / V`` and ``Phi(omega) = Phi(Omega) / V``."""
    v = params.airspeed_mps
    phi_u, phi_w = spatial(np.asarray(omega_radps, dtype=float) / v)
    return np.stack([phi_u / v, phi_w / v])
