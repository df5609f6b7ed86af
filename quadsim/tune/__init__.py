"""``python -m quadsim.tune``: genetic-algorithm tuning of a filter's Q, R (and the UKF's alpha, beta, kappa, the
regularised PF's kernel bandwidth).

The paper tuned its EKF and UKF with MATLAB's ``ga`` and could not tune its particle filter. Here the optimiser is
pymoo's GA (maintained, single-objective, elitist, and it hands over a whole population at a time, which is what
the batched filters in ``estimators.batched`` evaluate in one vectorised pass). The search runs over log10 of
q1..q6, r1, r2 (the paper's values span 1e-19 to 1) and, for the UKF, alpha, beta, kappa, for the regularised PF
bandwidth_scale.

Every candidate is scored on the same fixed data: the truth, commands and measurements of the K trajectories that
``python -m quadsim.run --seed S`` ... ``--seed S+K-1`` make with the same config and duration. The first population
holds the defaults (and the paper's preset where one exists), and the GA keeps its best (elitism), so the result is
never worse than them on the tuning data. The tuned parameters are then scored on held-out seeds.

A closed-loop scenario (a ``control:`` section whose controller steers on the estimate) has no fixed data: each
candidate's filter flies a vehicle of its own. Its cost is ``tracking`` (the default there; EKF and UKF, with the
paper's position fix at every control step): every candidate of a generation flies side by side (one MjModel, an
MjData per candidate, one batched filter) with the scenario's controller, in the gusts and sensor noise of
``python -m quadsim.run --seed s``; the cost is the RMSE of its truth against the reference, averaged over the
seeds, and a crash costs ``CRASH_COST`` plus the seconds it lost.

Examples::

    python -m quadsim.tune --filter ekf --cost j1 --duration 30 --seeds 2 --out runs/ekf_j1.yaml
    python -m quadsim.tune --filter pf --cost j1 --duration 30 --generations 100 --out runs/pf_j1.yaml
    python -m quadsim.tune --filter ukf --config configs/hold_mil_severe.yaml --duration 20 --out runs/ukf_hold.yaml

The package's rooms: ``space`` (the GA's settings and the search space), ``data`` (what candidates are scored
on, the sensor checks), ``costs`` (the cost of every candidate, closed and open loop, and the hold-out warnings),
``search`` (the GA), ``outputs`` (the params file and its trace) and ``command`` (``python -m quadsim.tune``).
"""

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)
from quadsim.tune.command import (COSTS, PRESETS, main, parse_args, tunable_filter_list_option, tunable_filter_option,
                                  tunable_names)
from quadsim.tune.costs import (CLOSED_LOOP_KINDS, CRASH_COST, PopulationEstimates, RecordedEstimates,
                                closed_loop_flights, holdout_warnings, population_costs, tracking_cost)
from quadsim.tune.data import TuningData, check_closed_loop_sensors, check_fix_every_step
from quadsim.tune.outputs import (PROG, interrupted, params_file_key, params_yaml, plot_trace, trace_csv, trace_paths,
                                  write_outputs)
from quadsim.tune.search import TuningResult, tune
from quadsim.tune.space import SearchSpace, TuningConfig

__all__ = ["CLOSED_LOOP_KINDS", "COSTS", "CRASH_COST", "PRESETS", "PROG", "PopulationEstimates", "RecordedEstimates",
           "SearchSpace", "TuningConfig", "TuningData", "TuningResult", "check_closed_loop_sensors",
           "check_fix_every_step", "closed_loop_flights", "holdout_warnings", "interrupted", "main", "params_file_key",
           "params_yaml", "parse_args", "plot_trace", "population_costs", "trace_csv", "trace_paths", "tracking_cost",
           "tunable_filter_list_option", "tunable_filter_option", "tunable_names", "tune", "write_outputs"]
