"""Time per filter step (predict + update) on the quadrotor model around hover.

    python benchmarks/bench_filters.py [--steps 2000] [--repeat 3] [--seed 0]

Synthetic data: the analytic model at hover with small thrust and torque variations, process noise from the
default Q, measurements with the true R (std 0.1 m). Each filter runs the same data; the table gives the
median and 95th percentile of the wall time of one ``predict(u)`` + ``update(z)``, in microseconds (of the
repeat with the lowest median, to keep other processes out of the figures), and the median CPU time of the
thread (what the step costs when the machine is shared: time spent waiting for a core is left out), beside a
plain use of filterpy for the Kalman filters (EKF: filterpy's update after a hand-written nonlinear
prediction; UKF: filterpy's UnscentedKalmanFilter calling fx once per sigma point). The particle filters run
twice, on the plain-numpy path and with the compiled kernels (``estimators.kernels``, numba), which give the
same particles (the moments to rounding): the two rows side by side are the kernels' gain.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

from estimators import EKF, UKF, ParticleFilter, RegularisedParticleFilter, kernels
from estimators.rbpf import RaoBlackwellisedParticleFilter
from estimators.model import QuadrotorModel
from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.filters import default_filter_params

MODEL = QuadrotorModel(dt_s=0.01)
#: the paper's Category 5 scenario's default tuning, as the commands build it
PARAMS = default_filter_params(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"))


def synthetic_data(n_steps, rng):
    params = PARAMS
    t = np.arange(n_steps) * MODEL.dt_s
    f0 = MODEL.params.hover_input()[0]
    us = np.column_stack([f0 * (1 + 0.02 * np.sin(3 * t)), 0.003 * np.sin(5 * t)])
    x = params.x0.copy()
    zs = []
    for u in us:
        x = MODEL.propagate(x, u) + rng.normal(size=6) * np.sqrt(np.diag(params.Q))
        zs.append(x[:2] + rng.normal(size=2) * 0.1)
    return us, np.array(zs)


class PlainEKF:
    """filterpy's EKF used directly: the nonlinear prediction written out, filterpy's update."""

    name = "ekf (plain filterpy)"

    def __init__(self, params):
        kf = ExtendedKalmanFilter(6, 2)
        kf.x, kf.P, kf.Q, kf.R = params.x0.copy(), params.P0.copy(), params.Q.copy(), params.R.copy()
        self.kf = kf

    def predict(self, u):
        kf = self.kf
        F = MODEL.transition_matrix(kf.x, u)
        kf.x = MODEL.propagate(kf.x, u)
        kf.P = F @ kf.P @ F.T + kf.Q

    def update(self, z):
        self.kf.update(z, HJacobian=lambda x: MODEL.H, Hx=lambda x: MODEL.H @ x)


class PlainUKF:
    """filterpy's UKF as documented: fx(x, dt, **fx_args) called per sigma point."""

    name = "ukf (plain filterpy)"

    def __init__(self, params):
        points = MerweScaledSigmaPoints(6, params.alpha, params.beta, params.kappa)
        kf = UnscentedKalmanFilter(6, 2, MODEL.dt_s, hx=lambda x: x[:2], fx=lambda x, dt, u: MODEL.propagate(x, u),
                                   points=points)
        kf.x, kf.P, kf.Q, kf.R = params.x0.copy(), params.P0.copy(), params.Q.copy(), params.R.copy()
        self.kf = kf

    def predict(self, u):
        self.kf.predict(u=u)

    def update(self, z):
        self.kf.update(z)


def time_steps(f, us, zs):
    """Wall and thread CPU time (us) of each step."""
    wall, cpu = np.empty(len(us)), np.empty(len(us))
    clock, thread = time.perf_counter_ns, time.thread_time_ns
    for k, (u, z) in enumerate(zip(us, zs)):
        t0, c0 = clock(), thread()
        f.predict(u)
        f.update(z)
        wall[k], cpu[k] = clock() - t0, thread() - c0
    return wall / 1e3, cpu / 1e3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="filter steps per case (default 2000)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case; the fastest is shown (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    us, zs = synthetic_data(args.steps, rng)
    params = PARAMS

    cases = [
        ("ekf", lambda: EKF(params, MODEL)),
        ("ekf (plain filterpy)", lambda: PlainEKF(params)),
        ("ukf (batched sigma points)", lambda: UKF(params, MODEL)),
        ("ukf (plain filterpy)", lambda: PlainUKF(params)),
    ]
    paths = [("numpy", False)] + ([("compiled", True)] if kernels.AVAILABLE else [])
    for n in (1000, 5000, 20000):
        for threshold in (1.0, 0.5):
            p = params.replace(n_particles=n, resample_threshold=threshold)
            for path, compiled in paths:
                cases.append((f"pf N={n} {'every step' if threshold == 1.0 else 'ESS<N/2'} {path}",
                              lambda p=p, c=compiled: ParticleFilter(p, MODEL, np.random.default_rng(args.seed),
                                                                     compiled=c)))
    for n in (1000, 5000):
        p = params.replace(n_particles=n)
        for path, compiled in paths:
            cases.append((f"rpf N={n} ESS<N/2 {path}",
                          lambda p=p, c=compiled: RegularisedParticleFilter(p, MODEL, np.random.default_rng(args.seed),
                                                                            compiled=c)))
    for n in (200, 1000):
        p = params.replace(n_particles=n)
        for path, compiled in paths:
            cases.append((f"rbpf N={n} ESS<N/2 {path}",
                          lambda p=p, c=compiled: RaoBlackwellisedParticleFilter(
                              p, MODEL, np.random.default_rng(args.seed), compiled=c)))
    if not kernels.AVAILABLE:
        print("numba is not installed: the particle filters run the numpy path only")

    print(f"{args.steps} steps per case, best of {args.repeat}, dt = {MODEL.dt_s} s; "
          "time of predict + update in microseconds")
    print(f"{'filter':<40}{'median':>10}{'p95':>10}{'mean':>10}{'CPU med':>10}")
    for label, build in cases:
        time_steps(build(), us[:200], zs[:200])  # warm-up (allocations, caches, compilation)
        runs = [time_steps(build(), us, zs) for _ in range(args.repeat)]
        wall, _ = min(runs, key=lambda r: np.median(r[0]))
        cpu = min(np.median(r[1]) for r in runs)
        print(f"{label:<40}{np.median(wall):>10.1f}{np.percentile(wall, 95):>10.1f}{wall.mean():>10.1f}{cpu:>10.1f}")

    print("\nmodel.propagate alone (the particle filter's (6, N) layout):")
    for n in (1000, 5000, 20000):
        X = np.ascontiguousarray(np.tile(params.x0, (n, 1)).T) + 0.01 * rng.standard_normal((6, n))
        u = MODEL.params.hover_input()
        ts = []
        for _ in range(200):
            t0 = time.perf_counter_ns()
            MODEL.propagate(X.T, u)
            ts.append(time.perf_counter_ns() - t0)
        print(f"  N={n:<6} median {np.median(ts) / 1e3:8.1f} us")


if __name__ == "__main__":
    main()
