"""Physics throughput of quadsim's truth world against a bare ``mj_step`` loop on the same model.

    python benchmarks/bench_sim.py [--seconds 20]

Both loops step one physics step per Python call (the truth world must, to let the hook write the wind each step),
in the same process, alternating, best of several repeats. Goal: wrapper overhead under 30%.
"""

import argparse
import dataclasses
import time

import mujoco
import numpy as np

from quadsim.config import ScenarioConfig
from quadsim.world.truth import TruthWorld
from quadsim.filters import model_params


def bare_loop(model, data, n_steps):
    mj_step = mujoco.mj_step  # bound once, as the truth world does: the fairest bare loop
    for _ in range(n_steps):
        mj_step(model, data)


def truth_world_loop(world, command, hook, n_control):
    for _ in range(n_control):
        world.step(command, hook)
        world.state()


def best_rate(fn, n_physics, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n_physics / best


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per repeat")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    config = ScenarioConfig()
    world = TruthWorld(config.vehicle, config.timing)
    world.reset(config.initial_state.as_array())
    command = model_params(config).hover_input()
    n_control = config.timing.n_control_steps(args.seconds)
    n_physics = n_control * world.substeps
    body = world.body_id

    def noop_hook(data, step):
        pass

    def wrench_hook(data, step):
        data.xfrc_applied[body, 0] = 0.0

    bare_model = world.model
    bare_data = mujoco.MjData(bare_model)
    bare_data.qpos[1] = 10.0
    bare_data.ctrl[:] = command[0] / 2

    rates = {
        "bare mj_step loop": best_rate(lambda: bare_loop(bare_model, bare_data, n_physics), n_physics, args.repeats),
        "truth world, no-op hook": best_rate(lambda: truth_world_loop(world, command, noop_hook, n_control),
                                             n_physics, args.repeats),
        "truth world, hook writing xfrc_applied": best_rate(
            lambda: truth_world_loop(world, command, wrench_hook, n_control), n_physics, args.repeats),
        "truth world, no hook (nstep in C)": best_rate(lambda: truth_world_loop(world, command, None, n_control),
                                                        n_physics, args.repeats),
    }
    bare = rates["bare mj_step loop"]
    print(f"physics steps per second ({args.seconds:g} s simulated per repeat, best of {args.repeats}):")
    for name, rate in rates.items():
        print(f"  {name:42s} {rate:12,.0f}   overhead vs bare: {bare / rate - 1:+6.1%}")
    wind_against_calm()


def wind_against_calm(duration_s: float = 60.0):
    """Wall time of a whole truth run (simulate_truth) in the paper's hurricane against the same run in calm air."""
    from quadsim.config import CONFIG_DIR
    from quadsim.loading import load_scenario
    from quadsim.experiment.loop import simulate_truth

    hurricane = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    calm = dataclasses.replace(hurricane, wind=dataclasses.replace(hurricane.wind, model="none"))
    times = {}
    for name, config in (("calm (no hook, nstep in C)", calm), ("hurricane (turbulence + drag hook)", hurricane)):
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            simulate_truth(config, seed=0, duration_s=duration_s)
            best = min(best, time.perf_counter() - t0)
        times[name] = best
    print(f"a {duration_s:g} s truth run, best of 3:")
    for name, t in times.items():
        print(f"  {name:36s} {t:6.3f} s  ({duration_s / t:5.0f}x real time)")


if __name__ == "__main__":
    main()
