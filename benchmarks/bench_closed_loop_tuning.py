"""Closed-loop tuning throughput: a GA population flown side by side against the same candidates flown one at a time.

    python benchmarks/bench_closed_loop_tuning.py [--config configs/hold_mil_severe.yaml] [--population 20]
                                                  [--duration 60] [--sample 3] [--filter ekf,ukf]

Every candidate flies its own vehicle with the scenario's controller in the gusts and sensor noise of seed 0.
Population: ``quadsim.tune.closed_loop_flights``, what ``quadsim.tune --cost tracking`` scores a generation with
(one MjModel, an MjData per candidate, one batched filter for all). One at a time: ``run_trial`` with one candidate
(the single closed-loop trial: filterpy's filter, its own MuJoCo world), timed on ``--sample`` candidates, which also
gives the closed-loop trial's speed in multiples of real time (target: >= 30x for the UKF, 60 s at 1 kHz physics).
Population: the default tuning and others with Q scaled by 10^U(-1, 1) and R by 10^U(-0.5, 0.5) per diagonal entry
(UKF also alpha U(0.5, 1), beta U(1, 3), kappa U(-1, 1)). A candidate-step is one candidate over one control step.
Wall and CPU time of this process are both given: other processes on the machine inflate the wall time more.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_filter_params
from quadsim.tune import closed_loop_flights


def make_population(base, name, size, rng):
    out = [base]
    for _ in range(size - 1):
        q = np.diag(base.Q) * 10.0 ** rng.uniform(-1, 1, 6)
        r = np.diag(base.R) * 10.0 ** rng.uniform(-0.5, 0.5, 2)
        extra = {"alpha": rng.uniform(0.5, 1.0), "beta": rng.uniform(1, 3), "kappa": rng.uniform(-1, 1)}
        out.append(base.replace(Q=np.diag(q), R=np.diag(r), **(extra if name == "ukf" else {})))
    return out


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    value = fn()
    return time.perf_counter() - w, time.process_time() - c, value


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=CONFIG_DIR / "hold_mil_severe.yaml")
    ap.add_argument("--population", type=int, default=20)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per flight (default 60)")
    ap.add_argument("--sample", type=int, default=3, help="candidates flown one at a time (default 3)")
    ap.add_argument("--filter", default="ekf,ukf")
    args = ap.parse_args(argv)
    config = load_scenario(args.config)
    base = default_filter_params(config)
    n = config.timing.n_control_steps(args.duration)
    print(f"{config.name}, {args.duration:g} s = {n} control steps of {config.timing.control_step_s * 1e3:g} ms "
          f"({config.timing.substeps} physics steps each), population {args.population}, one at a time on "
          f"{args.sample}")
    for name in args.filter.split(","):
        # numba compiles (or loads from its cache) the compiled loops at their first call: a tiny flight first, so
        # that the figures are the flights' own, not a one-off cost a fresh checkout pays once
        closed_loop_flights(name, make_population(base, name, 2, np.random.default_rng(0)), config, 0, 0.05)
        population = make_population(base, name, args.population, np.random.default_rng(1))
        t_p, c_p, flights = timed(lambda: closed_loop_flights(name, population, config, 0, args.duration))
        steps_p = sum(truth.n_steps for truth, _ in flights)
        sample = population[: args.sample]
        t_s, c_s, singles = timed(lambda: [run_trial(config, seed=0, duration_s=args.duration, filters={name: p})
                                           for p in sample])
        steps_s = sum(r.flights[name].truth.n_steps for r in singles)
        gap = max(abs(f["tracking_rmse_position"] - r.flights[name].score["tracking_rmse_position"])
                  / r.flights[name].score["tracking_rmse_position"]
                  for (_, f), r in zip(flights, singles) if "tracking_rmse_position" in f)
        crashed = sum(truth.status.value != "complete" for truth, _ in flights)
        print(f"\n{name}: population {steps_p / t_p:8.0f} candidate-steps/s ({t_p:6.2f} s wall, {c_p:6.2f} s CPU for "
              f"{len(population)}; {crashed} did not complete); one at a time {steps_s / t_s:7.0f} candidate-steps/s "
              f"({t_s / len(sample):.2f} s wall, {c_s / len(sample):.2f} s CPU each): "
              f"{(steps_p / t_p) / (steps_s / t_s):4.1f}x wall, {(steps_p / c_p) / (steps_s / c_s):4.1f}x CPU")
        print(f"  single closed-loop {name.upper()} trial: {args.duration * len(sample) / t_s:5.1f}x real time wall, "
              f"{args.duration * len(sample) / c_s:5.1f}x CPU (target for the UKF: >= 30x); "
              f"largest relative tracking-RMSE gap population vs single: {gap:.1e}")


if __name__ == "__main__":
    main()
