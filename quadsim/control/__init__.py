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
to the rotors' limits and count the steps they saturated (``n_saturated``). Importing this package also registers
the ``oracle`` filter (``quadsim.control.oracle``), which flies on the true state.
"""

from quadsim.control.open_loop import OpenLoopHover, Schedule  # noqa: F401  (registers open_loop)
from quadsim.control.cascade import Cascade, CascadeGains  # noqa: F401  (registers cascade)
from quadsim.control.lqr import Lqr, LqrGains  # noqa: F401  (registers lqr)
from quadsim.control import oracle  # noqa: F401  (registers the oracle filter)
