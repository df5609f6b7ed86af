"""GA tuning throughput: a population scored in one batched pass against the single filters run in a loop.

    python benchmarks/bench_tuning.py [--population 50] [--duration 30] [--particles 1000] [--sample 10]

Data: the MuJoCo truth of hurricane_cat5 (seed 0): its commands and position measurements, what
``quadsim.tune`` scores candidates on. Population: the default tuning and others with Q scaled by
10^U(-2, 2) and R by 10^U(-1, 1) per diagonal entry (UKF also alpha U(0.3, 1), beta U(0, 3), kappa U(-1, 2)).
One evaluation is one candidate over one trajectory of ``--duration`` seconds (3000 steps at 30 s).

* EKF, UKF: evaluations per second, ``estimators.batched.run_population`` against a loop of the single
  filters (``estimators.EKF`` / ``UKF`` on filterpy), the loop timed on ``--sample`` candidates. Goal >= 10x.
* PF (``--particles``, systematic, ESS threshold ``--threshold``, default 0.5): seconds per generation (the
  whole population over one trajectory) and where they go. Goal: 100 generations x 50 candidates x 30 s in
  30 minutes, <= 18 s each.

The sampled candidates are also checked: batched minus single (max |difference|; 0 for the PF). Wall and CPU
time of this process are both given: other processes on the machine inflate the wall time more.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import estimators.batched as batched
import estimators.resampling as resampling
from estimators import EKF, UKF, ParticleFilter
from estimators.batched import BatchedEKF, BatchedUKF, run_population
from estimators.particle import ParticlePopulation

KINDS = {"ekf": BatchedEKF, "ukf": BatchedUKF, "pf": ParticlePopulation}
from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_filter_params, filter_model


def make_population(base, name, size, rng):
    out = [base]
    for _ in range(size - 1):
        q = np.diag(base.Q) * 10.0 ** rng.uniform(-2, 2, 6)
        r = np.diag(base.R) * 10.0 ** rng.uniform(-1, 1, 2)
        extra = {"alpha": rng.uniform(0.3, 1.0), "beta": rng.uniform(0, 3), "kappa": rng.uniform(-1, 2)}
        out.append(base.replace(Q=np.diag(q), R=np.diag(r), **(extra if name == "ukf" else {})))
    return out


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    value = fn()
    return time.perf_counter() - w, time.process_time() - c, value


def run_single(f, commands, measurements):
    xs = np.empty((len(commands), 6))
    for k in range(len(commands)):
        f.predict(commands[k])
        f.update(measurements[k])
        xs[k] = f.x
    return xs


class TimedModel:
    """The filter model with a stopwatch on ``propagate``."""

    def __init__(self, model):
        self.model, self.dt_s, self.H, self.seconds = model, model.dt_s, model.H, 0.0

    def propagate(self, x, u):
        t0 = time.perf_counter()
        out = self.model.propagate(x, u)
        self.seconds += time.perf_counter() - t0
        return out

    def transition_matrix(self, x, u):
        return self.model.transition_matrix(x, u)


def pf_breakdown(population, model, commands, measurements):
    """Seconds of one instrumented batched PF run, by part."""
    timed_model = TimedModel(model)
    parts = {"resampling indices": 0.0}
    resample_rows = resampling.resample_rows

    def timed_resample(*args, **kwargs):
        t0 = time.perf_counter()
        out = resample_rows(*args, **kwargs)
        parts["resampling indices"] += time.perf_counter() - t0
        return out

    resampling.resample_rows = timed_resample
    try:
        f = batched.BatchedPF(population, timed_model, np.random.default_rng(0))
        t_predict = t_update = 0.0
        for k in range(len(commands)):
            t0 = time.perf_counter()
            f.predict(commands[k])
            t1 = time.perf_counter()
            f.update(measurements[k])
            t_predict += t1 - t0
            t_update += time.perf_counter() - t1
    finally:
        resampling.resample_rows = resample_rows
    parts = {"model.propagate": timed_model.seconds,
             "process noise (draw, scale, add)": t_predict - timed_model.seconds,
             "weights, ESS, means, gather": t_update - parts["resampling indices"],
             **parts}
    return parts, int(f.n_resamples.sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=50)
    ap.add_argument("--duration", type=float, default=30.0, help="trajectory length, s (default 30)")
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--threshold", type=float, default=0.5, help="PF resampling threshold (default 0.5)")
    ap.add_argument("--sample", type=int, default=10, help="candidates timed one at a time (default 10)")
    ap.add_argument("--filter", default="ekf,ukf,pf")
    args = ap.parse_args(argv)

    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    trial = run_trial(config, seed=0, duration_s=args.duration)  # the truth and readings of quadsim.run --seed 0
    truth, measurements = trial.truth, trial.measurement
    commands, model = truth.command, filter_model(config)
    base = default_filter_params(config)
    n_steps, P = len(commands), args.population
    print(f"{config.name}, {args.duration:g} s = {n_steps} steps per evaluation, population {P}, "
          f"sequential loop timed on {args.sample} candidates")

    for name in args.filter.split(","):
        rng = np.random.default_rng(1)
        if name == "pf":
            base_pf = base.replace(n_particles=args.particles, resample_threshold=args.threshold)
            pop = make_population(base_pf, name, P, rng)
            t_b, c_b, est = timed(lambda: run_population(ParticlePopulation, pop, model, commands, measurements, seed=0))
            sample = pop[:args.sample]
            t_s, c_s, single = timed(lambda: [run_single(ParticleFilter(p, model, np.random.default_rng(0)), commands,
                                                         measurements) for p in sample])
        else:
            pop = make_population(base, name, P, rng)
            t_b, c_b, est = timed(lambda: run_population(KINDS[name], pop, model, commands, measurements))
            cls = EKF if name == "ekf" else UKF
            sample = pop[:args.sample]
            t_s, c_s, single = timed(lambda: [run_single(cls(p, model), commands, measurements) for p in sample])
        diff = max(float(np.nanmax(np.abs(est[i] - s))) for i, s in enumerate(single))
        ev_b, ev_s = P / t_b, len(sample) / t_s
        print(f"\n{name}: batched {ev_b:8.1f} evals/s ({t_b:6.2f} s wall, {c_b:6.2f} s CPU for {P}); "
              f"one at a time {ev_s:6.2f} evals/s ({t_s / len(sample):.3f} s wall, {c_s / len(sample):.3f} s CPU "
              f"each): {ev_b / ev_s:5.1f}x wall, {(P / c_b) / (len(sample) / c_s):5.1f}x CPU; "
              f"max |batched - single| = {diff:.2e}")
        if name == "pf":
            per_gen = t_b * 3000 / n_steps
            print(f"  PF generation ({P} x {args.particles} particles x 30 s, resampling threshold "
                  f"{args.threshold:g}): {per_gen:.1f} s wall, {c_b * 3000 / n_steps:.1f} s CPU -> 100 generations {per_gen * 100 / 60:.1f} min "
                  f"(goal <= 18 s, 30 min)")
            parts, n_resamples = pf_breakdown(pop, model, commands, measurements)
            total = sum(parts.values())
            print(f"  where the time goes (instrumented run, {n_resamples / n_steps:.1f} of {P} candidates "
                  f"resample per step):")
            for label, seconds in parts.items():
                print(f"    {label:<36}{seconds / n_steps * 1e3:7.2f} ms/step  {100 * seconds / total:5.1f}%")


if __name__ == "__main__":
    main()
