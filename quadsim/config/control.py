"""The controller that flies the vehicle and the reference it tracks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from quadsim.config.errors import require


class FrozenDict(dict):
    """A dict that cannot change after it is made, hence hashable, so that a configuration holding one (the
    controller's gains) stays hashable like every other."""

    def _frozen(self, *args, **kwargs):
        raise TypeError("a configuration's mapping cannot be changed; use dataclasses.replace")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _frozen

    def __hash__(self):
        return hash(tuple(sorted(self.items())))

    def __reduce__(self):  # pickle and copy rebuild it from its items, never by setting them one by one
        return FrozenDict, (dict(self),)


_REFERENCE_PARAMS = ("p_n_m", "h_m", "dp_n_m", "dh_m", "t_step_s", "a_m", "b_m", "omega_rps")


@dataclass(frozen=True)
class ReferenceConfig:
    """What a closed-loop controller tracks: ``kind`` names a reference of ``quadsim.control.references``
    (``hold``, ``step``, ``figure8``) and the other keys are that kind's parameters (a key another kind has is an
    error); ``p_n_m`` and ``h_m`` default to the initial state, the rest to the kind's defaults."""

    kind: str = "hold"
    p_n_m: float | None = None
    h_m: float | None = None
    dp_n_m: float | None = None
    dh_m: float | None = None
    t_step_s: float | None = None
    a_m: float | None = None
    b_m: float | None = None
    omega_rps: float | None = None

    def __post_init__(self):
        for name in _REFERENCE_PARAMS:
            value = getattr(self, name)
            require(value is None or math.isfinite(value), name, value, "must be a finite number")
        if self.kind == "figure8":
            for name in ("a_m", "b_m", "omega_rps"):
                value = getattr(self, name)
                require(value is None or value >= 0, name, value, "must be a non-negative number")

    def given(self) -> dict[str, float]:
        """The parameters this section gives (the others take the kind's defaults)."""
        return {n: getattr(self, n) for n in _REFERENCE_PARAMS if getattr(self, n) is not None}


@dataclass(frozen=True)
class ControlConfig:
    """The controller that flies the vehicle: ``controller`` names an entry of ``quadsim.registry.CONTROLLERS``
    (default ``open_loop``, the paper's hover F = m g, tau = 0); ``gains`` overrides fields of its gains
    (``quadsim.control.cascade.CascadeGains``, ``quadsim.control.lqr.LqrGains``); ``reference`` is what a
    closed-loop controller tracks (default: hold the initial position)."""

    controller: str = "open_loop"
    gains: dict[str, float] = field(default_factory=dict)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)

    def __post_init__(self):
        object.__setattr__(self, "gains", FrozenDict(self.gains))
