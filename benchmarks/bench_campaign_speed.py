"""Campaign wall time: this code against the code of an earlier commit (one trial per task, the truth flown anew
for each filter), side by side, on the same campaigns.

    python benchmarks/bench_campaign_speed.py [--seeds 100] [--duration 60] [--repeats 1] [--workers 2]
        [--old-commit bcf5c77 | --old-tree DIR] [--campaign a b]

Two campaigns, the issue's targets:

(a) the paper's scenario (configs/hurricane_cat5.yaml, ``python -m quadsim.run``'s default), open loop, EKF, UKF
    and PF (5000 particles, the default): one truth per seed, replayed by each filter;
(b) closed loop, configs/hold_mil_severe.yaml (the cascade holding 10 m), oracle, EKF, UKF and UKF_wind: each
    filter flies its own vehicle, side by side.

Each campaign runs through the command line, ``python -m quadsim.campaign ... --workers 2`` into an empty folder,
once with the earlier code (``--old-commit``, checked out for the run into a temporary worktree of this
repository and removed after it, or an existing checkout ``--old-tree``) and once with this checkout's, in turn
(the order swapped at every repeat), in the same Python environment; the clock runs from the command's start to
its exit (cluster start-up, trials, table and report). It prints each run's wall time and its CPU time (user + system of the command and its worker processes, which a
busy neighbour disturbs less than the wall clock), and first each code's fixed cost (the same campaign at one
seed and one control step: imports, cluster start-up, table and report), which dominates a small run: the
trials' own part is the difference. The machine's load drifts: compare the ratio of adjacent runs, and run on a
quiet machine. Each pair's rows are compared too, column by column but the timing ones, the hashes and the data
digest (a trial's result must not depend on how it was batched).

For (b) it prints the member control steps the trials flew and the CPU time per member and control step of each
run, to set beside what the population part (``bench_population.py``) gives for MuJoCo's bare steps and each
filter's own arithmetic: if that exceeds a fifth of the old run's figure, 5x is out of reach with these filters'
numbers at that population size.

For (a) it also prints the floor the particle filter sets: the PF's process-noise normals (numpy's ziggurat, drawn
bit for bit as the PF's numbers require) and the two tangents per particle of its RK4 step (numpy's tan), timed
in this process at 5000 particles, times the PF steps the new run's trials filtered (each flight until its crash),
over the workers. No campaign
of those trials with this PF can take less wall time, whatever the rest costs: the old run's trials over that
floor is the most (a) can gain.
"""

import argparse
import functools
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from quadsim.study.stamping import cpu_model

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGNS = {
    "a": ("configs/hurricane_cat5.yaml", ["ekf", "ukf", "pf"], "the paper's scenario, open loop"),
    "b": ("configs/hold_mil_severe.yaml", ["oracle", "ekf", "ukf", "ukf_wind"], "closed loop, MIL severe hold"),
}
#: columns that differ between two runs of the same trial by different code or on a different load: the timings,
#: the code's digest, the paths and hashes (the scenario's fields grew since), and the data digest (bcf5c77
#: digested an open-loop truth's states and measurements, this code the seed's gusts, open loop as closed)
IGNORED = {"step_time_us_median", "step_time_us_p95", "wall_time_s", "worker", "code_digest", "trial_id",
           "config_path", "config_hash", "params_hash", "truth_digest"}


def cpu() -> str:
    """The CPU's model name and how many cores this process may use."""
    return f"{cpu_model()}, {len(os.sched_getaffinity(0))} cores usable, {os.cpu_count()} online"


#: the environment of a run: no PYTHONPATH, so that ``-m`` imports the code of the folder it runs in
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


@functools.cache
def filter_option(tree: Path) -> str:
    """The command's option naming the filters in ``tree``'s code (``--filters`` before it was ``--filter``)."""
    text = subprocess.run([sys.executable, "-m", "quadsim.campaign", "--help"], cwd=tree, env=ENV,
                          capture_output=True, text=True).stdout
    return "--filters" if "--filters" in text else "--filter"


def run(tree: Path, campaign: str, seeds: int, duration_s: float, workers: int, out: Path) -> tuple[float, float]:
    """Wall time and CPU time (s; user + system of the command and its worker processes) of the campaign run by
    the code in ``tree`` (the command's own imports: ``-m`` from there)."""
    config, filters, _ = CAMPAIGNS[campaign]
    cmd = [sys.executable, "-m", "quadsim.campaign", filter_option(tree), ",".join(filters), "--seeds", str(seeds),
           "--duration", f"{duration_s:g}", "--config", str(tree / config), "--workers", str(workers), "--out",
           str(out), "--no-progress"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    result = subprocess.run(cmd, cwd=tree, env=ENV, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    if result.returncode != 0:
        sys.exit(f"{tree}: the campaign failed (exit status {result.returncode}):\n{result.stderr}")
    return elapsed, cpu_s


def compare(old: Path, new: Path) -> str:
    """Whether two campaigns' tables hold the same rows (matched by scenario, seed and filter)."""
    a, b = (pd.read_parquet(d / "trials.parquet") for d in (old, new))
    key = ["scenario", "seed", "filter"]
    a, b = a.sort_values(key).reset_index(drop=True), b.sort_values(key).reset_index(drop=True)
    if len(a) != len(b) or not a[key].equals(b[key]):
        return f"DIFFERENT trials ({len(a)} rows against {len(b)})"
    differ = []
    for column in sorted((set(a) | set(b)) - IGNORED):
        if column not in a or column not in b:
            differ.append(f"{column} (in one table only)")
            continue
        x, y = a[column], b[column]
        same = (x == y) | (x.isna() & y.isna())
        if not same.all():
            differ.append(f"{column} ({int((~same).sum())} rows)")
    digests = f"code digests {'/'.join(sorted(set(a.code_digest)))} and {'/'.join(sorted(set(b.code_digest)))}"
    return f"identical rows, {digests}" if not differ else f"rows DIFFER in {', '.join(differ)}; {digests}"


def pf_floor_s_per_step(n_particles: int = 5000, repeats: int = 300) -> float:
    """CPU seconds per step of what a bootstrap PF of ``n_particles`` six-state particles must compute whatever the
    loop around it: six normals per particle (the compiled ziggurat, ``estimators.kernels.fill_normals``) and two
    tangents per particle (``half_angle_tangents``), best of ``repeats``."""
    from estimators import kernels

    if not kernels.AVAILABLE:
        return float("nan")
    noise = np.empty(6 * n_particles)
    state = np.array([1, 2, 3, 4], dtype=np.uint64)
    X = np.random.default_rng(0).normal(scale=0.1, size=(6, 1, n_particles))
    t1, te = np.empty((1, n_particles)), np.empty((1, n_particles))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        kernels.fill_normals(state, noise)
        kernels.half_angle_tangents(X[4], X[5], 0.01, 0.01, 0.057, t1, te)
        best = min(best, time.process_time() - t0)
    return best


def filtered_steps(table: pd.DataFrame, name: str) -> int:
    """The control steps filter ``name`` ran over in a campaign's trials: each flight's until its crash, if it
    crashed (``n_steps`` is what was planned)."""
    rows = table[table["filter"] == name]
    crash = pd.to_numeric(rows["crash_time_s"], errors="coerce").to_numpy(dtype=float)
    planned = rows["n_steps"].to_numpy(dtype=float)
    flown = np.where(np.isfinite(crash), np.minimum(np.ceil(crash / rows["control_step_s"].to_numpy() - 1e-9),
                                                     planned), planned)
    return int(flown.sum())


def old_worktree(commit: str, where: Path) -> Path:
    """A detached worktree of ``commit`` of this repository at ``where``."""
    result = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), commit],
                            capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f"--old-commit {commit}: cannot check it out ({result.stderr.strip().splitlines()[-1]})")
    return where


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=100, help="seeds per campaign (default: 100)")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds per trial (default: 60)")
    p.add_argument("--repeats", type=int, default=1, help="alternating pairs per campaign (default: 1)")
    p.add_argument("--workers", type=int, default=2, help="local worker processes of each run (default: 2)")
    p.add_argument("--old-commit", default="bcf5c77",
                   help="the earlier code's commit, checked out into a temporary worktree (default: bcf5c77)")
    p.add_argument("--old-tree", type=Path, default=None,
                   help="an existing checkout of the earlier code instead of --old-commit")
    p.add_argument("--campaign", nargs="+", choices=sorted(CAMPAIGNS), default=sorted(CAMPAIGNS),
                   help="which campaigns (default: a b)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-campaign-old-") as tmp:
        made = args.old_tree is None
        old_tree = old_worktree(args.old_commit, Path(tmp) / "old") if made else args.old_tree.resolve()
        try:
            compare_campaigns(args, old_tree)
        finally:
            if made:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old_tree)],
                               capture_output=True)


def compare_campaigns(args, old_tree: Path) -> None:
    if not any((old_tree / "quadsim" / name).exists() for name in ("campaign", "campaign.py")):
        sys.exit(f"--old-tree {old_tree}: not a checkout of quadsim (git worktree add --detach {old_tree} bcf5c77)")
    label = subprocess.run(["git", "-C", str(old_tree), "log", "-1", "--format=%h"], capture_output=True,
                           text=True).stdout.strip() or "?"
    this = subprocess.run(["git", "-C", str(ROOT), "log", "-1", "--format=%h"], capture_output=True,
                          text=True).stdout.strip() or "?"
    print(f"CPU: {cpu()}")
    print(f"sizes: {args.seeds} seeds x {args.duration:g} s per trial, {args.workers} workers, {args.repeats} "
          f"pair(s) per campaign; old code {label}, new code {this}")
    trees = {"old": old_tree, "new": ROOT}
    for campaign in args.campaign:
        config, filters, what = CAMPAIGNS[campaign]
        print(f"({campaign}) {what}: {config}, {', '.join(filters)}: {args.seeds * len(filters)} trials")
        times, cpus = {"old": [], "new": []}, {"old": [], "new": []}
        fixed = {}
        with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
            for which in ("old", "new"):  # start-up, one control step per filter, table and report
                fixed[which] = run(trees[which], campaign, 1, 0.01, args.workers, Path(tmp) / which)
        print(f"    fixed cost (1 seed x one control step: imports, cluster start-up, table, report): wall old "
              f"{fixed['old'][0]:.1f} s, new {fixed['new'][0]:.1f} s; CPU old {fixed['old'][1]:.1f} s, new "
              f"{fixed['new'][1]:.1f} s")
        for repeat in range(args.repeats):
            order = ("old", "new") if repeat % 2 == 0 else ("new", "old")
            with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
                outs = {}
                for which in order:
                    outs[which] = Path(tmp) / which
                    wall, cpu_s = run(trees[which], campaign, args.seeds, args.duration, args.workers, outs[which])
                    times[which].append(wall)
                    cpus[which].append(cpu_s)
                table = pd.read_parquet(outs["new"] / "trials.parquet")
                if campaign == "a":
                    pf_steps = filtered_steps(table, "pf")
                flown = sum(filtered_steps(table, name) for name in filters)  # the same trials in both runs
                ratio = times["old"][-1] / times["new"][-1]
                print(f"    pair {repeat + 1} ({order[0]} first): wall old {times['old'][-1]:7.1f} s, new "
                      f"{times['new'][-1]:7.1f} s, old / new {ratio:.2f}x; CPU old {cpus['old'][-1]:7.1f} s, new "
                      f"{cpus['new'][-1]:7.1f} s, old / new {cpus['old'][-1] / cpus['new'][-1]:.2f}x; "
                      f"{compare(outs['old'], outs['new'])}")
        trials = {w: min(times[w]) - fixed[w][0] for w in times}
        print(f"    ({campaign}) without the fixed cost: old {trials['old']:.1f} s, new {trials['new']:.1f} s of wall "
              f"time, old / new {trials['old'] / trials['new']:.2f}x (best runs)")
        if campaign == "a":
            per_step = pf_floor_s_per_step()
            floor = pf_steps * per_step / args.workers
            print(f"    (a) the PF's floor: {pf_steps} PF steps x {per_step * 1e6:.0f} us (its normals and tangents "
                  f"alone, 5000 particles) / {args.workers} workers = {floor:.1f} s of wall time; the old run's trials "
                  f"over it: {trials['old'] / floor:.2f}x, the most (a) can gain with this PF's numbers")
        if campaign == "b":  # closed loop: each trial flies its own vehicle, a member control step each step
            per = {w: (min(cpus[w]) - fixed[w][1]) / flown * 1e6 for w in cpus}
            print(f"    (b) {flown} member control steps flown (each trial's vehicle until it crashed): CPU per member "
                  f"and control step old {per['old']:.1f} us, new {per['new']:.1f} us (without the fixed cost); "
                  f"the population part's mean of MuJoCo's bare steps and each filter's own arithmetic, over "
                  f"{per['old'] / 5:.1f} us, would rule 5x out")
        ratios = [o / n for o, n in zip(times["old"], times["new"])]
        mean = math.exp(sum(map(math.log, ratios)) / len(ratios))
        print(f"    ({campaign}) old best {min(times['old']):.1f} s, new best {min(times['new']):.1f} s; "
              f"old / new: {mean:.2f}x (geometric mean of {len(ratios)} adjacent pair(s)), best against best "
              f"{min(times['old']) / min(times['new']):.2f}x; CPU old / new "
              f"{sum(cpus['old']) / sum(cpus['new']):.2f}x")


if __name__ == "__main__":
    main()
