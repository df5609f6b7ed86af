"""Throughput of the turbulence generator: a 1 kHz, 600 s record (the paper's case, Von Karman).

Run: ``python benchmarks/bench_wind.py [--repeats N] [--records R]``

A "sample" is one time step of one record, i.e. one ``[u_g, w_g]`` pair (two gust values).  Times are wall-clock
and include allocating the output array: for 100 records that array is 960 MB, and the kernel has to zero its pages
on first touch; the figure "output alloc+touch" shows that floor on this machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from quadsim import wind

DT_S = 1e-3
DURATION_S = 600.0


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per case, best reported (default 3)")
    parser.add_argument("--records", type=int, default=100, help="records in the batched case (default 100)")
    args = parser.parse_args()

    params = wind.low_altitude_params(10.0, 70.0)
    turb = wind.Turbulence("von_karman", params)
    n_steps = int(round(DURATION_S / DT_S))
    turb.generate(10, DT_S, np.random.default_rng(0))  # warm-up: the discretisation is cached

    print(f"quadsim.wind benchmark: Von Karman, h = 10 m, W20 = 70 m/s, dt = {DT_S * 1e3:g} ms, "
          f"{DURATION_S:g} s = {n_steps:,} steps per record")
    print(f"{'case':<36} {'time':>9} {'samples/s':>12} {'ns/sample':>10}")

    def report(case: str, seconds: float, n_samples: int) -> None:
        rate_m = n_samples / seconds / 1e6
        print(f"{case:<36} {seconds:8.3f}s {rate_m:10.2f} M {seconds / n_samples * 1e9:9.1f}")

    seconds = best_time(lambda: turb.generate(n_steps, DT_S, np.random.default_rng(1)), args.repeats)
    report("1 record (one seed)", seconds, n_steps)
    r = args.records
    seconds = best_time(lambda: turb.generate(n_steps, DT_S, np.random.default_rng(1), n_records=r),
                        max(1, args.repeats - 1))
    report(f"{r} records at once (n_records={r})", seconds, r * n_steps)
    seconds = best_time(lambda: np.ones((r, n_steps, 2)), 1)
    report(f"  output alloc+touch ({r * n_steps * 16 / 1e6:.0f} MB)", seconds, r * n_steps)


if __name__ == "__main__":
    main()
