"""Controllers, registered in ``quadsim.registry.CONTROLLERS``: each decides the command of the next control step.

Every controller keeps the contract of ``Controller`` (``quadsim.control.contract``): ``command(t_s, estimate)``,
``open_loop``, ``reset()``, ``reference``, ``saturation_fraction`` and ``Gains``; one that is also a
``FeedsForwardDisturbance`` (every ``ClosedLoop``) is given, before each command, the flying filter's estimated drag
acceleration ``[north, up]`` (m/s^2) when the filter provides one (the wind filters), else None; the cascade
subtracts it from its acceleration setpoint (its ``feed_forward`` gain, 1 by default, 0 off).

The closed-loop controllers (``cascade``, ``lqr``) track a reference (``quadsim.control.references``), saturate
to the rotors' limits and count the steps they saturated (``n_saturated``). The registry loads the modules of
the package's controllers the first time it is asked (``quadsim.registry.CONTROLLERS``); the filter that flies on
the true state, the ``oracle``, is a filter (``quadsim.filters.oracle``).
"""

# in the order the registry lists them: the paper's open loop first
from quadsim.control.contract import Controller, FeedsForwardDisturbance
from quadsim.control.open_loop import OpenLoopHover, Schedule
from quadsim.control.cascade import Cascade, CascadeGains
from quadsim.control.lqr import Lqr, LqrGains

__all__ = ["Cascade", "CascadeGains", "Controller", "FeedsForwardDisturbance", "Lqr", "LqrGains", "OpenLoopHover",
           "Schedule"]
