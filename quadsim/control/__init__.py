"""Controllers, registered in ``quadsim.registry.CONTROLLERS``: each decides the command of the next control step.

A controller is built from the scenario (``entry(config)``) and has

* ``open_loop`` (bool): True when its commands never depend on the estimate. The trial then simulates the truth
  once and replays it for every filter (identical data for every filter, fixed data for tuning); otherwise every
  filter flies its own vehicle on its own estimate;
* ``command(t_s, estimate) -> (2,) [F, tau]`` (N, N m) for the control step starting at ``t_s``; ``estimate`` is
  the flying filter's vehicle state ``[p_n, h, u, w, theta, q]`` after its last update (None in open loop).
"""

from quadsim.control.open_loop import OpenLoopHover, Schedule  # noqa: F401  (registers open_loop)
