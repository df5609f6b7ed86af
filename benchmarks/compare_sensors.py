"""Two campaigns of one scenario flown with different sensors, compared seed by seed.

    python benchmarks/compare_sensors.py BASE_DIR OTHER_DIR [--pair ekf=ekf_strapdown ...] [--metrics ...]

For example the paper's position fix against the px4_like sensors, open loop::

    python -m quadsim.campaign --filter ekf,ukf --seeds 30 --duration 30 --out runs/paper
    python -m quadsim.campaign --filter ekf,ukf,ekf_strapdown,ukf_strapdown --sensors px4_like \\
        --seeds 30 --duration 30 --out runs/px4
    python benchmarks/compare_sensors.py runs/paper runs/px4

``python -m quadsim.report`` compares filters within one scenario; a campaign flown with ``--sensors NAME`` is
another scenario (``<name>+NAME``), so the comparison across sensors is made here. The seed fixes the gusts,
so a filter's trial with the base sensors and one with the other sensors at the same seed form a pair; the
factor ``other / base`` of a metric is the geometric mean of the seeds' ratios with a 95% t-interval on their
logarithms (``quadsim.experiment.statistics.ratio``, as the report's paired ratios).

Pairs: every filter in both campaigns against itself, and each ``--pair BASE=OTHER`` (default: ekf=ekf_strapdown
and ukf=ukf_strapdown, where the other campaign has them: the filter that predicts with the IMU against the
model-based one with the base sensors). Only the seeds at which both trials of a pair are complete (the vehicle
flew the whole duration, status ``complete``) are compared; the trials left out are counted. Each campaign's
own table gives the mean of each metric over its complete trials with a 95% bootstrap interval
(``bootstrap_mean``: RMSEs are positive and heavy-tailed).

Reads DIR/trials.parquet, or the trial files in DIR/trials/ of a campaign still running. Prints markdown.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from quadsim.experiment.statistics import bootstrap_mean, log_ratios, ratio

METRICS = ("rmse_p_n", "rmse_h", "rmse_u", "rmse_w")
TRACKING = ("tracking_rmse_p_n", "tracking_rmse_h", "tracking_rmse_position")
DEFAULT_PAIRS = (("ekf", "ekf_strapdown"), ("ukf", "ukf_strapdown"))


def load_trials(directory: Path) -> pd.DataFrame:
    """The campaign's trials: its trials.parquet, else its trial files (a campaign that has not finished)."""
    table = directory / "trials.parquet"
    if table.is_file():
        return pd.read_parquet(table)
    files = sorted((directory / "trials").glob("*.json"))
    if not files:
        raise FileNotFoundError(f"{directory}: no trials.parquet and no trials/*.json")
    return pd.DataFrame([json.loads(p.read_text()) for p in files])


def scenario_of(frame: pd.DataFrame, directory: Path) -> str:
    names = sorted(frame.scenario.unique())
    if len(names) != 1:
        raise ValueError(f"{directory}: holds scenarios {names}; compare campaigns of one scenario each")
    return names[0]


def fmt(mean: float, lo: float, hi: float, spec: str = ".3f") -> str:
    if not np.isfinite(mean):
        return "-"
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{mean:{spec}}"
    return f"{mean:{spec}} [{lo:{spec}}, {hi:{spec}}]"


def campaign_table(frame: pd.DataFrame, metrics: list[str]) -> list[str]:
    """Per filter: trials, how many complete / crashed / lost, and each metric's mean over the complete ones."""
    lines = ["| filter | trials | complete | crashed | filter lost | " + " | ".join(metrics) + " |",
             "|---|---|---|---|---|" + "---|" * len(metrics)]
    for name, group in frame.groupby("filter", sort=False):
        done = group[group.status == "complete"]
        cells = [fmt(*bootstrap_mean(done[m].dropna().to_numpy())) for m in metrics]
        lines.append(f"| {name} | {len(group)} | {len(done)} | {(group.status == 'crashed').sum()} | "
                     f"{(group.filter_status == 'lost').sum()} | " + " | ".join(cells) + " |")
    return lines


def paired(base: pd.DataFrame, other: pd.DataFrame, a: str, b: str, metrics: list[str]):
    """The seeds at which filter ``a`` of ``base`` and ``b`` of ``other`` both completed, the number of seeds
    either flew, and each metric's ratio other / base."""
    left = base[base["filter"] == a].set_index("seed")
    right = other[other["filter"] == b].set_index("seed")
    seeds = left.index.intersection(right.index)
    both = [s for s in seeds if left.at[s, "status"] == "complete" and right.at[s, "status"] == "complete"]
    ratios = {m: ratio(log_ratios(right.loc[both, m].to_numpy(float), left.loc[both, m].to_numpy(float)))
              for m in metrics}
    return both, len(seeds), ratios


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path, help="campaign directory with the base sensors (say the paper's)")
    ap.add_argument("other", type=Path, help="campaign directory of the same scenario with the other sensors")
    ap.add_argument("--pair", nargs="+", default=None, metavar="BASE=OTHER",
                    help="filter of the base campaign against a filter of the other (default: ekf=ekf_strapdown "
                         "ukf=ukf_strapdown where present), besides every filter against itself")
    ap.add_argument("--metrics", nargs="+", default=None,
                    help=f"trial columns to compare (default: {' '.join(METRICS)}, and "
                         f"{' '.join(TRACKING)} for closed-loop campaigns)")
    args = ap.parse_args(argv)
    try:
        base, other = load_trials(args.base), load_trials(args.other)
        names = scenario_of(base, args.base), scenario_of(other, args.other)
    except (FileNotFoundError, ValueError) as err:
        print(f"compare_sensors: {err}", file=sys.stderr)
        return 2
    metrics = args.metrics or list(METRICS) + [m for m in TRACKING if m in base and base[m].notna().any()]
    for m in metrics:
        for directory, frame in ((args.base, base), (args.other, other)):
            if m not in frame:
                print(f"compare_sensors: metric {m!r} is not a column of {directory}'s trials", file=sys.stderr)
                return 2
    pairs = [(f, f) for f in base["filter"].unique() if f in set(other["filter"])]
    given = DEFAULT_PAIRS if args.pair is None else []
    for text in args.pair or []:
        a, sep, b = text.partition("=")
        if not sep or not a or not b:
            print(f"compare_sensors: --pair {text!r} must be BASE=OTHER (filter names)", file=sys.stderr)
            return 2
        given.append((a, b))
    for a, b in given:
        if a in set(base["filter"]) and b in set(other["filter"]):
            pairs.append((a, b))
        elif args.pair is not None:
            print(f"compare_sensors: --pair {a}={b}: {a!r} is not among {args.base}'s filters or {b!r} among "
                  f"{args.other}'s", file=sys.stderr)
            return 2

    for directory, frame, name in ((args.base, base, names[0]), (args.other, other, names[1])):
        seeds = frame.seed.nunique()
        print(f"### {name} ({directory}, {seeds} seeds, {frame.duration_s.max():g} s)\n")
        print("Mean over the complete trials, [95% bootstrap interval]:\n")
        print("\n".join(campaign_table(frame, metrics)) + "\n")

    print(f"### {names[1]} / {names[0]}, paired by seed\n")
    print("Geometric mean of the per-seed ratios, [95% t-interval]; pairs: the seeds at which both trials are "
          "complete.\n")
    print("| base filter | other filter | pairs | left out | " + " | ".join(metrics) + " |")
    print("|---|---|---|---|" + "---|" * len(metrics))
    for a, b in pairs:
        both, n_seeds, ratios = paired(base, other, a, b, metrics)
        cells = [fmt(r.value, r.lo, r.hi, ".3g") for r in ratios.values()]
        print(f"| {a} | {b} | {len(both)} | {n_seeds - len(both)} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
