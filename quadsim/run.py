"""``python -m quadsim.run``: one trial of the truth world, written to a Rerun recording.

Examples::

    python -m quadsim.run --filter none --config configs/paper_hover.yaml --duration 5000 --out runs/hover.rrd
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from estimators.model import STATE_NAMES
from quadsim import record
from quadsim.cli import ArgumentParser, fail, progress_bar, reported_errors
from quadsim.config import CONFIG_DIR, load_scenario
from quadsim.trial import ExitStatus, simulate_truth

PROG = "python -m quadsim.run"
DEFAULT_CONFIG = CONFIG_DIR / "hurricane_cat5.yaml"
FILTERS = ("none",)


def parse_args(argv: list[str] | None):
    p = ArgumentParser(prog=PROG, description="Simulate the MuJoCo quadrotor, run estimators on it and write a "
                       "Rerun recording (open it with `rerun FILE.rrd`).")
    p.add_argument("--filter", default="none", choices=FILTERS,
                   help="estimator to run on the measurements: 'none' simulates truth only")
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                   help=f"scenario YAML (default: {DEFAULT_CONFIG.relative_to(CONFIG_DIR.parent)})")
    p.add_argument("--params", type=Path, default=None,
                   help="filter parameters YAML (e.g. configs/filters/paper_ukf_j1.yaml); default: built-in defaults")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated time (default: the config's timing.duration_s)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random stream (default: 0)")
    p.add_argument("--out", type=Path, default=Path("runs/run.rrd"), help="recording to write (default: runs/run.rrd)")
    p.add_argument("--metrics", type=Path, default=None, metavar="PATH.json", help="also write the metrics as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        p.error(f"--duration must be positive, got {args.duration}")
    if args.out.suffix != ".rrd":
        p.error(f"--out must end in .rrd, got {args.out}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with reported_errors(PROG):
        config = load_scenario(args.config)
    duration_s = args.duration if args.duration is not None else config.timing.duration_s
    n_steps = config.timing.n_control_steps(duration_s)
    with progress_bar(n_steps, "truth", enabled=not args.no_progress and n_steps > 2000) as bar:
        truth = simulate_truth(config, seed=args.seed, duration_s=duration_s, progress=lambda k, n: bar.update(k - bar.n))

    rec = record.Recording(args.out, recording_id=f"{config.name}-seed{args.seed}")
    try:
        record.write_truth(rec, truth.time_s, truth.state)
        has_wind = config.wind.model != "none"
        if has_wind:
            record.write_wind(rec, truth.time_s, truth.gust, truth.wind_force, truth.state)
        out = rec.close(record.blueprint(wind=has_wind))
    except BaseException:
        rec.abandon()
        raise

    drift = np.abs(truth.state - truth.state[0]).max(axis=0)
    print(f"{config.name}: {truth.time_s[-1]:g} s simulated, {truth.n_steps} control steps, {truth.status.value}")
    print("largest change from the initial state: "
          + ", ".join(f"{name} {d:.3g}" for name, d in zip(STATE_NAMES, drift)))
    print(f"recording: {out}  (open with: rerun {out})")
    return 0 if truth.status is ExitStatus.COMPLETE else 1


if __name__ == "__main__":
    sys.exit(main())
