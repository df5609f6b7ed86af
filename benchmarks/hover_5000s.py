"""The paper's Fig. 1 over its whole 5000 s: F = m g, tau = 0 keeps every state of the MuJoCo truth constant.

    python benchmarks/hover_5000s.py [--duration 5000]

The test suite flies the same check over a few hundred seconds (``tests/test_physics.py``); this flies the paper's
full duration (5e6 RK4 steps) and prints the largest change of any state, with the wall time it took. It exits 1
if a state moved by more than 1e-9.
"""

import argparse
import dataclasses
import sys
import time

import numpy as np

from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.experiment.loop import simulate_truth


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5000.0, help="seconds of hover (default: 5000)")
    args = parser.parse_args(argv)
    config = load_scenario(CONFIG_DIR / "paper_hover.yaml")
    # A 1 s control step holds the same constant command as 10 ms would, with fewer Python round trips.
    config = dataclasses.replace(config, timing=dataclasses.replace(config.timing, control_step_s=1.0,
                                                                    duration_s=args.duration))
    start = time.perf_counter()
    truth = simulate_truth(config)
    wall = time.perf_counter() - start
    drift = np.abs(truth.state - truth.state[0]).max()
    print(f"hover {truth.time_s[-1]:.0f} s: largest change of any state {drift:.3g} (limit 1e-9), "
          f"{wall:.1f} s wall")
    return 0 if drift <= 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
