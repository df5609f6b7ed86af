"""Closed-loop hold on the cascade: the UKF against the wind UKF with and without the disturbance feed-forward.

    python benchmarks/bench_feed_forward.py [--config configs/hold_mil_severe.yaml] [--seeds 10] [--duration 30]

Every seed flies three vehicles in the same gusts with the same sensor noise: on ``ukf``, on ``ukf_wind`` with the
feed-forward (``control.gains.feed_forward`` 1, the default) and on ``ukf_wind`` without it (0). Prints the tracking
RMSE (the truth's position against the reference) per seed and the paired ratios against ``ukf`` (geometric mean,
95% t-interval on the log ratio, as ``quadsim.report``).
"""

import argparse
import dataclasses

import numpy as np

from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.experiment import statistics
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_params_for


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(CONFIG_DIR / "hold_mil_severe.yaml"))
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--duration", type=float, default=30.0)
    args = p.parse_args()
    config = load_scenario(args.config)
    off = dataclasses.replace(config, control=dataclasses.replace(config.control,
                                                                  gains={**config.control.gains, "feed_forward": 0.0}))
    params = {name: default_params_for(name, config) for name in ("ukf", "ukf_wind")}
    rmse = {"ukf": [], "ukf_wind + feed-forward": [], "ukf_wind, no feed-forward": []}
    for seed in range(args.seeds):
        on = run_trial(config, seed=seed, duration_s=args.duration, filters=params)
        plain = run_trial(off, seed=seed, duration_s=args.duration, filters={"ukf_wind": params["ukf_wind"]})
        for key, result, name in zip(rmse, (on, on, plain), ("ukf", "ukf_wind", "ukf_wind")):
            rmse[key].append(result.flights[name].score["tracking_rmse_position"])
        print(f"seed {seed}: " + ", ".join(f"{k} {v[-1]:.4f} m" for k, v in rmse.items()), flush=True)
    base = np.array(rmse["ukf"])
    print(f"{config.name}, {args.seeds} seeds x {args.duration:g} s: mean tracking RMSE " +
          ", ".join(f"{k} {np.mean(v):.4f} m" for k, v in rmse.items()))
    for key in list(rmse)[1:]:
        r = statistics.ratio(statistics.log_ratios(np.array(rmse[key]), base))
        print(f"  {key} / ukf = {r.value:.3f} [{r.lo:.3f}, {r.hi:.3f}] (n = {r.n})")


if __name__ == "__main__":
    main()
