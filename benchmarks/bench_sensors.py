"""What the sensors cost the filters: time per control step with the paper's position fix, with an IMU's gyro
fused at 250 Hz, and with the px4_like sensors, and the time of one update of each kind.

    python benchmarks/bench_sensors.py [--duration 10] [--repeat 3] [--seed 1] [--filter ekf,ukf,...]

The target: fusing a 250 Hz IMU costs at most twice the position fix, per EKF/UKF control step.

Three sensor sets on the paper's scenario (configs/hurricane_cat5.yaml, open loop, ``--duration`` s, one seed):

  paper      the position fix at every control step (100 Hz): one update per step
  imu        the same fix and an IMU at 250 Hz; the model-based filters (ekf, ukf) fuse its gyro, the step's 2 or 3
             readings as one update beside the fix; the strapdown filters predict with it instead
  px4_like   IMU 250 Hz, barometer 50 Hz, GNSS 10 Hz with 0.1 s latency (the preset of ``--sensors px4_like``):
             the delayed GNSS fix is fused by going back and predicting forward again

Each (filter, sensor set) replays the same flight's commands and readings, in turn, ``--repeat`` times; the
figures are of the repeat with the lowest median, to keep the other processes of a shared machine out of them.
Two measurements of the step:

  loop       ``EstimatorRun.step_time_s``, as every trial records it: predict, the updates, and (px4_like) the
             copies kept for delayed readings and the re-propagation when one arrives
  filter     ``predict`` and each ``update`` timed on their own, by calling the filter directly with the same
             readings in the same order (no delayed-reading handling: the GNSS fix is fused when it arrives);
             this gives the time of one update of each kind, and of the copy of the filter that the loop keeps
             after every step when a sensor has latency (px4_like)
  sum        the medians of one call of each kind, weighted by the calls per step: predict + sum over the
             sensors of (updates per step x one update); the least disturbed by other processes

Figures are wall times in microseconds; nothing here asserts on time (a loaded machine would fail it).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time
from collections import defaultdict

import numpy as np

from quadsim.config import CONFIG_DIR, ConfigError, ImuConfig, SensorConfig, with_sensor_preset
from quadsim.loading import load_scenario
from quadsim.experiment.estimator_run import EstimatorRun
from quadsim.experiment.loop import replay
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_params_for
from quadsim.filters import resolve

SCENARIO = CONFIG_DIR / "hurricane_cat5.yaml"
MODEL_BASED = ("ekf", "ukf")
STRAPDOWN = ("ekf_strapdown", "ukf_strapdown")


def sensor_sets() -> dict:
    """The scenario with each sensor set, by label."""
    paper = load_scenario(SCENARIO)
    imu = dataclasses.replace(paper, name=f"{paper.name}+imu",
                              sensors=SensorConfig(position_std_m=paper.sensors.position_std_m, imu=ImuConfig()))
    return {"paper": paper, "imu": imu, "px4_like": with_sensor_preset(paper, "px4_like")}


def arrivals_of(result, n: int) -> list[list]:
    """The ``(sensor, z, sample_time_s)`` delivered after each control step, oldest first (as the loop hands them)."""
    out: list[list] = [[] for _ in range(n)]
    for name, rec in result.sensors.items():
        for k, z, t in zip(rec.step.tolist(), rec.z, rec.time_s.tolist()):
            out[k].append((name, z, t))
    for now in out:
        now.sort(key=lambda r: r[2])
    return out


def runs_on(name: str, config, seed: int) -> bool:
    """Whether the filter can fly with these sensors (a strapdown filter needs an IMU)."""
    try:
        EstimatorRun(name, resolve(name), default_params_for(name, config), config, seed, 1)
    except ConfigError:
        return False
    return True


def time_loop(name: str, config, seed: int, result) -> np.ndarray:
    """``EstimatorRun.step_time_s`` (s) of one replay of the flight."""
    run = EstimatorRun(name, resolve(name), default_params_for(name, config), config, seed, result.truth.n_steps)
    replay(result.vehicles[0], [run], config.timing.control_step_s)
    if run.error:
        raise RuntimeError(f"{name} on {config.name}: {run.error}")
    return run.step_time_s


def time_filter(name: str, config, seed: int, result, arrivals) -> tuple[np.ndarray, dict[str, list]]:
    """The filter alone: wall time (s) of each step's predict and updates, and of each update by sensor."""
    run = EstimatorRun(name, resolve(name), default_params_for(name, config), config, seed, result.truth.n_steps)
    f, clock = run.filter, time.perf_counter
    steps, by_sensor = np.empty(result.truth.n_steps), defaultdict(list)
    for k, now in enumerate(arrivals):
        # the same input and measurements EstimatorRun.step builds, built before the clock starts (a late reading
        # fused as it arrives)
        u, fused, late = run._inputs(k, (k + 1) * run.dt_s, result.truth.command[k], now)
        fused += [reading for _, reading in late]
        with np.errstate(all="ignore"):
            t0 = clock()
            f.predict(u)
            t_step = clock() - t0
            by_sensor["predict"].append(t_step)
            for sensor, m in fused:
                t0 = clock()
                f.update(m)
                dt = clock() - t0
                by_sensor[sensor].append(dt)
                t_step += dt
        steps[k] = t_step
        if run._history is not None:  # what the loop adds per step for delayed readings: a copy of the filter
            t0 = clock()
            copy.deepcopy(f)
            by_sensor["copy"].append(clock() - t0)
    return steps, by_sensor


def per_step_sum(per_kind: dict) -> float:
    """predict + sum of (updates per step x median update) (us), from the best repeat of each kind; a sensor that
    is not fused (the strapdown filters' IMU, their input) adds nothing. A step's readings of one sensor are one
    update (their mean: ``EstimatorRun._current``)."""
    def med(kind):
        return min(np.median(ts) for ts in per_kind[kind])
    steps = len(per_kind["predict"][0])
    return med("predict") + sum(len(per_kind[s][0]) / steps * med(s) for s in per_kind if s not in ("predict", "copy"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per replay (default 10)")
    ap.add_argument("--repeat", type=int, default=3, help="replays per case; the fastest is shown (default 3)")
    ap.add_argument("--seed", type=int, default=1, help="the flight's seed (default 1: the vehicle flies 10 s)")
    ap.add_argument("--filter", default=",".join(MODEL_BASED + STRAPDOWN),
                    help="comma-separated filters (default: ekf,ukf,ekf_strapdown,ukf_strapdown; the strapdown "
                         "ones run only with an IMU)")
    args = ap.parse_args(argv)
    names = [s.strip() for s in args.filter.split(",") if s.strip()]

    flights = {}
    for label, config in sensor_sets().items():
        result = run_trial(config, seed=args.seed, duration_s=args.duration, filters={})
        flights[label] = (config, result, arrivals_of(result, result.truth.n_steps))
    cases = [(name, label) for name in names for label in flights if runs_on(name, flights[label][0], args.seed)]

    loop, direct, updates = defaultdict(list), defaultdict(list), defaultdict(lambda: defaultdict(list))
    for case in cases:  # warm-up: imports, allocations, caches
        config, result, arrivals = flights[case[1]]
        time_loop(case[0], config, args.seed, result)
    for _ in range(args.repeat):  # interleaved, so that a busy spell of the machine spreads over every case
        for name, label in cases:
            config, result, arrivals = flights[label]
            loop[name, label].append(time_loop(name, config, args.seed, result) * 1e6)
            steps, by_sensor = time_filter(name, config, args.seed, result, arrivals)
            direct[name, label].append(steps * 1e6)
            for sensor, ts in by_sensor.items():
                updates[name, label][sensor].append(np.asarray(ts) * 1e6)

    def best(runs):
        return min(runs, key=np.median)

    n = flights["paper"][1].truth.n_steps
    print(f"{SCENARIO.name}, open loop, {args.duration:g} s ({n} control steps of "
          f"{flights['paper'][0].timing.control_step_s * 1e3:g} ms), seed {args.seed}, best of {args.repeat}; "
          "wall time per control step in microseconds")
    if flights["paper"][1].truth.status.failed:
        print(f"(seed {args.seed}: the vehicle reached the ground at {n * flights['paper'][0].timing.control_step_s:g} s;"
              " the replays stop there)")
    print("\nreadings per control step (mean):")
    rates = {}
    for label, (config, result, arrivals) in flights.items():
        counts = defaultdict(int)
        for now in arrivals:
            for sensor, _, _ in now:
                counts[sensor] += 1
        rates[label] = {s: c / len(arrivals) for s, c in counts.items()}
        print(f"  {label:<10}" + "  ".join(f"{s} {r:.2f}" for s, r in rates[label].items()))

    print(f"\n{'filter':<16}{'sensors':<10}{'loop median':>13}{'loop p95':>10}{'loop mean':>11}"
          f"{'filter median':>15}{'filter mean':>13}")
    for name, label in cases:
        a, b = best(loop[name, label]), best(direct[name, label])
        print(f"{name:<16}{label:<10}{np.median(a):>13.1f}{np.percentile(a, 95):>10.1f}{a.mean():>11.1f}"
              f"{np.median(b):>15.1f}{b.mean():>13.1f}")

    print("\none call of the filter, median (us), by kind:")
    kinds = ["predict", "position", "imu", "barometer", "gnss", "copy"]
    print(f"{'filter':<16}{'sensors':<10}" + "".join(f"{k:>11}" for k in kinds))
    for name, label in cases:
        per = updates[name, label]
        cells = [f"{np.median(best(per[k])):>11.1f}" if k in per else f"{'-':>11}" for k in kinds]
        print(f"{name:<16}{label:<10}" + "".join(cells))

    print("\ntarget: per control step, fusing the 250 Hz IMU (sensors 'imu') costs at most 2x the position fix "
          "alone ('paper').\nRatio imu / paper of the median step (the mean's ratio in brackets: the mean takes in "
          "the other processes' interruptions):")
    for name in names:
        if (name, "paper") not in loop or (name, "imu") not in loop:
            continue
        ratios = {}
        for kind, runs in (("loop", loop), ("filter", direct)):
            a, b = best(runs[name, "imu"]), best(runs[name, "paper"])
            ratios[kind] = np.median(a) / np.median(b), a.mean() / b.mean()
        sums = {label: per_step_sum(updates[name, label]) for label in ("paper", "imu")}
        p4, pp = best(loop[name, "px4_like"]), best(loop[name, "paper"])
        r_sum = sums["imu"] / sums["paper"]
        measured = (ratios["loop"][0], ratios["filter"][0], r_sum)
        # the three estimates scatter by some 10% on a shared machine: one verdict only when they agree
        verdict = ("holds" if max(measured) <= 2.0 else "does not hold" if min(measured) > 2.0
                   else "at the limit (the estimates fall either side of 2x)")
        print(f"  {name:<6} loop {ratios['loop'][0]:.2f}x ({ratios['loop'][1]:.2f}x), filter "
              f"{ratios['filter'][0]:.2f}x ({ratios['filter'][1]:.2f}x), sum {r_sum:.2f}x "
              f"({sums['paper']:.0f} -> {sums['imu']:.0f} us): {verdict};  px4_like / paper, loop: "
              f"{np.median(p4) / np.median(pp):.2f}x ({p4.mean() / pp.mean():.2f}x)")

if __name__ == "__main__":
    main()
