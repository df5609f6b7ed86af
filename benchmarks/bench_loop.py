"""The loop's cost per control step, this checkout against another one, side by side in one run.

    python benchmarks/bench_loop.py --base /path/to/other/checkout [--rounds 3] [--duration 20]

Two trials, each timed whole (truth, sensors, filter, bookkeeping) in a fresh process per checkout, rounds
alternating between the checkouts so that both see the same machine: the paper's open-loop hover with the EKF, and
a closed-loop hold at MIL-F-8785C severe with the UKF. Prints the best wall time per control step of each, and
the ratio this / base. Target: the ratio at most 1.05.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CASES = {
    "open-loop EKF, paper hover": ("hurricane_cat5.yaml", "ekf"),
    "closed-loop UKF, hold MIL severe": ("hold_mil_severe.yaml", "ukf"),
}

#: run in the checkout under test: the trial's best wall time over ``repeats`` runs, per control step
CHILD = """
import json, sys, time
from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.filters import default_params_for
from quadsim.experiment.trial import run_trial
config_name, name, duration, repeats = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
config = load_scenario(CONFIG_DIR / config_name)
params = {name: default_params_for(name, config)}
run_trial(config, seed=0, duration_s=1.0, filters=params)  # warm: imports, numba's cache, first allocations
best = float("inf")
for _ in range(repeats):
    t0 = time.perf_counter()
    result = run_trial(config, seed=0, duration_s=duration, filters=params)
    best = min(best, time.perf_counter() - t0)
print(json.dumps({"us_per_step": 1e6 * best / result.truth_of(name).n_steps}))
"""


def time_case(checkout: Path, config: str, name: str, duration: float, repeats: int) -> float:
    env = os.environ | {"PYTHONPATH": str(checkout)}
    out = subprocess.run([sys.executable, "-c", CHILD, config, name, str(duration), str(repeats)], cwd=checkout,
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["us_per_step"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--base", type=Path, required=True, help="the other checkout (e.g. a git worktree of main)")
    p.add_argument("--rounds", type=int, default=3, help="alternating rounds per checkout (default 3)")
    p.add_argument("--repeats", type=int, default=3, help="timed trials per round (default 3)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per trial (default 20)")
    args = p.parse_args()
    worst = 0.0
    for label, (config, name) in CASES.items():
        best = {"this": float("inf"), "base": float("inf")}
        for r in range(args.rounds):
            for which, checkout in (("base", args.base), ("this", HERE)):
                best[which] = min(best[which], time_case(checkout, config, name, args.duration, args.repeats))
            print(f"  {label}: round {r + 1}/{args.rounds}", file=sys.stderr)
        ratio = best["this"] / best["base"]
        worst = max(worst, ratio)
        print(f"{label}: this {best['this']:.1f} us/step, base {best['base']:.1f} us/step, ratio {ratio:.3f}")
    print(f"worst ratio {worst:.3f} (target <= 1.05)")
    return 0 if worst <= 1.05 else 1


if __name__ == "__main__":
    sys.exit(main())
