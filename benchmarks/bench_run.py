"""The whole main job: ``--filter all --duration 60`` at the paper's scenario, and what the recording adds.

    python benchmarks/bench_run.py [--duration 60]

Times the trial (truth + three filters) and the recording separately, best of 3, in one process.
Target: recording adds at most 20% to the run.
"""

import argparse
import tempfile
import time
from pathlib import Path

from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.run import write_recording
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_filter_params


def best_of(fn, repeats=3):
    best, value = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - t0)
    return best, value


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--duration", type=float, default=60.0)
    args = p.parse_args()
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = default_filter_params(config)
    filters = {"ekf": params, "ukf": params, "pf": params}
    t_trial, result = best_of(lambda: run_trial(config, seed=0, duration_s=args.duration, filters=filters))
    with tempfile.TemporaryDirectory() as tmp:
        t_record, _ = best_of(lambda: write_recording(Path(tmp) / "bench.rrd", result))
        size_mb = (Path(tmp) / "bench.rrd").stat().st_size / 1e6
    print(f"--filter all --duration {args.duration:g} at {config.name} (best of 3):")
    print(f"  trial (truth + EKF + UKF + PF {params.n_particles} particles): {t_trial:7.2f} s "
          f"({args.duration / t_trial:.1f}x real time)")
    for name, s in result.scores.items():
        print(f"    {name}: median {s.step_time_us_median:7.1f} us/step, p95 {s.step_time_us_p95:7.1f} us/step")
    print(f"  recording ({size_mb:.1f} MB):                      {t_record:7.2f} s "
          f"(+{t_record / t_trial:.1%} of the trial; target <= 20%)")
    print(f"  whole run:                                  {t_trial + t_record:7.2f} s")


if __name__ == "__main__":
    main()
