"""Campaign throughput: trials per second with 1 and 2 local workers, and the paper-scale campaign's wall time.

    python benchmarks/bench_campaign.py [--seeds 8] [--duration 10] [--repeats 3] [--full-out DIR]

1. Scaling: the same trials (the paper's scenario, ``--seeds`` seeds x EKF, UKF, PF with 5000 particles,
   ``--duration`` s each) on LocalClusters of 1 and of 2 single-threaded worker processes, in turn, ``--repeats``
   times. The clock runs from submitting the trials to storing the last result, on warm clusters (each worker has
   imported the package and run one short trial). Target on a 2-core machine: 2 workers at least 1.7x the
   trials/s of 1. It also prints how busy the workers were (Dask's overhead) and how much slower a trial runs
   beside another one (what the shared machine costs).
2. The paper-scale campaign: 100 seeds x EKF, UKF, PF x 60 s at configs/hurricane_cat5.yaml on 2 workers. With
   ``--full-out DIR`` it runs in full through the command line (``python -m quadsim.campaign``, wall time from
   start to report, resumable in DIR); without it, the time is EXTRAPOLATED from 4 seeds (12 trials) at 60 s:
   their summed trial times x 25 / 2 workers, plus the measured cluster start-up, and labelled so.
"""

import argparse
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from quadsim.campaign import TrialStore, dask_client, plan_trials, run_campaign, run_spec
from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario

CAT5 = CONFIG_DIR / "hurricane_cat5.yaml"
FILTERS = ["ekf", "ukf", "pf"]


def specs_for(seeds: range, duration_s: float):
    return plan_trials([(str(CAT5), load_scenario(CAT5))], FILTERS, {}, seeds, duration_s)


def warm(client) -> None:
    """Import the package and run one short trial on every worker, so that start-up is not timed."""
    (spec,) = plan_trials([(str(CAT5), load_scenario(CAT5))], ["ekf"], {}, range(1), 0.2)
    for address in client.scheduler_info()["workers"]:
        client.submit(run_spec, spec, workers=[address], pure=False).result()


@dataclass(frozen=True)
class Timing:
    workers: int
    elapsed_s: float  # submit to last stored result
    trial_s: float  # sum of the trials' own wall times, measured in the workers
    n_trials: int

    @property
    def trials_per_s(self) -> float:
        return self.n_trials / self.elapsed_s

    @property
    def busy(self) -> float:
        """Fraction of the workers' time spent in trials: sum of trial times / (workers x elapsed)."""
        return self.trial_s / (self.workers * self.elapsed_s)


def time_campaign(client, workers: int, specs) -> Timing:
    with tempfile.TemporaryDirectory() as tmp:
        store = TrialStore(Path(tmp))
        t0 = time.perf_counter()
        outcome = run_campaign(specs, store, client)
        elapsed = time.perf_counter() - t0
        assert outcome.n_run == len(specs) and not outcome.failures, outcome
        return Timing(workers, elapsed, float(store.table(specs).wall_time_s.sum()), len(specs))


def started(stack: ExitStack, workers: int):
    """A warm LocalCluster client, closed with ``stack``, and its start-up time (s)."""
    t0 = time.perf_counter()
    client = stack.enter_context(dask_client(None, workers=workers))
    client.wait_for_workers(workers)
    startup = time.perf_counter() - t0
    warm(client)
    return client, startup


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=8, help="seeds of the scaling test (x 3 filters)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per trial of the scaling test")
    p.add_argument("--repeats", type=int, default=3, help="alternating repeats of the scaling test")
    p.add_argument("--full-out", type=Path, default=None, metavar="DIR",
                   help="run the 100-seed campaign in full into DIR (about 10 minutes on 2 cores)")
    args = p.parse_args()

    specs = specs_for(range(args.seeds), args.duration)
    print(f"1. scaling: {len(specs)} trials ({args.seeds} seeds x EKF, UKF, PF 5000 particles, {args.duration:g} s, "
          f"{CAT5.name}), warm cluster")
    # This VM shares its CPUs with neighbours, and their load drifts over minutes: run 1 and 2 workers in turn,
    # both clusters up, and compare the best of each (the least disturbed), as well as each adjacent pair.
    runs = {1: [], 2: []}
    with ExitStack() as stack:
        clusters = {w: started(stack, w) for w in (1, 2)}
        for _ in range(args.repeats):
            for w in (1, 2):
                runs[w].append(time_campaign(clusters[w][0], w, specs))
    best = {w: max(runs[w], key=lambda t: t.trials_per_s) for w in runs}
    for w, t in best.items():
        print(f"   {w} worker{'s' * (w > 1)}: {t.trials_per_s:6.3f} trials/s, best of {args.repeats} "
              f"({t.elapsed_s:.1f} s; workers {t.busy:.0%} busy in trials; cluster start-up {clusters[w][1]:.1f} s, "
              "not counted)")
    ratio = best[2].trials_per_s / best[1].trials_per_s
    pairs = [b.trials_per_s / a.trials_per_s for a, b in zip(runs[1], runs[2])]
    print(f"   2 workers / 1 worker: {ratio:.2f}x, best against best (target >= 1.7x) "
          f"{'OK' if ratio >= 1.7 else 'BELOW TARGET'}; adjacent pairs: {', '.join(f'{r:.2f}x' for r in pairs)}")
    mean_trial = {w: best[w].trial_s / best[w].n_trials for w in best}
    print(f"   mean trial time in a worker: {mean_trial[1]:.2f} s alone, {mean_trial[2]:.2f} s beside another "
          f"({mean_trial[2] / mean_trial[1] - 1:+.0%}: what the two cores lose to sharing, not to Dask)")

    print("2. 100 seeds x EKF, UKF, PF x 60 s at hurricane_cat5 (300 trials), 2 workers:")
    if args.full_out is not None:
        cmd = [sys.executable, "-m", "quadsim.campaign", "--filter", ",".join(FILTERS), "--seeds", "100",
               "--duration", "60", "--config", str(CAT5), "--out", str(args.full_out), "--no-progress"]
        t0 = time.perf_counter()
        status = subprocess.run(cmd).returncode
        print(f"   MEASURED in full (command line, start to report): {time.perf_counter() - t0:.0f} s, exit status "
              f"{status} (re-running skips finished trials: run into an empty DIR to time it)")
    else:
        subset = specs_for(range(4), 60.0)
        with ExitStack() as stack:
            client, startup = started(stack, 2)
            t = time_campaign(client, 2, subset)
        # A long campaign keeps both workers busy to the end; a short one idles on its last PF. Extrapolate the
        # trials' own times, not the short run's elapsed time.
        estimate = startup + t.trial_s * 100 / 4 / 2
        print(f"   EXTRAPOLATED from {len(subset)} trials at 60 s (4 seeds): {t.trial_s / 4:.1f} s of trial time per "
              f"seed -> 100 seeds / 2 workers + {startup:.1f} s start-up = about {estimate / 60:.1f} min "
              f"(run with --full-out DIR to measure it)")


if __name__ == "__main__":
    main()
