"""Controllers, registered in ``quadsim.registry.CONTROLLERS``: each decides the command of the next control step.

A controller is built from the scenario (``entry(config)``) and has

* ``open_loop`` (bool): True when its commands never depend on the estimate. The trial then simulates the truth
  once and replays it for every filter (identical data for every filter, fixed data for tuning); otherwise every
  filter flies its own vehicle on its own estimate;
* ``command(t_s, estimate) -> (2,) [F, tau]`` (N, N m) for the control step starting at ``t_s``; ``estimate`` is
  the flying filter's vehicle state ``[p_n, h, u, w, theta, q]`` after its last update (None in open loop).

A controller with a ``disturbance_accel`` attribute (every ``ClosedLoop``) is also given, before each command, the
flying filter's estimated drag acceleration ``[north, up]`` (m/s^2) when the filter provides one (the wind filters),
else None; the cascade subtracts it from its acceleration setpoint (its ``feed_forward`` gain, 1 by default, 0 off).

The closed-loop controllers (``cascade``, ``lqr``) track a reference (``quadsim.control.references``), saturate
to the rotors' limits and count the steps they saturated (``n_saturated``). The registry loads the modules of
the package's controllers the first time it is asked (``quadsim.registry.CONTROLLERS``); the filter that flies on
the true state, the ``oracle``, is a filter (``quadsim.filters.oracle``).
"""

# in the order the registry lists them: the paper's open loop first
from quadsim.control.open_loop import OpenLoopHover, Schedule
from quadsim.control.cascade import Cascade, CascadeGains
from quadsim.control.lqr import Lqr, LqrGains

__all__ = ["Cascade", "CascadeGains", "Lqr", "LqrGains", "OpenLoopHover", "Schedule"]
