"""What a filter entry of the registry is: how to build a filter and a population of it, what can be tuned, how
it looks, which sensor it needs; and the check of what a built filter must have.

A filter is any class with the interface of ``estimators.base.Filter`` built as ``cls(params, model)`` or
``cls(params, model, rng)``; ``FilterEntry.of`` wraps such a class, so a user's filter needs no quadsim code::

    python -m quadsim.run --filter examples.cv_filter:ConstantVelocityKF

The package's own filters are registered in ``quadsim.filters.builtin`` (and the oracle in
``quadsim.filters.oracle``). An installed package registers its own under the entry-point group ``quadsim.filters``
(the entry point names a class or a ``FilterEntry``).
"""

from __future__ import annotations

import argparse
import inspect
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from estimators import FilterParams
from estimators.capabilities import PredictsWithSensor, ReadsTruth
from estimators.model import STATE_NAMES
from estimators.wind import WindParams
from quadsim.config import ConfigError
from quadsim.registry import FILTERS


@dataclass(frozen=True)
class Tunable:
    """One block of a filter's search space: ``size`` numbers, each searched within ``bounds`` (a ``--tuning``
    file overrides the bounds under ``name``); ``get(params) -> (size,)`` reads them, ``put(params, values)``
    returns new params with them; ``file_key`` is where a params file holds it."""

    name: str
    bounds: tuple[float, float]
    size: Callable[[FilterParams], int]
    get: Callable[[FilterParams], np.ndarray]
    put: Callable[[FilterParams, np.ndarray], FilterParams]
    file_key: str | None = None  # its --params file key (default: the name without log10_); "model.X": model_settings
    #: searched only when asked for (a --tuning file's ``tune_also`` names it), so that adding it to a filter's
    #: search space leaves what tuning searches by default as it was
    optional: bool = False


def _diagonal(attribute: str) -> Tunable:
    return Tunable(f"log10_{attribute.lower()}", (-20.0, 1.0) if attribute == "Q" else (-4.0, 1.0),
                   size=lambda p: getattr(p, attribute).shape[0],
                   get=lambda p: np.log10(np.diag(getattr(p, attribute))),
                   put=lambda p, v: p.replace(**{attribute: np.diag(10.0 ** np.asarray(v, dtype=float))}))


def _model_setting(name: str, bounds: tuple[float, float], size: int, default: float = 1.0,
                   optional: bool = False) -> Tunable:
    """A block of ``size`` numbers in ``FilterParams.model_settings[name]`` (``default`` each when absent), written
    under ``model:`` in a params file."""
    def get(p):
        return np.broadcast_to(np.asarray(p.model_settings.get(name, default), dtype=float), (size,)).copy()

    def put(p, v):
        value = float(v[0]) if size == 1 else [float(x) for x in v]
        return p.replace(model_settings={**p.model_settings, name: value})

    return Tunable(name, bounds, size=lambda p: size, get=get, put=put, file_key=f"model.{name}", optional=optional)


def _scalar(name: str, bounds: tuple[float, float]) -> Tunable:
    return Tunable(name, bounds, size=lambda p: 1, get=lambda p: np.array([getattr(p, name)]),
                   put=lambda p, v: p.replace(**{name: float(v[0])}))


#: log10 of the diagonals of Q and R: what every FilterParams-driven filter can tune (the paper's q1..q6, r1, r2)
NOISE = (_diagonal("Q"), _diagonal("R"))
#: the UKF's sigma-point scaling (van der Merwe)
SIGMA_POINTS = (_scalar("alpha", (0.01, 1.0)), _scalar("beta", (0.0, 4.0)), _scalar("kappa", (-3.0, 3.0)))
#: the regularised PF's kernel bandwidth, a multiple of the optimal one (0: the bootstrap filter)
BANDWIDTH = (_scalar("bandwidth_scale", (0.0, 2.0)),)
#: the wind filters' gust model: scales [u, w] of the scenario's gust std sigma and correlation time L / V
GUST_SCALES = (_model_setting("gust_sigma_scale", (0.2, 5.0), 2), _model_setting("gust_tau_scale", (0.2, 5.0), 2))
#: ... and the noise (m/s^2) with which they fuse an accelerometer through their drag model
DRAG_NOISE = (_model_setting("drag_noise_mps2", (0.01, 3.0), 1, default=WindParams.drag_noise_mps2),)
#: ... and, when asked for (optional blocks), the rotor drag of their model, 0 to 1 1/s (PX4's range for
#: ``EKF2_MCOEF``, whose default is 0.15), and its inflow, 0 to 0.3 per m/s (a few times the hover slope that
#: momentum and blade-element theory give a small rotor, of order 1 / (3 v_h) for an induced velocity v_h of 3 to
#: 8 m/s; at 0.3 a climb of 3.3 m/s through the air takes the whole thrust)
ROTOR_TERMS = (_model_setting("rotor_drag_per_s", (0.0, 1.0), 1, default=WindParams.rotor_drag_per_s, optional=True),
               _model_setting("inflow_per_mps", (0.0, 0.3), 1, default=WindParams.inflow_per_mps, optional=True))


def _copy(rng: np.random.Generator) -> np.random.Generator:
    g = np.random.Generator(type(rng.bit_generator)())
    g.bit_generator.state = rng.bit_generator.state
    return g


@dataclass(frozen=True)
class FilterEntry:
    """What the commands need to know about one filter.

    build(params, model, rng) -> a filter; ``rng`` is the filter's own random stream (ignored by deterministic
        filters).
    population(candidates, model, rng) -> a population filter: every candidate of a GA population at once
        (``predict(u)`` with the command, ``update(z)`` with a bare position reading read with each candidate's
        own R, ``x`` (P, n) after each, ``failed_at`` (P,), -1 or the step a candidate broke down at), or None:
        tuning then runs the candidates one at a time, each as a trial runs it.
    seed_population(members, model) -> a population filter whose members are one filter over the flights of several
        seeds (``members``: the params of each), each with its own commands and readings (``predict(u, members)``,
        ``update(z, members, model=...)``: ``estimators.kalman_population``), equal member by member to ``build``'s
        filter; or None: a campaign runs the filter seed by seed (``quadsim.experiment.batched_run``).
    tunable : the search space of ``quadsim.tune``.
    colour : RGB of its traces in the recording (None: one is derived from the name). The package's filters use
        Okabe-Ito colours (orange, sky blue, reddish purple, bluish green), told apart on a dark background and
        with the common colour-vision deficiencies.
    particles : whether it uses ``n_particles``, ``resampling`` and ``resample_threshold`` of its params
        (tuning then keeps the particle count fixed and writes them to the params file).
    estimator : False for an entry that does not estimate (the oracle, which is given the true state): it is left
        out of ``estimator_names``, what "all filters" means.
    model_for(config) -> the process model the filter runs on in scenario ``config`` (None: the 6-state analytic
        model, ``quadsim.filters.filter_model``).
    params_for(config) -> its default ``FilterParams`` in ``config`` (None: ``quadsim.filters.default_filter_params``).
    A filter whose model needs scenario constants (the wind filters: rho, CdA, the gusts' sigma and L / V) or
    whose state is not the vehicle's six gives both.
    needs_sensor : a sensor the scenario must carry for this filter (the strapdown filters' ``imu``); "all
        filters" of a scenario without it leave the filter out.
    refuses : (sensor, why) of the sensors this filter cannot fuse consistently on any vehicle (the bootstrap
        PF's ``imu``), ``why`` a clause of the refusal's line.
    needs_model_pitch : sensors this filter fuses only on a vehicle whose pitch its process model describes (the
        particle filters' ``imu``: its gyro reads the pitch rate far more finely than the model's pitch noise
        allows for, and a cloud of particles collapses onto readings its model cannot explain where a Kalman
        filter only grows over-confident).
    A scenario carrying a sensor the filter refuses, or one of ``needs_model_pitch`` on a vehicle with pitch
    dynamics the analytic model lacks (``unmodelled_pitch``), is refused when the filter is built (``refusal``: one
    line, a ConfigError; in a campaign the trial's status "error"), and "all filters" of it leave the filter out.
    """

    name: str
    build: Callable[[FilterParams, Any, np.random.Generator], Any]
    population: Callable[..., Any] | None = None
    seed_population: Callable[..., Any] | None = None
    tunable: tuple[Tunable, ...] = NOISE
    colour: tuple[int, int, int] | None = None
    particles: bool = False
    description: str = ""
    estimator: bool = True
    model_for: Callable[[Any], Any] | None = None
    params_for: Callable[[Any], FilterParams] | None = None
    needs_sensor: str | None = None
    refuses: tuple[tuple[str, str], ...] = ()
    needs_model_pitch: tuple[str, ...] = ()

    @classmethod
    def of(cls, name: str, obj: Any) -> "FilterEntry":
        """``obj`` as an entry: an entry as it is, or a filter class built as ``cls(params, model[, rng])``, whose
        declared capabilities (``estimators.capabilities``) say which sensor it needs (``PredictsWithSensor``) and
        whether it estimates at all (``ReadsTruth``: it does not)."""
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
        declared = obj if isinstance(obj, type) else type(None)
        needs = obj.input_sensor if issubclass(declared, PredictsWithSensor) else None
        return cls(name=name, build=build, description=doc, needs_sensor=needs,
                   estimator=not issubclass(declared, ReadsTruth))


#: What every filter must have, whatever it is built from (``estimators.base.Filter``; docs/reference.md section 4):
#: methods, and attributes read after every step. ``state_names`` is optional (default: the vehicle's six).
REQUIRED_METHODS = ("predict", "update")
REQUIRED_ATTRIBUTES = ("x", "P", "y", "S")


def layout_problem(x: Any, P: Any, n: int) -> str | None:
    """What is wrong with a filter's ``x`` and ``P`` for a layout of ``n`` states (``state_names``), or None: ``x``
    must have shape (n,) and ``P`` (n, n), both finite numbers. Cheap enough for every step of a trial."""
    if np.shape(x) != (n,):
        shape = np.shape(x)
        what = f"{shape[0]} entries" if len(shape) == 1 else f"shape {shape}"
        return f"x has {what}, state_names names {n}"
    if np.shape(P) != (n, n):
        return f"P has shape {np.shape(P)}, not ({n}, {n}) for the {n} states of state_names"
    if np.iscomplexobj(x) or np.iscomplexobj(P):
        return "x or P holds complex numbers; a state and its covariance are real"
    return None


def check_built(name: str, f: Any) -> tuple[str, ...]:
    """Check a newly built filter ``f`` of ``name``: not None, the members every filter has, a ``state_names`` of
    distinct strings, ``x`` (n,) and ``P`` (n, n) of finite numbers for its n states. Returns its state names
    (``estimators.model.STATE_NAMES`` when it names none); ValueError saying what is wrong otherwise."""

    if f is None:
        raise ValueError("its constructor returned None, not a filter (give a class, or a function returning a "
                         "filter object)")
    missing = [m for m in REQUIRED_METHODS if not callable(getattr(f, m, None))]
    missing += [a for a in REQUIRED_ATTRIBUTES if not hasattr(f, a)]
    if missing:
        raise ValueError(f"the {type(f).__name__} it built has no {', '.join(missing)} (a filter needs "
                         f"{', '.join(REQUIRED_METHODS + REQUIRED_ATTRIBUTES)}; see README 'Your own filter')")
    given = getattr(f, "state_names", STATE_NAMES)
    try:
        names = () if isinstance(given, str) else tuple(given)
    except TypeError:
        names = ()
    if not names or not all(isinstance(s, str) for s in names):
        raise ValueError(f"state_names must be a non-empty sequence of state names, got {given!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"state_names {names} names a state twice")
    problem = layout_problem(f.x, f.P, len(names))
    if problem is not None:
        raise ValueError(problem)
    for attribute in ("x", "P"):
        value = getattr(f, attribute)
        try:
            finite = bool(np.all(np.isfinite(np.asarray(value, dtype=float))))
        except (TypeError, ValueError):
            raise ValueError(f"{attribute} is not an array of numbers ({type(value).__name__})") from None
        if not finite:
            raise ValueError(f"its initial {attribute} is not finite")
    return names


def unmodelled_pitch(config) -> tuple[str, ...]:
    """What of scenario ``config``'s vehicle the analytic model's pitch equation (``q' = tau / I_yy``, ``tau`` the
    commanded torque) lacks: a motor lag (the torque follows the command late), rotor inflow (a pitching vehicle's
    front and rear rotors meet different air, so their thrusts and the torque differ from the command) and rotor
    drag acting off the centre of mass (a moment of its own). Empty for the paper's vehicle, and for rotor drag
    alone at the centre of mass, which pushes the vehicle but does not turn it."""
    v = config.vehicle
    effects = []
    if v.motor_time_constant_s > 0:
        effects.append(f"{v.motor_time_constant_s * 1e3:g} ms motor lag")
    if v.rotor_inflow:
        effects.append("rotor inflow")
    if v.rotor_drag_per_s > 0 and v.rotor_height_m != 0:
        effects.append(f"rotor drag {abs(v.rotor_height_m) * 1e2:g} cm off the centre of mass")
    return tuple(effects)


def refusal(name: str, entry: FilterEntry, config) -> str | None:
    """Why filter ``name`` (its ``entry``) cannot run scenario ``config``, in one line, or None: the scenario
    carries a sensor of its ``needs_model_pitch`` on a vehicle whose pitch its model lacks (``unmodelled_pitch``:
    said first, since it holds for every filter of that kind), or a sensor it ``refuses``."""
    carried = config.sensors.names
    refused = [s for s in entry.needs_model_pitch if s in carried]
    effects = unmodelled_pitch(config)
    if refused and effects:
        shown = ", ".join(effects[:-1]) + " and " + effects[-1] if len(effects) > 1 else effects[0]
        return (f"cannot fuse the {refused[0]}'s gyro on this vehicle: its model's pitch equation (tau / I_yy) "
                f"lacks the vehicle's {shown}, which turn the pitch rate by far more than the gyro's noise, and its "
                "particle cloud collapses onto readings it cannot explain; run it with --sensors paper or on the "
                f"paper's vehicle, or use ekf_strapdown or ukf_strapdown, which predict with the {refused[0]}")
    for sensor, why in entry.refuses:
        if sensor in carried:
            return f"cannot fuse the {sensor} consistently: {why}"
    return None


def refuse(name: str, entry: FilterEntry, config) -> None:
    """Raise ``refusal``'s line as a ConfigError naming ``--filter name`` and the scenario's file, if there is one."""
    why = refusal(name, entry, config)
    if why is not None:
        raise ConfigError("--filter", name, why, config.source)


def resolve(name: str) -> FilterEntry:
    """The entry for a registered name (a class an installed package registered becomes one) or a
    ``module:attribute``; ``registry.UnknownName`` otherwise."""
    return FilterEntry.of(name, FILTERS.resolve(name))


def estimator_names(config=None) -> tuple[str, ...]:
    """The registered filters that estimate, in registration order: every one but the oracle; given a scenario
    ``config``, those it can run (a filter that needs a sensor the scenario does not carry, or that refuses the
    scenario, ``refusal``, is left out)."""
    carried = None if config is None else set(config.sensors.names)
    return tuple(name for name in FILTERS.names() if resolve(name).estimator
                 and (carried is None or (resolve(name).needs_sensor in (None, *carried)
                                          and refusal(name, resolve(name), config) is None)))


def filter_option(value: str) -> str:
    """argparse type of a filter option: a registered name or a loadable ``module:attribute``, else one line."""
    try:
        resolve(value)
    except (ValueError, TypeError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return value
