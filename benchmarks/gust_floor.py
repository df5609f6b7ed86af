"""How well could any filter know the gust at its step's end from an IMU? A floor on the wind RMSE.

    python benchmarks/gust_floor.py [--seeds 10] [--duration 60] [--rate 250] [--scenarios hurricane_cat5,mil_severe]

The wind filters estimate the gusts ``[u_g, w_g]`` at the end of each control step, and the accelerometer sees
them through the drag, each reading the mean over its sample interval (an averaging IMU at ``--rate``, sampled as
``quadsim.world.sensors.sample_steps`` samples). Suppose a filter read the gust itself in every reading, without
noise and without error in its drag model: it still reads the past, and the gusts move on. This script fits, over
the scenario's own turbulence (the truth's generator, ``quadsim.experiment.trial.gust_record``), the best linear
estimate of each step-end gust from the last ``--readings`` readings' window means (least squares, in sample:
optimistic) and prints its RMS error as a fraction of the scenario's gust sigma, the scale of the wind target
(wind RMSE <= 0.15 sigma). For comparison, the same from the exact gust 1 ms and 2 ms before the step's end
(one physics step and half a reading's interval).

No filter can beat these figures with that IMU; a real one also has the IMU's noise, the drag model's error and the
drag's weak sensitivity to a gust where the air speed along that axis is near zero (the drag is quadratic).
"""

from __future__ import annotations

import argparse

import numpy as np

from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.experiment.vehicles import gust_record
from quadsim.filters import model_of
from quadsim.filters import resolve
from quadsim.world.sensors import sample_steps


def floor(config, seeds: range, duration_s: float, rate_hz: float, n_readings: int) -> dict[str, np.ndarray]:
    """RMS error (u_g, w_g; m/s) of each estimate of the step-end gust, over ``seeds``."""
    timing = config.timing
    n, sub, dt = timing.n_control_steps(duration_s), timing.substeps, timing.physics_step_s
    samples = sample_steps(rate_hz, n * sub, dt)
    width = int(round(1.0 / (rate_hz * dt)))  # physics steps per reading
    ends = np.arange(1, n + 1) * sub  # physics step of each control step's end
    # the readings each step end can have seen: the last n_readings sampled at or before it
    last = np.searchsorted(samples, ends, side="right") - 1
    keep = last >= n_readings - 1 + (samples[0] < width)
    errors = {"exact gust 1 ms before": [], "exact gust 2 ms before": [],
              f"last {n_readings} IMU readings (linear fit)": []}
    features, targets = [], []
    for seed in seeds:
        g = gust_record(config, seed, n)  # (n * sub + 1, 2), at every physics step
        target = g[ends]
        for lag, label in ((1, "exact gust 1 ms before"), (2, "exact gust 2 ms before")):
            rho = np.array([np.corrcoef(g[lag:, i], g[:-lag, i])[0, 1] for i in range(2)])
            errors[label].append(target - rho * g[ends - lag])  # the best linear estimate from that one value
        c = np.concatenate([np.zeros((1, 2)), np.cumsum(g, axis=0)])
        # each reading's mean over its interval: a reading sampled at physics step j averages the forces of the
        # steps j - width .. j - 1, each computed at its step's start in that step's gust (TruthWorld.imu_mean)
        window_mean = (c[samples] - c[samples - width]) / width
        cols = [window_mean[last[keep] - j] for j in range(n_readings)]
        features.append(np.stack(cols, axis=-1))  # (k, 2, n_readings)
        targets.append(target[keep])
    X, y = np.concatenate(features), np.concatenate(targets)
    fitted = np.empty_like(y)
    for i in range(2):  # per axis: least squares on that axis's windows (and a constant)
        A = np.column_stack([X[:, i, :], np.ones(len(X))])
        coef, *_ = np.linalg.lstsq(A, y[:, i], rcond=None)
        fitted[:, i] = A @ coef
    errors[f"last {n_readings} IMU readings (linear fit)"] = [y - fitted]
    return {label: np.sqrt(np.mean(np.concatenate(e) ** 2, axis=0)) for label, e in errors.items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds per seed (default 60)")
    ap.add_argument("--rate", type=float, default=250.0, help="IMU rate, Hz (default 250, the px4_like IMU)")
    ap.add_argument("--readings", type=int, default=3, help="readings the estimate may use (default 3)")
    ap.add_argument("--scenarios", default="hurricane_cat5,mil_severe,mil_moderate")
    args = ap.parse_args(argv)
    print(f"floor of the step-end gust RMSE / sigma, {args.seeds} seeds x {args.duration:g} s, "
          f"averaging IMU at {args.rate:g} Hz")
    for name in args.scenarios.split(","):
        config = load_scenario(CONFIG_DIR / f"{name}.yaml")
        params = model_of(resolve("ukf_wind"), config).params  # the scenario's sigma and tau, as the filters take them
        sigma = np.array([params.sigma_u_mps, params.sigma_w_mps])
        tau = params.tau_s
        print(f"\n{name}: sigma u_g {sigma[0]:.2f}, w_g {sigma[1]:.2f} m/s; tau {tau[0]:.2f}, {tau[1]:.3f} s")
        for label, rms in floor(config, range(args.seeds), args.duration, args.rate, args.readings).items():
            u, w = rms / sigma
            print(f"  {label:<38} u_g {u:6.3f}   w_g {w:6.3f}")


if __name__ == "__main__":
    main()
