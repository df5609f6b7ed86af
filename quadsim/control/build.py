"""A scenario's ``control:`` section made into the objects that fly: its reference (``quadsim.control.references``)
and its controller (``quadsim.registry.CONTROLLERS``) with its gains. Each check raises a ``ConfigError`` whose key
is that of the section (``kind``, ``gains.rate_p``), for the loader to place in the file."""

from __future__ import annotations

import dataclasses

from quadsim.config import ConfigError, ControlConfig, InitialState, ReferenceConfig, ScenarioConfig, require
from quadsim.control.contract import Controller
from quadsim.control.references import REFERENCES
from quadsim.registry import CONTROLLERS


def check_reference(ref: ReferenceConfig) -> None:
    """The kind is a reference of ``REFERENCES`` and every parameter given is one of that kind's."""
    require(ref.kind in REFERENCES, "kind", ref.kind, f"must be one of {', '.join(REFERENCES)}")
    own = {f.name for f in dataclasses.fields(REFERENCES[ref.kind])}
    for name, value in ref.given().items():
        require(name in own, name, value, f"is not a parameter of the {ref.kind} reference (its: "
                f"{', '.join(sorted(own))})")


def build_reference(ref: ReferenceConfig, initial: InitialState):
    """The reference object, its position parameters defaulting to ``initial``'s position."""
    check_reference(ref)
    return REFERENCES[ref.kind](**{"p_n_m": initial.p_n, "h_m": initial.h, **ref.given()})


def lowest_altitude_m(ref: ReferenceConfig, initial: InitialState) -> float:
    """The lowest altitude the reference asks for, its ``h_m`` defaulting to ``initial.h``: hold its ``h_m``, a
    step the lower of before and after, a figure-8 its centre less ``b_m``."""
    built = build_reference(ref, initial)
    if ref.kind == "step":
        return min(built.h_m, built.h_m + built.dh_m)
    if ref.kind == "figure8":
        return built.h_m - abs(built.b_m)
    return built.h_m


def check_above_ground(ref: ReferenceConfig, initial: InitialState, key: str = "control.reference") -> None:
    """A ConfigError naming ``key`` when the reference reaches the ground (h <= 0): the controller would fly the
    vehicle into it, and the flight would end as a crash caused by the scenario, not by a filter."""
    low = lowest_altitude_m(ref, initial)
    given = "its h_m" if ref.h_m is not None else "initial_state.h (its h_m by default)"
    if not low > 0:
        raise ConfigError(key, ref.kind, f"reaches altitude {low:g} m, at or below the ground (h = 0): the vehicle "
                          f"would be flown into it; raise {given}"
                          + {"step": " or dh_m", "figure8": " or lower b_m"}.get(ref.kind, ""))


def check_controller(control: ControlConfig) -> None:
    """The controller is registered and the section's gains are its own."""
    require(control.controller in CONTROLLERS, "controller", control.controller,
            f"must be one of {', '.join(CONTROLLERS.names())}")
    gains_of(control, control.controller)


def tracks_reference(controller: str) -> bool:
    """True for a controller built with gains and a reference (the closed-loop ones)."""
    return _gains_class(controller) is not None


def _gains_class(controller: str):
    """The gains dataclass a controller class declares (``Controller.Gains``), None for one without gains."""
    entry = CONTROLLERS[controller]
    return entry.Gains if isinstance(entry, type) and issubclass(entry, Controller) else None


def gains_of(control: ControlConfig, controller: str):
    """The gains dataclass of ``controller`` with the section's ``gains`` applied (None for a controller without
    gains, which then must be given none); ConfigError naming the gain at fault."""
    cls = _gains_class(controller)
    if cls is None:
        if control.gains:
            name, value = next(iter(control.gains.items()))
            raise ConfigError(f"gains.{name}", value, f"the {controller} controller has no gains")
        return None
    known = {f.name for f in dataclasses.fields(cls)}
    for name, value in control.gains.items():
        require(name in known, f"gains.{name}", value, f"is not a gain of the {controller} controller "
                f"(known: {', '.join(sorted(known))})")
    try:
        return cls(**control.gains)
    except ValueError as err:  # the gains' own check: "<gain> must be ..., got <value>"
        name, _, reason = str(err).partition(" ")
        raise ConfigError(f"gains.{name}", control.gains.get(name), reason.rsplit(", got ", 1)[0]) from None


def build_controller(config: ScenarioConfig, controller: str | None = None, reference: str | None = None):
    """The controller for ``config``: ``controller`` overrides the section's (the section's gains apply to its own
    controller only; another takes its default gains), ``reference`` the reference's kind (a different kind takes
    its own defaults); a reference that reaches the ground is a ConfigError naming ``--reference`` (it came from
    the option) or ``control.reference``."""
    control = config.control
    name = controller or control.controller
    entry = CONTROLLERS[name]
    if not tracks_reference(name):  # open loop, or a controller of the entry(config) form only
        built = entry(config)
    else:
        gains = gains_of(control, name) if name == control.controller else entry.Gains()
        ref = control.reference if reference in (None, control.reference.kind) else ReferenceConfig(reference)
        check_above_ground(ref, config.initial_state, "--reference" if reference is not None else "control.reference")
        built = entry(config, gains=gains, reference=build_reference(ref, config.initial_state))
    if not isinstance(built, Controller):
        raise ConfigError("control.controller", name, f"builds a {type(built).__name__}, not a "
                          "quadsim.control.Controller (the contract every controller keeps)", config.source)
    return built
