"""Per member and control step: a batched closed-loop EKF flight against bare MuJoCo stepping of the same flight.

    python benchmarks/bench_population.py [--members 10] [--duration 20] [--repeats 3] [--config hold_mil_severe]

The flight: the scenario's hold (configs/hold_mil_severe.yaml by default: the cascade holding 10 m in MIL-F-8785C
severe turbulence, the paper's position fix), one vehicle per seed 0..members-1, each flown on its own EKF
estimate, the EKFs one batched population (``quadsim.experiment.trial.run_trials``, what a campaign task runs). Its
cost, in CPU time of this process, is divided by members x control steps flown.

Against it, MuJoCo alone stepping the same physics steps of the same model (the scenario's vehicle, its RK4 and
time step, ``imu`` as the flight builds it), one ``MjData`` per member, holding hover thrust and no wind:

* ``mj_step`` called once per physics step from Python (the loop's own pattern before compiled substeps);
* ``mj_step(nstep=substeps)`` once per control step (MuJoCo's own C loop: the bare physics);
* ``mujoco.rollout`` of every member at once over the whole flight (one thread; its C loop, no Python between).

Each repeat times them in turn; the figure is the best repeat. The ratio flight / bare is the issue's measure
(target: at most 1.5). Then, for each filter of the closed-loop campaign (``--filters``), the same flight and its
population filter's own predict and update (its numpy arithmetic, the numbers of filterpy's filters): added to the
bare steps, what a flight with these numbers costs before its sensors, controller and bookkeeping; their mean over
the campaign's filters is the least that campaign's trials can cost per member and control step with these filters
at a task's population size. Where the flight's own time goes is printed too (cProfile of one more flight, its top
functions by own time): what remains above the physics.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from quadsim.config import CONFIG_DIR
from quadsim.experiment.batched_run import BatchedRun
from quadsim.experiment.trial import run_trials
from quadsim.experiment.vehicles import population
from quadsim.filters import default_params_for
from quadsim.loading import load_scenario
from quadsim.study.stamping import cpu_model


def cpu() -> str:
    """The CPU's model name and how many cores this process may use."""
    return f"{cpu_model()}, {len(os.sched_getaffinity(0))} cores usable, {os.cpu_count()} online"


def flight(config, members: int, duration_s: float, name: str = "ekf") -> tuple[float, int]:
    """CPU seconds of one batched closed-loop flight of filter ``name`` (default the EKF) over ``members`` seeds,
    and the member control steps flown."""
    params = default_params_for(name, config)
    t0 = time.process_time()
    results = run_trials(config, {seed: {name: params} for seed in range(members)}, duration_s=duration_s)
    spent = time.process_time() - t0
    flown = sum(r.flights[name].truth.n_steps for r in results.values())
    return spent, flown


def filter_arithmetic(config, members: int, duration_s: float, name: str = "ekf") -> tuple[float, float, int]:
    """``flight``'s, and the CPU seconds its population filter spends in its own predict and update (its numpy
    arithmetic, the numbers of filterpy's filters); 0 for a filter without a population over seeds."""
    spent = [0.0]
    built = BatchedRun.__init__

    def timed(self, *args, **kwargs):
        built(self, *args, **kwargs)
        for method in ("predict", "update"):
            original = getattr(self.filter, method)

            def call(*a, original=original, **k):
                t0 = time.process_time()
                try:
                    return original(*a, **k)
                finally:
                    spent[0] += time.process_time() - t0

            setattr(self.filter, method, call)

    BatchedRun.__init__ = timed
    try:
        total, flown = flight(config, members, duration_s, name)
    finally:
        BatchedRun.__init__ = built
    return total, spent[0], flown


def bare(config, members: int, n_control: int) -> dict[str, float]:
    """CPU seconds of MuJoCo alone stepping ``members`` vehicles for ``n_control`` control steps, three ways."""
    vehicles = population(config, 0, 1, members)  # the flight's worlds: one model, an MjData each
    model, substeps = vehicles[0].world.model, vehicles[0].world.substeps
    datas = [v.world.data for v in vehicles]
    hover = 0.5 * config.vehicle.mass_kg * config.vehicle.gravity_mps2
    start = []
    for d in datas:
        d.ctrl[:] = hover
        state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(model, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        start.append(state)
    out = {}

    def reset():
        for d, s in zip(datas, start):
            mujoco.mj_setState(model, d, s, mujoco.mjtState.mjSTATE_FULLPHYSICS)

    reset()
    t0 = time.process_time()
    step = mujoco.mj_step
    for _ in range(n_control):
        for d in datas:
            for _ in range(substeps):
                step(model, d)
    out["mj_step per physics step (Python loop)"] = time.process_time() - t0
    reset()
    t0 = time.process_time()
    for _ in range(n_control):
        for d in datas:
            step(model, d, nstep=substeps)
    out["mj_step(nstep) per control step (bare)"] = time.process_time() - t0
    reset()
    initial = np.stack(start)
    control = np.full((members, n_control * substeps, model.nu), hover)
    t0 = time.process_time()
    rollout.rollout([model] * members, datas[:1], initial, control)
    out["mujoco.rollout, all members at once"] = time.process_time() - t0
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=10, help="seeds flown side by side (default 10)")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per flight (default 20)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--config", default="hold_mil_severe", help="a scenario in configs/ (default hold_mil_severe)")
    ap.add_argument("--filters", type=lambda text: text.split(","), default=["oracle", "ekf", "ukf", "ukf_wind"],
                    help="the filters whose arithmetic is timed (default the closed-loop campaign's: "
                         "oracle,ekf,ukf,ukf_wind)")
    args = ap.parse_args(argv)
    config = load_scenario(CONFIG_DIR / f"{args.config}.yaml")
    substeps = config.timing.substeps
    print(f"CPU: {cpu()}")
    print(f"{args.config}: {args.members} members x {args.duration:g} s, {substeps} physics steps per control step; "
          f"CPU time per member and control step, best of {args.repeats}")
    flight(config, 2, 0.5)  # compiled kernels and caches warm
    best: dict[str, float] = {}
    flown = 0
    for _ in range(args.repeats):
        spent, flown = flight(config, args.members, args.duration)
        best["batched closed-loop EKF flight"] = min(best.get("batched closed-loop EKF flight", np.inf), spent)
        for name, t in bare(config, args.members, flown // args.members).items():
            best[name] = min(best.get(name, np.inf), t)
    steps = {name: flown if name.startswith("batched") else (flown // args.members) * args.members for name in best}
    per = {name: best[name] / steps[name] * 1e6 for name in best}
    reference = per["mj_step(nstep) per control step (bare)"]
    for name, us in per.items():
        print(f"  {name:<42} {us:8.1f} us   {us / reference:5.2f}x bare")
    print(f"flight / bare: {per['batched closed-loop EKF flight'] / reference:.2f} (target <= 1.5); "
          f"{flown} member control steps flown")
    print(f"\nthe filters of the closed-loop campaign, {args.members} members each (a task's seeds) x {args.duration:g} "
          "s: per member and control step, the flight and its filter's own predict and update (numpy: filterpy's "
          "numbers); MuJoCo's bare steps and that arithmetic alone are what a flight with these numbers costs "
          "before its sensors, controller and bookkeeping")
    least = []
    for name in args.filters:
        runs = [filter_arithmetic(config, args.members, args.duration, name) for _ in range(args.repeats)]
        total, own, steps = min(runs)
        total, own = total / steps * 1e6, own / steps * 1e6
        least.append(reference + own)
        print(f"  {name:<10} flight {total:7.1f} us ({total / reference:.2f}x bare); its arithmetic {own:6.1f} us; "
              f"bare + arithmetic {reference + own:6.1f} us ({(reference + own) / reference:.2f}x bare)")
    mean = sum(least) / len(least)
    print(f"  mean over {', '.join(args.filters)}: bare + arithmetic {mean:.1f} us per member and control step")
    profile = cProfile.Profile()
    profile.enable()
    flight(config, args.members, min(args.duration, 5.0))
    profile.disable()
    text = io.StringIO()
    pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(12)
    print("\nwhere the flight's time goes (cProfile, 5 s or less, own time):")
    lines = text.getvalue().splitlines()
    start = next((i for i, line in enumerate(lines) if "ncalls" in line), 0)
    root = str(Path(__file__).resolve().parents[1]) + "/"  # the checkout's own files by their paths in it
    print("\n".join(line.replace(root, "") for line in lines[start:] if line.strip()))


if __name__ == "__main__":
    main()
