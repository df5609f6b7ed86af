"""The campaign report: ``report.md`` and its PNG plots from a table of trials (``quadsim.campaign``).

    python -m quadsim.report --out runs/campaign    # rebuild DIR/report.md from DIR/trials.parquet
    python -m quadsim.report runs/campaign          # the same

The statistics are those of ``quadsim.experiment.statistics``: paired ratios per seed (geometric mean, 95%
t-interval on the log ratio), pooled over scenarios with equal weight per scenario; a claim "A < B" holds when the whole interval of
``m_A / m_B`` lies below 1, is contradicted when it lies above 1, and is not resolved otherwise.

Which trials count. Every trial has a truth status (complete, unstable, crashed, nonfinite, aborted; error when
the trial raised) and a filter status (ok, lost, collapsed). Accuracy (RMSE, NEES) is compared only over trials that completed
with filter status ok, and a pair at a seed counts only when both filters qualify; step times are compared over
every trial that ran (all but errors), since a filter's cost per step is measured whatever became of its estimate.
The report counts every status per scenario and filter and lists the trials left out, with their reasons.

The flight envelope (closed-loop trials: each filter flies its own vehicle, the oracle on the true state): per
wind level (by W20) and filter, the survival fraction (no crash before the trial's end) with its Wilson 95%
interval, the time aloft, the tracking RMSE of the vehicle against its reference over the trials that survived
(mean, 95% percentile-bootstrap interval), and each filter's tracking paired per seed against the oracle's (the
paired ratios above); where each filter's envelope stops (the first level at which fewer than half its vehicles
survived) and which estimator keeps its vehicle aloft longest. The oracle has no estimate to score: it is left out
of the estimation-accuracy tables and plots.

NEES coverage: the fraction of trials whose mean NEES lies inside the chi-square 95% band of one run's mean
(``quadsim.experiment.metrics.chi2_mean_bounds``; it treats the steps of a run as independent, which they are
not, so even a consistent filter falls outside it more often than 5% of the time).

The package's rooms: ``trials`` (which trials count, the status tables), ``claims`` (paired comparisons, the
paper's claims), ``plots`` (the plots of estimation accuracy), ``envelope`` (the flight envelope of closed-loop
trials), ``versions`` (the versions of the code and scenarios behind the trials, the shared data at a seed),
``document`` (``report.md``) and ``command`` (``python -m quadsim.report``).
"""

from quadsim.report.claims import (
    ACCURACY_METRICS,
    CLAIMS,
    METRIC_WORDS,
    claim_lines,
    paired_log_ratios,
    paired_ratio,
    ratio_text,
    untested_reason,
)
from quadsim.report.command import DEFAULT_DIR, REQUIRED_COLUMNS, build_parser, main
from quadsim.report.document import REPORT_FILES, summary_lines, write_report
from quadsim.report.envelope import (
    ENVELOPE_TITLE,
    ORACLE,
    SURVIVAL_FLOOR,
    closed_loop_rows,
    envelope_lines,
    envelope_stops,
    envelope_table,
    plot_envelope,
    survived_rows,
)
from quadsim.report.plots import filter_colour, plot_nees, plot_rmse, plot_tradeoff
from quadsim.report.trials import (
    FILTER_STATUSES,
    LEFT_OUT_TITLE,
    TRUTH_STATUSES,
    accuracy_rows,
    left_out_lines,
    normalised,
    scenario_order,
    status_counts,
    status_lines,
    status_text,
    timing_rows,
)
from quadsim.report.versions import (
    code_check,
    code_versions,
    earlier_scenario_versions,
    earlier_version_lines,
    truth_check,
)

__all__ = ["ACCURACY_METRICS", "CLAIMS", "DEFAULT_DIR", "ENVELOPE_TITLE", "FILTER_STATUSES", "LEFT_OUT_TITLE",
           "METRIC_WORDS", "ORACLE", "REPORT_FILES", "REQUIRED_COLUMNS", "SURVIVAL_FLOOR", "TRUTH_STATUSES",
           "accuracy_rows", "build_parser", "claim_lines", "closed_loop_rows", "code_check", "code_versions",
           "earlier_scenario_versions", "earlier_version_lines", "envelope_lines", "envelope_stops", "envelope_table",
           "filter_colour", "left_out_lines", "main", "normalised", "paired_log_ratios", "paired_ratio",
           "plot_envelope", "plot_nees", "plot_rmse", "plot_tradeoff", "ratio_text", "scenario_order",
           "status_counts", "status_lines", "status_text", "summary_lines", "survived_rows", "timing_rows", "truth_check",
           "untested_reason", "write_report"]
