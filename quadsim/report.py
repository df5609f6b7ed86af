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
"""

from __future__ import annotations

import functools
import math
import sys
from pathlib import Path

import numpy as np

from quadsim.cli import ArgumentParser, fail, handled_signals, path_option, write_text_atomically, written_atomically
from quadsim.experiment import statistics
from quadsim.experiment.record import filter_style
from quadsim.filters import resolve
from quadsim.registry import FILTERS
from quadsim.experiment.statistics import NEGLIGIBLE, Ratio, bootstrap_mean, wilson_interval



def filter_colour(name: str) -> str:
    """The filter's colour in the plots: the recording's, from the filter registry (one palette)."""
    return "#%02x%02x%02x" % filter_style(name).color
#: Truth statuses of a trial, "error" for a trial that raised; filter statuses. Table columns in this order.
TRUTH_STATUSES = ("complete", "unstable", "crashed", "nonfinite", "aborted", "error")
FILTER_STATUSES = ("ok", "lost", "collapsed")
#: Status names of older stores, read as today's.
_LEGACY_STATUS = {"non-finite state": "nonfinite"}
LEFT_OUT_TITLE = "Trials left out"


# --- which trials count ----------------------------------------------------------------------------------------


def normalised(frame):
    """The table with the status columns every report needs, also for stores written before they existed:
    ``filter_status`` "ok" for a trial that ran (none for an error), ``status_detail``, ``crash_time_s`` and
    ``error`` empty when absent."""
    frame = frame.copy()
    frame["status"] = frame["status"].replace(_LEGACY_STATUS)
    ran = frame["status"] != "error"
    if "filter_status" not in frame:
        frame["filter_status"] = None
    frame["filter_status"] = frame["filter_status"].where(frame["filter_status"].notna() | ~ran, "ok")
    for column in ("status_detail", "crash_time_s", "error"):
        if column not in frame:
            frame[column] = None
    return frame


def accuracy_rows(frame):
    """Trials that count for accuracy: truth complete, filter status ok, a finite position RMSE."""
    rmse = frame["rmse_position"].astype(float) if "rmse_position" in frame else np.nan
    return frame[(frame["status"] == "complete") & (frame["filter_status"] == "ok") & np.isfinite(rmse)]


def timing_rows(frame):
    """Trials that count for step times: every one that ran (not an error) with a finite step time."""
    step = frame["step_time_us_median"].astype(float) if "step_time_us_median" in frame else np.nan
    return frame[(frame["status"] != "error") & np.isfinite(step)]


def status_counts(frame):
    """Per (scenario, filter): number of trials, of each truth and filter status, and of those used for accuracy.
    ``aborted`` is a column only for a campaign with closed-loop trials (open loop no flight can be aborted)."""
    import pandas as pd

    frame = normalised(frame)
    used = accuracy_rows(frame)
    closed = "closed_loop" in frame and frame["closed_loop"].astype("boolean").fillna(False).astype(bool).any()
    truth_statuses = tuple(s for s in TRUTH_STATUSES
                           if s != "aborted" or closed or (frame["status"] == "aborted").any())
    rows = []
    for (scenario, name), block in frame.groupby(["scenario", "filter"], sort=False):
        truth = block["status"].value_counts()
        filt = block["filter_status"].value_counts()
        extra = sorted(set(truth.index) - set(TRUTH_STATUSES)) + sorted(set(filt.index) - set(FILTER_STATUSES))
        row = {"scenario": scenario, "filter": name, "trials": len(block)}
        row |= {s: int(truth.get(s, 0)) for s in truth_statuses}
        row |= {f"filter {s}": int(filt.get(s, 0)) for s in FILTER_STATUSES}
        row |= {s: int(truth.get(s, 0) + filt.get(s, 0)) for s in extra}
        row["used for accuracy"] = int(((used.scenario == scenario) & (used["filter"] == name)).sum())
        rows.append(row)
    table = pd.DataFrame(rows).fillna(0)
    order = {s: i for i, s in enumerate(scenario_order(frame))}
    rank = {f: i for i, f in enumerate(_filters(frame))}
    return table.sort_values(["scenario", "filter"], key=lambda c: c.map(order if c.name == "scenario" else rank),
                             ignore_index=True)


def status_text(frame) -> str:
    """The status counts as a plain-text table (for a terminal)."""
    return status_counts(frame).to_string(index=False)


def status_lines(frame) -> list[str]:
    """The status counts as a markdown table."""
    table = status_counts(frame)
    header = list(table.columns)
    lines = ["| " + " | ".join(header) + " |", "|---|---|" + "---:|" * (len(header) - 2)]
    for row in table.itertuples(index=False):
        cells = [str(row[0]), str(row[1]), *(str(int(v)) for v in row[2:])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _crash_time(row) -> float | None:
    crash = row["crash_time_s"]
    return float(crash) if row["status"] == "crashed" and crash is not None and np.isfinite(float(crash)) else None


def _reason(row, *, crash_time: bool = True) -> str:
    """Why one trial does not count for accuracy, in a few words (with the crash time unless ``crash_time`` is
    False)."""
    status, filter_status = row["status"], row["filter_status"]
    if status == "error":
        return f"error: {row['error']}" if isinstance(row["error"], str) else "error"
    parts = []
    if status != "complete":
        crash = _crash_time(row)
        parts.append(f"crashed at {crash:.3g} s" if crash is not None and crash_time else status)
    if filter_status != "ok":
        detail = row["status_detail"]
        parts.append(f"filter {filter_status}" + (f" ({detail})" if isinstance(detail, str) and detail else ""))
    if not parts:
        parts.append("non-finite position RMSE")
    return "; ".join(parts)


def left_out_lines(frame, *, max_seeds: int = 30) -> list[str]:
    """The ``LEFT_OUT_TITLE`` section: one bullet per (scenario, filter, reason) of the trials that do not count
    for accuracy, with their seeds; empty when every trial counts."""
    used = set(accuracy_rows(frame).trial_id)
    out = frame[~frame.trial_id.isin(used)]
    if not len(out):
        return []
    # crashes at different times are one line, each seed with its time (a closed-loop campaign has many)
    out = out.assign(reason=[_reason(row, crash_time=False) for _, row in out.iterrows()],
                     timed=[_reason(row) for _, row in out.iterrows()],
                     crash=[_crash_time(row) for _, row in out.iterrows()])
    lines = [f"## {LEFT_OUT_TITLE}", "",
             f"{len(out)} of {len(frame)} trials are left out of the accuracy comparisons (RMSE, NEES), which use "
             "only trials that completed with filter status ok; the step-time comparisons leave out only the "
             "trials with status error. Every trial is in trials.parquet (columns status, filter_status, "
             "status_detail, crash_time_s, error).", ""]
    for (scenario, name, reason), group in out.groupby(["scenario", "filter", "reason"], sort=False):
        group = group.sort_values("seed")
        seeds = [int(s) for s in group.seed]
        timed = group.crash.notna().all() and len(group) > 1
        if len(group) == 1:
            reason = group.timed.iloc[0]
        shown = ", ".join(f"{s} at {t:.3g} s" if timed else str(s) for s, t in zip(seeds[:max_seeds], group.crash))
        shown += f", ... ({len(seeds) - max_seeds} more)" if len(seeds) > max_seeds else ""
        total = int(((frame.scenario == scenario) & (frame["filter"] == name)).sum())
        lines.append(f"- {name} at {scenario}: {len(group)} of {total} trials, {reason} "
                     f"(seed{'s' * (len(seeds) > 1)} {shown})")
    return lines + [""]


# --- paired comparisons ----------------------------------------------------------------------------------------


def paired_log_ratios(frame, metric: str, a: str, b: str) -> dict[str, np.ndarray]:
    """Per scenario, ``log(metric_a / metric_b)`` at every seed where both filters have a finite positive value."""
    wide = frame.pivot_table(index=["scenario", "seed"], columns="filter", values=metric, aggfunc="first")
    out = {}
    for scenario, block in wide.groupby(level="scenario", sort=False):
        if a in block and b in block:
            out[scenario] = statistics.log_ratios(block[a].to_numpy(dtype=float), block[b].to_numpy(dtype=float))
    return out


def paired_ratio(frame, metric: str, a: str, b: str, *, scenario: str | None = None) -> Ratio:
    """Paired ratio ``A / B`` in one scenario, or pooled (equal weight per scenario) when ``scenario`` is None."""
    logs = paired_log_ratios(frame, metric, a, b)
    if scenario is not None:
        return statistics.ratio(logs.get(scenario, np.array([])))
    return statistics.pooled_ratio(list(logs.values()))


def ratio_text(r: Ratio) -> str:
    if r.n == 0:
        return "no pairs"
    if not r.has_interval:
        return f"{_ratio(r.value)} (n = {r.n}, no interval)"
    return f"{_ratio(r.value)} [{_ratio(r.lo)}, {_ratio(r.hi)}] (n = {r.n})"


def _ratio(value: float) -> str:
    """Four decimals near 1 (where the differences are), four significant digits elsewhere."""
    return f"{value:.4f}" if 0.1 <= value < 10 else f"{value:.4g}"


# --- the paper's claims ----------------------------------------------------------------------------------------

#: (label, metric, [(A, B), ...]): the claim is that metric_A < metric_B for every pair.
CLAIMS = (
    ("(a) the UKF is more accurate than the EKF", "rmse_position", [("ukf", "ekf")]),
    ("(b) the EKF is the fastest", "step_time_us_median", [("ekf", "ukf"), ("ekf", "pf")]),
    ("(c) the PF is the slowest", "step_time_us_median", [("ukf", "pf"), ("ekf", "pf")]),
    ("(d) the PF is the least accurate", "rmse_position", [("ekf", "pf"), ("ukf", "pf")]),
)
METRIC_WORDS = {"rmse_position": "position RMSE", "step_time_us_median": "median step time"}
ACCURACY_METRICS = {"rmse_position"}


def untested_reason(frame, rows, name: str, requested: list[str], *, accuracy: bool) -> str | None:
    """Why a claim about filter ``name`` cannot be tested, or None when it can: the filter was not requested,
    none of its trials has finished, or none of them counts (then the reason points to the list of those left
    out, which the report has whenever a trial is left out)."""
    if name not in requested:
        return f"{name} was not in this campaign"
    total = int((frame["filter"] == name).sum())
    if total == 0:
        return f"no {name} trial of this campaign has finished; run the campaign again to run them"
    if not (rows["filter"] == name).any():
        which = "completed with filter status ok" if accuracy else "ran without an error"
        return f"none of the {total} {name} trials {which}; see {LEFT_OUT_TITLE} above"
    return None


def claim_lines(frame, scenarios: list[str], requested: list[str] | None = None) -> list[str]:
    """Markdown lines: each claim's verdict, pooled and per scenario, with the paired ratios behind it.

    ``frame`` is the normalised table of every trial; accuracy claims use ``accuracy_rows``, timing claims
    ``timing_rows``. ``requested`` are the filters the campaign ran (default: those in ``frame``)."""
    requested = list(requested) if requested is not None else list(_filters(frame))
    selections = {True: accuracy_rows(frame), False: timing_rows(frame)}
    lines = []
    for label, metric, pairs in CLAIMS:
        rows = selections[metric in ACCURACY_METRICS]
        names = list(dict.fromkeys(f for pair in pairs for f in pair))
        reasons = [r for n in names if (r := untested_reason(frame, rows, n, requested,
                                                              accuracy=metric in ACCURACY_METRICS))]
        if reasons:
            lines += [f"- **{label}**: not tested: {'; '.join(reasons)}.", ""]
            continue
        pooled = [(a, b, paired_ratio(rows, metric, a, b)) for a, b in pairs]
        verdict = statistics.combine(statistics.verdict(r) for _, _, r in pooled)
        per_scenario = {s: statistics.combine(statistics.verdict(paired_ratio(rows, metric, a, b, scenario=s))
                                              for a, b in pairs) for s in scenarios}
        holds_in = [s for s, v in per_scenario.items() if v == statistics.HOLDS]
        against = [s for s, v in per_scenario.items() if v == statistics.CONTRADICTED]
        closest = max(pooled, key=lambda p: p[2].value)  # the pair nearest to contradicting "A < B"
        within = all(statistics.negligible(r) for _, _, r in pooled)
        if verdict == statistics.NOT_RESOLVED:
            note = f" (any difference is within ±{NEGLIGIBLE:.0%})" if within else ""
        else:
            a, b, r = closest
            note = (f" ({'closest: ' if len(pooled) > 1 else ''}{a}/{b} = {_ratio(r.value)}"
                    f"{', negligible in practice' if within else ''})")
        lines.append(f"- **{label}: {verdict.upper()}**{note} pooled over the scenarios; per scenario it holds in "
                     f"{len(holds_in)} of {len(scenarios)}" + (f" ({', '.join(holds_in)})" if holds_in else "")
                     + (f", is contradicted in {', '.join(against)}" if against else "") + ".")
        for a, b, r in pooled:
            lines.append(f"  - {METRIC_WORDS[metric]} {a} / {b} = {ratio_text(r)}"
                         + (f", i.e. {a} {_percent(r)}" if r.n else "") + " (pooled; claim: below 1)")
        for s in scenarios:
            parts = [f"{a}/{b} {ratio_text(paired_ratio(rows, metric, a, b, scenario=s))}"
                     for a, b in pairs]
            lines.append(f"  - {s}: {per_scenario[s]}; " + "; ".join(parts))
        lines.append("")
    return lines


def _percent(r: Ratio) -> str:
    change = (r.value - 1.0) * 100
    side = "lower" if change < 0 else "higher"
    if not r.has_interval:
        return f"{abs(change):.2g}% {side}"
    return f"{abs(change):.3g}% {side} (95% CI {(r.lo - 1) * 100:+.3g}% to {(r.hi - 1) * 100:+.3g}%)"


# --- plots -----------------------------------------------------------------------------------------------------


def _figure(width: float, height: float):
    from matplotlib.figure import Figure  # no pyplot: no global state, the Agg canvas writes the PNG

    return Figure(figsize=(width, height), dpi=110, layout="constrained")


@functools.cache
def _is_estimator(name: str) -> bool:
    """False for a registered entry that does not estimate (the oracle); True for the others and for a filter
    this process cannot load."""
    try:
        return resolve(name).estimator
    except Exception:
        return True


def _filters(frame) -> list[str]:
    # registered filters in registration order, then the others
    order = FILTERS.names()
    return [f for f in order if f in set(frame["filter"])] + sorted(set(frame["filter"]) - set(order))


def plot_rmse(frame, scenarios: list[str], path: Path) -> Path:
    """Box plots of position RMSE per scenario (x groups, by wind) and filter (colours); raw sensor for scale.

    The axis ends a little above the highest whisker or the raw measurements' RMSE; trials above it (a filter
    that lost track) are counted at the top of their box instead of squashing every box into one line.
    """
    filters = _filters(frame)
    fig = _figure(max(6.0, 1.5 + 2.2 * len(scenarios)), 4.4)
    ax = fig.add_subplot()
    width = 0.8 / len(filters)
    raw = np.hypot(frame.measurement_rmse_p_n, frame.measurement_rmse_h).groupby(frame.scenario).median()
    groups = {(s, name): frame.loc[(frame.scenario == s) & (frame["filter"] == name), "rmse_position"].dropna()
              .to_numpy() for s in scenarios for name in filters}
    whisker_top = max(np.percentile(d, 75) + 1.5 * np.subtract(*np.percentile(d, [75, 25]))
                      for d in groups.values() if len(d))
    top = 1.15 * max(whisker_top, raw.max())
    for j, name in enumerate(filters):
        colour = filter_colour(name)
        pos = np.arange(len(scenarios)) + (j - (len(filters) - 1) / 2) * width
        data = [groups[s, name] for s in scenarios]
        keep = [i for i, d in enumerate(data) if len(d)]
        box = ax.boxplot([data[i] for i in keep], positions=pos[keep], widths=width * 0.85, patch_artist=True,
                         flierprops={"markersize": 3}, medianprops={"color": "black"})
        for patch in box["boxes"]:
            patch.set_facecolor(colour)
            patch.set_alpha(0.75)
        for i in keep:
            off = data[i][data[i] > top]
            if len(off):
                ax.annotate(f"{len(off)} above\n(max {off.max():.3g})", (pos[i], top), xytext=(0, -4),
                            textcoords="offset points", ha="center", va="top", fontsize=7, color=colour)
        ax.plot([], [], "s", color=colour, label=name)
    for i, s in enumerate(scenarios):
        ax.hlines(raw[s], i - 0.45, i + 0.45, colors="grey", linestyles="--", linewidth=1)
    ax.plot([], [], "--", color="grey", label="raw measurements")
    ax.set_ylim(0, top)
    ax.set_xticks(range(len(scenarios)), [_scenario_label(frame, s) for s in scenarios])
    ax.set_ylabel("position RMSE (m)")
    ax.set_title(f"Position RMSE per trial ({frame.seed.nunique()} seeds per scenario)", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    fig.legend(loc="outside lower center", ncols=len(filters) + 1, fontsize=8)
    with written_atomically(path, suffix=".png") as partial:  # an interrupted report keeps the earlier plot
        fig.savefig(partial, format="png")
    return path


def plot_tradeoff(frame, scenarios: list[str], path: Path) -> Path:
    """Median step time against mean RMSE (95% bootstrap interval; open marker: median), one panel per scenario."""
    filters = _filters(frame)
    fig = _figure(max(5.0, 0.5 + 3.3 * len(scenarios)), 3.8)
    axes = fig.subplots(1, len(scenarios), squeeze=False, sharex=True)[0]
    for ax, s in zip(axes, scenarios):
        spread = []
        for name in filters:
            block = frame[(frame.scenario == s) & (frame["filter"] == name)]
            rmse = block.rmse_position.dropna().to_numpy()
            if not len(rmse):
                continue
            colour = filter_colour(name)
            mean, lo, hi = bootstrap_mean(rmse)
            step = block.step_time_us_median
            x = float(step.median())
            xerr = [[x - step.quantile(0.25)], [step.quantile(0.75) - x]]
            yerr = None if not np.isfinite(lo) else [[mean - lo], [hi - mean]]
            ax.errorbar(x, mean, xerr=xerr, yerr=yerr, fmt="o", capsize=4, color=colour, label=name)
            ax.plot(x, np.median(rmse), "o", mfc="none", color=colour, markersize=9)
            spread += [lo if np.isfinite(lo) else mean, hi if np.isfinite(hi) else mean, np.median(rmse)]
        if spread and max(spread) / max(min(spread), 1e-12) > 5:
            ax.set_yscale("log")
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(_plain_log_labels)
        ax.xaxis.set_minor_formatter(_plain_log_labels)
        ax.set_title(_scenario_label(frame, s).replace("\n", ", "), fontsize=9)
        ax.set_xlabel("median step time (µs)")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("position RMSE (m): mean, 95% CI\n(open circle: median)")
    axes[0].plot([], [], "o", mfc="none", color="grey", label="median")
    axes[0].legend(fontsize=8)
    fig.suptitle("Accuracy against compute", fontsize=10)
    with written_atomically(path, suffix=".png") as partial:  # an interrupted report keeps the earlier plot
        fig.savefig(partial, format="png")
    return path


def plot_nees(frame, scenarios: list[str], path: Path) -> Path:
    """Left: fraction of trials inside the single-run 95% band (Wilson CI). Right: mean NEES, log axis."""
    filters = _filters(frame)
    fig = _figure(max(9.0, 3.0 + 2.6 * len(scenarios)), 4.6)
    left, right = fig.subplots(1, 2)
    width = 0.8 / len(filters)
    rng = np.random.default_rng(0)  # horizontal jitter of the points only
    for j, name in enumerate(filters):
        colour = filter_colour(name)
        pos = np.arange(len(scenarios)) + (j - (len(filters) - 1) / 2) * width
        fractions, errors, clouds = [], [[], []], []
        for s in scenarios:
            block = frame[(frame.scenario == s) & (frame["filter"] == name)]
            inside = ((block.nees_mean >= block.nees_lo_95) & (block.nees_mean <= block.nees_hi_95)).to_numpy()
            k, n = int(inside.sum()), len(inside)
            lo, hi = wilson_interval(k, n)
            p = k / n if n else math.nan
            fractions.append(p)
            errors[0].append(max(p - lo, 0.0) if n else 0.0)  # Wilson holds p; max() absorbs rounding
            errors[1].append(max(hi - p, 0.0) if n else 0.0)
            clouds.append(block.nees_mean.to_numpy(dtype=float))
        left.bar(pos, fractions, width * 0.9, yerr=errors, capsize=3, color=colour, alpha=0.8, label=name)
        for p, values in zip(pos, clouds):
            values = values[np.isfinite(values) & (values > 0)]
            right.scatter(p + rng.uniform(-0.3, 0.3, len(values)) * width, values, s=8, color=colour, alpha=0.6)
            if len(values):
                right.hlines(np.median(values), p - 0.4 * width, p + 0.4 * width, colors="black", linewidth=1.5)
    left.axhline(0.95, color="grey", linestyle="--", linewidth=1, label="0.95")
    left.set_ylim(0, 1.05)
    left.set_ylabel("fraction of trials with mean NEES in the band")
    left.set_title("NEES coverage (error bars: Wilson 95% CI)", fontsize=10)
    lo, hi = frame.nees_lo_95.median(), frame.nees_hi_95.median()
    right.axhspan(lo, hi, color="grey", alpha=0.35, label=f"single-run 95% band [{lo:.2f}, {hi:.2f}]")
    right.axhline(6.0, color="grey", linewidth=0.8)
    right.set_yscale("log")
    right.set_ylabel("mean NEES of a run (consistent: 6)")
    right.set_title("Mean NEES per trial (black bar: median)", fontsize=10)
    for ax in (left, right):
        ax.set_xticks(range(len(scenarios)), [_scenario_label(frame, s) for s in scenarios], fontsize=8)
        ax.grid(axis="y", alpha=0.3, which="both")
    handles, labels = left.get_legend_handles_labels()
    band_handles, band_labels = right.get_legend_handles_labels()
    fig.legend(handles + band_handles, labels + band_labels, loc="outside lower center",
               ncols=len(handles) + len(band_handles), fontsize=8)
    with written_atomically(path, suffix=".png") as partial:  # an interrupted report keeps the earlier plot
        fig.savefig(partial, format="png")
    return path


def _plain_log_labels(value, _position=None) -> str:
    """Tick labels on a log axis as plain numbers, at 1, 2 and 5 times a power of ten."""
    if value <= 0:
        return ""
    lead = value / 10 ** math.floor(math.log10(value) + 1e-9)
    return f"{value:g}" if min(abs(lead - d) for d in (1, 2, 5)) < 1e-6 else ""


def _scenario_label(frame, scenario: str) -> str:
    w20 = frame.loc[frame.scenario == scenario, "w20_mps"].iloc[0]
    return f"{scenario}\nW20 {w20:.3g} m/s"


# --- the flight envelope (closed loop) -------------------------------------------------------------------------

#: The filter every closed-loop estimator is paired against: it flies on the true state.
ORACLE = "oracle"
#: A wind level is inside the envelope of a filter while at least this fraction of its vehicles survive.
SURVIVAL_FLOOR = 0.5
ENVELOPE_TITLE = "The flight envelope"


def closed_loop_rows(frame):
    """The trials flown closed loop (each filter its own vehicle), whose physics ran to an end: truth complete,
    crashed, or aborted (its filter gave the controller no usable estimate: the vehicle did not survive on it);
    unstable, nonfinite and error trials say nothing about whether the vehicle can fly."""
    if "closed_loop" not in frame or "tracking_rmse_position" not in frame:
        return frame.iloc[:0]
    closed = frame["closed_loop"].astype("boolean").fillna(False).astype(bool)
    return frame[closed & frame["status"].isin(["complete", "crashed", "aborted"])]


def survived_rows(frame):
    """Closed-loop trials whose vehicle flew the whole duration (truth complete) with a finite tracking RMSE."""
    flown = closed_loop_rows(frame)
    if not len(flown):
        return flown
    return flown[(flown["status"] == "complete") & np.isfinite(flown["tracking_rmse_position"].astype(float))]


def _envelope_filters(frame) -> list[str]:
    """The oracle first (the ceiling), then the other filters in the report's order."""
    names = _filters(frame)
    return [n for n in names if n == ORACLE] + [n for n in names if n != ORACLE]


def envelope_table(frame):
    """One row per (wind level, filter) of the closed-loop trials, levels by increasing W20.

    Survival: the fraction of flown trials (truth complete, crashed or aborted) that flew the whole duration, with
    its Wilson 95% interval. Time aloft: until the touchdown or the abort, else the whole trial; mean with a 95% percentile-bootstrap interval
    over all flown trials, and the median and earliest crash time. Tracking: the RMSE of the vehicle's position
    against its reference, mean with a 95% percentile-bootstrap interval over the trials that survived only (a
    crashed flight's RMSE covers a shorter, different flight). ``vs_oracle``: that RMSE paired per seed against the
    oracle's (``paired_ratio``: geometric mean, 95% t-interval on the log ratio) at the seeds where both survived."""
    import pandas as pd

    flown = closed_loop_rows(frame)
    survived = survived_rows(frame)
    rows = []
    for s in scenario_order(flown) if len(flown) else []:
        for name in _envelope_filters(flown):
            block = flown[(flown.scenario == s) & (flown["filter"] == name)]
            if not len(block):
                continue
            kept = survived[(survived.scenario == s) & (survived["filter"] == name)]
            n, k = len(block), len(kept)
            lo, hi = wilson_interval(k, n)
            aloft = block["flight_time_s"].astype(float).to_numpy()
            crashes = block.loc[block.status == "crashed", "flight_time_s"].astype(float).to_numpy()
            t_mean, t_lo, t_hi = bootstrap_mean(aloft[np.isfinite(aloft)])
            r_mean, r_lo, r_hi = bootstrap_mean(kept["tracking_rmse_position"].astype(float).to_numpy())
            vs = (paired_ratio(survived, "tracking_rmse_position", name, ORACLE, scenario=s)
                  if name != ORACLE and ORACLE in set(flown["filter"]) else None)
            rows.append({"scenario": s, "w20_mps": float(block.w20_mps.iloc[0]), "filter": name, "flown": n,
                         "survived": k, "survival": k / n, "survival_lo": lo, "survival_hi": hi,
                         "duration_s": float(block.duration_s.max()),
                         "time_aloft_s": t_mean, "time_aloft_lo": t_lo, "time_aloft_hi": t_hi,
                         "crashes": len(crashes),
                         "crash_median_s": float(np.median(crashes)) if len(crashes) else math.nan,
                         "crash_first_s": float(crashes.min()) if len(crashes) else math.nan,
                         "tracking_mean": r_mean, "tracking_lo": r_lo, "tracking_hi": r_hi,
                         "tracking_median": float(kept["tracking_rmse_position"].median()) if k else math.nan,
                         "vs_oracle": vs})
    return pd.DataFrame(rows)


def envelope_stops(table) -> dict[str, dict | None]:
    """Per filter, the first wind level (by W20) at which fewer than ``SURVIVAL_FLOOR`` of its vehicles survived
    (that level's row of ``envelope_table``), or None when it survived at least that often at every level."""
    out = {}
    for name, block in table.groupby("filter", sort=False):
        below = block[block.survival < SURVIVAL_FLOOR].sort_values(["w20_mps", "scenario"])
        out[name] = below.iloc[0].to_dict() if len(below) else None
    return out


def _interval(mean: float, lo: float, hi: float, digits: str = ".3g") -> str:
    if not np.isfinite(mean):
        return "-"
    return f"{mean:{digits}}" + (f" [{lo:{digits}}, {hi:{digits}}]" if np.isfinite(lo) else "")


def envelope_lines(frame, plot_name: str | None = None) -> list[str]:
    """The ``ENVELOPE_TITLE`` section of the report (empty when no trial was flown closed loop)."""
    table = envelope_table(frame)
    if not len(table):
        return []
    flown = closed_loop_rows(frame)
    levels = list(dict.fromkeys(table.scenario))
    lines = [f"## {ENVELOPE_TITLE}", "",
             "Closed loop: every filter flies its own vehicle on its own estimate (the oracle on the true state), "
             "in the same gusts and with the same sensor-noise draws at a seed. Per wind level (by W20) and "
             "filter, over the trials whose physics ran to an end (truth complete, crashed, or aborted: the "
             "filter gave its controller no usable estimate): **survival**, the fraction that flew to the end of "
             "the trial, with its Wilson score 95% interval; **time aloft**, until the touchdown, the abort or the "
             "end, mean with a 95% percentile-bootstrap interval "
             "(4000 resamples) over all those trials, and the median (earliest) crash time; **tracking**, the "
             "RMSE of the vehicle's position against its reference, mean with a 95% percentile-bootstrap "
             "interval **over the trials that survived only**; **/ oracle**, that RMSE paired per seed against "
             "the oracle's at the seeds where both survived (geometric mean, 95% t-interval on the log ratio; "
             "below 1 would be better than flying on the truth). Where some vehicles crashed, the survivors' mean "
             "leaves out the hardest seeds and can fall below the oracle's; the paired ratio compares like with "
             "like.", "",
             "| level | W20 (m/s) | filter | survived / flown | survival [95% Wilson] | time aloft (s) "
             "[95% bootstrap] | crash time median (earliest) (s) | tracking RMSE (m) [95% bootstrap], survivors "
             "| / oracle [95% t] (pairs) |", "|---|---:|---|---:|---|---|---|---|---|"]
    for row in table.itertuples(index=False):
        crash = f"{row.crash_median_s:.3g} ({row.crash_first_s:.3g})" if row.crashes else "-"
        vs = "-" if row.vs_oracle is None else ratio_text(row.vs_oracle)
        lines.append(f"| {row.scenario} | {row.w20_mps:.4g} | {row.filter} | {row.survived} / {row.flown} | "
                     f"{row.survival:.0%} [{row.survival_lo:.0%}, {row.survival_hi:.0%}] | "
                     f"{_interval(row.time_aloft_s, row.time_aloft_lo, row.time_aloft_hi, '.3g')} | {crash} | "
                     f"{_interval(row.tracking_mean, row.tracking_lo, row.tracking_hi, '.3g')} | {vs} |")
    lines += ["", *_stop_lines(table, levels), *_longest_lines(flown, table), ""]
    if plot_name:
        lines += [f"![flight envelope]({plot_name})", "",
                  "Survival (Wilson 95% interval; dashed: 50%), mean time aloft (95% bootstrap interval), tracking "
                  "RMSE of the survivors (mean, 95% bootstrap interval; log axis) and each estimator's tracking "
                  "paired against the oracle's (geometric mean, 95% t-interval; log axis), per wind level.", ""]
    return lines


def _stop_lines(table, levels: list[str]) -> list[str]:
    """Where each filter's envelope stops."""
    lines = [f"**Where the envelope stops** (the first level, by W20, at which fewer than {SURVIVAL_FLOOR:.0%} of "
             "the vehicles survived):", ""]
    for name, stop in envelope_stops(table).items():
        if stop is None:
            last = table[table["filter"] == name].iloc[-1]
            lines.append(f"- {name}: it does not stop within the levels flown (at {last.scenario}, W20 "
                         f"{last.w20_mps:.4g} m/s, {last.survived} of {last.flown} survived).")
            continue
        certain = stop["survival_hi"] < SURVIVAL_FLOOR
        before = levels[: levels.index(stop["scenario"])]
        lines.append(f"- {name}: at {stop['scenario']} (W20 {stop['w20_mps']:.4g} m/s): {stop['survived']} of "
                     f"{stop['flown']} survived ({stop['survival']:.0%}, 95% CI {stop['survival_lo']:.0%} to "
                     f"{stop['survival_hi']:.0%}" + ("; the whole interval is below 50%" if certain else
                                                     "; the interval still contains 50%: more seeds would tell")
                     + ")" + (f"; it flew {before[-1]} and below" if before else "; it flew no level") + ".")
    return lines + [""]


def _longest_lines(flown, table) -> list[str]:
    """Which estimator keeps its vehicle aloft longest, at the levels where any estimator's vehicle crashed:
    mean time aloft, and the leader's time aloft paired per seed against every other estimator's (pooled ratio
    over those levels, equal weight per level)."""
    estimators = [n for n in _envelope_filters(flown) if n != ORACLE]
    crash_levels = [s for s in dict.fromkeys(table.scenario)
                    if table[(table.scenario == s) & table["filter"].isin(estimators)].crashes.sum() > 0]
    if not estimators:
        return []
    if not crash_levels:
        return ["**Longest aloft**: no estimator's vehicle crashed at any level flown.", ""]
    at = table[table.scenario.isin(crash_levels)]
    mean_aloft = {n: float(at.loc[at["filter"] == n, "time_aloft_s"].mean()) for n in estimators}
    ranked = sorted(estimators, key=lambda n: -mean_aloft[n])
    leader = ranked[0]
    rows = flown[flown.scenario.isin(crash_levels)]
    lines = [f"**Longest aloft**: at the levels where an estimator's vehicle crashed ({', '.join(crash_levels)}), the "
             "mean time aloft over those levels is " + ", ".join(f"{n} {mean_aloft[n]:.3g} s" for n in ranked)
             + (f" (oracle {float(at.loc[at['filter'] == ORACLE, 'time_aloft_s'].mean()):.3g} s)"
                if ORACLE in set(at["filter"]) else "") + "."]
    for other in ranked[1:]:
        r = paired_ratio(rows, "flight_time_s", leader, other)
        v = statistics.verdict(r, claim_below_one=False)
        lines.append(f"- time aloft {leader} / {other}, paired per seed and pooled over those levels: "
                     f"{ratio_text(r)}: {leader} keeping its vehicle aloft longer "
                     + {statistics.HOLDS: "holds (the whole interval is above 1)",
                        statistics.CONTRADICTED: "is contradicted (the whole interval is below 1)",
                        statistics.NOT_RESOLVED: "is not resolved (the interval contains 1)"}[v] + ".")
    return lines + [""]


def plot_envelope(table, path: Path) -> Path:
    """Four panels against the wind level: survival (Wilson), time aloft, survivors' tracking RMSE, / oracle."""
    levels = list(dict.fromkeys(table.scenario))
    labels = [f"{s}\n{table.loc[table.scenario == s, 'w20_mps'].iloc[0]:.3g} m/s" for s in levels]
    names = list(dict.fromkeys(table["filter"]))
    fig = _figure(max(8.0, 1.6 * len(levels) + 2.0), 7.6)
    (ax_s, ax_t), (ax_r, ax_o) = fig.subplots(2, 2, sharex=True)
    width = 0.6 / max(len(names), 1)
    x = np.arange(len(levels), dtype=float)
    for j, name in enumerate(names):
        block = table[table["filter"] == name].set_index("scenario").reindex(levels)
        pos = x + (j - (len(names) - 1) / 2) * width
        colour = filter_colour(name)
        style = dict(color=colour, marker="o", capsize=3, linewidth=1.2, markersize=4, label=name)

        def bars(mean, lo, hi):
            mean, lo, hi = (np.asarray(v, dtype=float) for v in (mean, lo, hi))
            return np.vstack([np.where(np.isfinite(lo), np.maximum(mean - lo, 0), 0),
                              np.where(np.isfinite(hi), np.maximum(hi - mean, 0), 0)])

        ax_s.errorbar(pos, block.survival, yerr=bars(block.survival, block.survival_lo, block.survival_hi), **style)
        ax_t.errorbar(pos, block.time_aloft_s, yerr=bars(block.time_aloft_s, block.time_aloft_lo,
                                                         block.time_aloft_hi), **style)
        ax_r.errorbar(pos, block.tracking_mean, yerr=bars(block.tracking_mean, block.tracking_lo,
                                                          block.tracking_hi), **style)
        if name != ORACLE:
            ratios = [r if isinstance(r, Ratio) else Ratio(math.nan, math.nan, math.nan, 0) for r in block.vs_oracle]
            ax_o.errorbar(pos, [r.value for r in ratios], yerr=bars([r.value for r in ratios], [r.lo for r in ratios],
                                                                    [r.hi for r in ratios]), **style)
    ax_s.axhline(SURVIVAL_FLOOR, color="grey", linestyle="--", linewidth=1)
    ax_s.set_ylim(-0.03, 1.05)
    ax_s.set_ylabel("survival fraction")
    ax_s.set_title("Vehicles that did not crash (Wilson 95% CI)", fontsize=10)
    duration = float(table.duration_s.max())
    ax_t.axhline(duration, color="grey", linestyle=":", linewidth=1)
    ax_t.set_ylim(0, 1.05 * duration)
    ax_t.set_ylabel("time aloft (s)")
    ax_t.set_title("Mean time aloft (95% bootstrap CI)", fontsize=10)
    if np.isfinite(table.tracking_mean.astype(float)).any():
        ax_r.set_yscale("log")
        ax_r.yaxis.set_major_formatter(_plain_log_labels)
        ax_r.yaxis.set_minor_formatter(_plain_log_labels)
    ax_r.set_ylabel("tracking RMSE (m)")
    ax_r.set_title("Tracking RMSE of the survivors (95% bootstrap CI)", fontsize=10)
    ax_o.axhline(1.0, color="grey", linestyle="--", linewidth=1)
    ax_o.set_yscale("log")
    ax_o.yaxis.set_major_formatter(_plain_log_labels)
    ax_o.yaxis.set_minor_formatter(_plain_log_labels)
    if ORACLE not in names:
        ax_o.text(0.5, 0.5, "no oracle in this campaign", transform=ax_o.transAxes, ha="center", color="grey")
    ax_o.set_ylabel("tracking RMSE / oracle's")
    ax_o.set_title("Paired per seed against the oracle (95% t CI)", fontsize=10)
    for ax in (ax_s, ax_t, ax_r, ax_o):
        ax.grid(alpha=0.3, which="both")
    for ax in (ax_r, ax_o):  # slanted: a level's name is longer than its slot
        ax.set_xticks(x, labels, fontsize=8, rotation=25, ha="right", rotation_mode="anchor")
    handles, legend = ax_s.get_legend_handles_labels()
    fig.legend(handles, legend, loc="outside lower center", ncols=len(names), fontsize=8)
    fig.suptitle("Flight envelope", fontsize=11)
    with written_atomically(path, suffix=".png") as partial:  # an interrupted report keeps the earlier plot
        fig.savefig(partial, format="png")
    return path


# --- the report ------------------------------------------------------------------------------------------------


def scenario_order(frame) -> list[str]:
    """Scenarios by increasing wind (W20), then name."""
    w20 = frame.groupby("scenario").w20_mps.first()
    return sorted(w20.index, key=lambda s: (w20[s], s))


def summary_lines(frame, scenarios: list[str]) -> list[str]:
    lines = ["| scenario | filter | trials | position RMSE mean [95% bootstrap CI] (m) | median | mean NEES median | "
             "NEES in band | median step (µs) | wall s/trial |", "|---|---|---:|---|---:|---:|---:|---:|---:|"]
    for s in scenarios:
        for name in _filters(frame):
            block = frame[(frame.scenario == s) & (frame["filter"] == name)]
            if not len(block):
                continue
            mean, lo, hi = bootstrap_mean(block.rmse_position.dropna())
            inside = ((block.nees_mean >= block.nees_lo_95) & (block.nees_mean <= block.nees_hi_95)).mean()
            lines.append(f"| {s} | {name} | {len(block)} | {mean:.4g} [{lo:.4g}, {hi:.4g}] | "
                         f"{block.rmse_position.median():.4g} | {block.nees_mean.median():.3g} | {inside:.0%} | "
                         f"{block.step_time_us_median.median():.0f} | {block.wall_time_s.mean():.2f} |")
    return lines


def code_versions(frame) -> int:
    """How many versions of the code computed the trials of one filter, at most over the filters. A plug-in's
    rows carry the package's digest and its own module's (``package+plugin``); the package's filters the package's
    only, so a campaign mixing them is one version as long as neither changed."""
    if "code_digest" not in frame or not len(frame):
        return 1 if len(frame) else 0
    return int(frame.groupby("filter").code_digest.nunique().max())


def code_check(frame) -> list[str]:
    """A warning when the trials were computed by more than one version of the code."""
    if code_versions(frame) <= 1:
        return []
    counts = frame.code_digest.value_counts()
    return ["", f"**Warning**: these trials were computed by {code_versions(frame)} versions of the code ("
            + ", ".join(f"{digest}: {n} trials" for digest, n in counts.items())
            + "); rerun the campaign into a new directory to compare like with like."]


def earlier_scenario_versions(trials_dir: Path, current: dict[str, str], known: set[str] = frozenset()) -> dict:
    """{scenario: how many trials in ``trials_dir`` were computed with another version of it}: trials of a
    scenario named in ``current`` (name -> its ``config_hash`` now) whose ``config_hash`` differs, i.e. computed
    before its file was edited. ``known`` are trial ids already accounted for (not read). Only files whose name
    starts with a current scenario's name are read."""
    import json
    import re

    counts: dict[str, int] = {}
    if not current or not Path(trials_dir).is_dir():
        return counts
    prefixes = tuple(re.sub(r"[^A-Za-z0-9_.-]", "_", name) + "_" for name in current)
    for path in Path(trials_dir).glob("*.json"):
        if path.stem in known or not path.name.startswith(prefixes):
            continue
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            continue  # not a trial this check can read; the table's own reading reports such files
        name = row.get("scenario") if isinstance(row, dict) else None
        if name in current and row.get("config_hash") != current[name]:
            counts[name] = counts.get(name, 0) + 1
    return counts


def earlier_version_lines(counts: dict[str, int]) -> list[str]:
    """One sentence per scenario of ``earlier_scenario_versions``."""
    return [f"{n} trial{'s' * (n != 1)} {'were' if n != 1 else 'was'} computed with an earlier version of scenario "
            f"{name} (another config_hash); they are kept in the store but not in this table"
            for name, n in sorted(counts.items())]


def truth_check(frame) -> str:
    """Do all filters at a (scenario, seed) share the truth and measurements (the premise of pairing)?"""
    per_seed = frame.groupby(["scenario", "seed"]).truth_digest.nunique()
    bad = per_seed[per_seed > 1]
    if len(bad) == 0:
        return (f"Every filter at a (scenario, seed) ran on identical data (open loop: the same truth and "
                f"measurements; closed loop: its own vehicle in the same gusts) ({len(per_seed)} (scenario, seed) "
                "pairs; same data digest), so the comparisons below are paired.")
    return (f"**Warning**: {len(bad)} of {len(per_seed)} (scenario, seed) pairs have different data (truth and "
            f"measurements, or in closed loop the gusts) across filters ({', '.join(f'{s} seed {k}' for s, k in bad.index[:5])}); the paired "
            "comparisons are not valid for them.")


#: the files ``write_report`` writes in its folder
REPORT_FILES = ("report.md", "rmse_position.png", "tradeoff.png", "nees.png", "envelope.png")


def write_report(frame, out_dir: Path, *, title: str = "Monte Carlo campaign",
                 filters: list[str] | None = None, notes: list[str] = ()) -> Path:
    """Write ``out_dir/report.md`` with ``rmse_position.png``, ``tradeoff.png`` and ``nees.png``.

    ``frame`` holds every finished trial of the campaign, whatever its status; ``filters`` are the filters the
    campaign was asked to run (default: those in ``frame``), so that a claim about a filter that was not run says
    so rather than pointing at failures; ``notes`` are sentences said under the title (trials of earlier versions
    of a scenario, say)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "report.md"
    if not len(frame):
        write_text_atomically(path, f"# {title}\n\nNo trial has finished yet.\n")
        return path
    frame = normalised(frame)
    requested = list(filters) if filters is not None else _filters(frame)
    used = accuracy_rows(frame)
    scenarios = scenario_order(frame)
    seeds = sorted(frame.seed.unique())
    durations = ", ".join(f"{d:g}" for d in sorted(frame.duration_s.unique()))
    dropped = len(frame) - len(used)
    lines = [f"# {title}", "",
             f"{len(frame)} trials: {len(scenarios)} scenarios x {len(seeds)} seeds ({seeds[0]}..{seeds[-1]}) x "
             f"{len(requested)} filters ({', '.join(f for f in requested)}), {durations} s simulated "
             f"each; {len(used)} count for accuracy"
             + (f", {dropped} are left out (see {LEFT_OUT_TITLE})." if dropped else "."), "",
             *(line for note in notes for line in (f"**Note**: {note}.", "")),
             "## Trial statuses", "",
             "Truth status of each trial (error: the trial raised), the filter's status, and how many trials "
             "count for accuracy (truth complete, filter ok).", "",
             *status_lines(frame), "", *left_out_lines(frame)]
    envelope = envelope_table(frame)
    if len(envelope):
        lines += envelope_lines(frame, plot_envelope(envelope, out_dir / "envelope.png").name)
    # the oracle is handed the true state: it flies in the envelope but has no estimate to score
    used = used[[_is_estimator(name) for name in used["filter"]]]
    if not len(used):
        lines += ["No trial completed with filter status ok (of an estimator: the oracle has no estimate to score): "
                  "no claim about accuracy can be checked, and there are no plots of estimation accuracy.", ""]
        lines += ["## The paper's claims, checked here", "", *claim_lines(frame, scenarios, requested)]
        write_text_atomically(path, "\n".join(lines))
        return path
    plotted = scenario_order(used)
    plots = {"rmse": plot_rmse(used, plotted, out_dir / "rmse_position.png"),
             "tradeoff": plot_tradeoff(used, plotted, out_dir / "tradeoff.png"),
             "nees": plot_nees(used, plotted, out_dir / "nees.png")}
    params = frame[frame.status != "error"].groupby("filter").params_path.first()
    particles = frame["n_particles"].dropna().unique()  # only filters with particles have a count
    lines += ["Filter parameters: " + ", ".join(f"{f} {params[f]}" for f in _filters(frame) if f in params)
              + (f"; PF with {', '.join(str(int(n)) for n in particles)} particles." if len(particles) else "."),
              "", "Scenarios: " + "; ".join(
                  f"{s} (W20 {g.w20_mps.iloc[0]:.4g} m/s, sigma_u {g.sigma_u_mps.iloc[0]:.3g}, "
                  f"sigma_w {g.sigma_w_mps.iloc[0]:.3g} m/s, {g.wind_model.iloc[0]})"
                  for s, g in ((s, frame[frame.scenario == s]) for s in scenarios)) + ".",
              "", truth_check(frame[frame.status != "error"]), *code_check(frame), "",
              "## The paper's claims, checked here", "",
              "Paired ratios per seed (geometric mean, 95% t-interval on the log ratio; pooled: every scenario weighs "
              "the same, Welch-Satterthwaite degrees of freedom). A claim holds when the whole interval is on its "
              "side of 1, is contradicted when the whole interval is on the other side, and is not resolved "
              f"otherwise; a difference whose whole interval lies within ±{NEGLIGIBLE:.0%} is negligible. "
              "Accuracy is compared over the seeds at which both filters completed with filter status ok, step "
              "times over the seeds at which both ran. Step times are wall-clock per filter step in busy worker "
              "processes: compare them within a campaign, not across machines.", ""]
    lines += claim_lines(frame, scenarios, requested)
    lines += ["## Per scenario and filter", "",
              "Over the trials that count for accuracy.", "", *summary_lines(used, plotted), ""]
    lines += ["## Plots", "",
              f"![position RMSE]({plots['rmse'].name})", "",
              "Position RMSE per trial; the dashed line is the raw measurements' position RMSE.", "",
              f"![accuracy against compute]({plots['tradeoff'].name})", "",
              "Mean position RMSE with its 95% bootstrap interval over seeds (open circle: median) against the "
              "median step time (bars: interquartile range over trials).", "",
              f"![NEES]({plots['nees'].name})", "",
              "NEES coverage: the fraction of trials whose mean NEES lies inside the chi-square 95% band of a "
              "single run's mean. That band assumes independent steps; filter errors are correlated over a run, "
              "so even a consistent filter falls outside it more often than 5% of the time. A mean NEES far above "
              "the band is an overconfident filter (covariance too small), far below an underconfident one.", ""]
    write_text_atomically(path, "\n".join(lines))
    return path


#: The columns a campaign table (``OUT/trials.parquet``) has whatever its filters and scenarios; a table without
#: them is not one.
REQUIRED_COLUMNS = ("trial_id", "scenario", "filter", "seed", "status", "duration_s", "w20_mps")
#: The default of ``--out``: the campaign's own default ``--out``.
DEFAULT_DIR = Path("runs/campaign")


def build_parser():
    """The command's options (``--help`` names each default)."""
    p = ArgumentParser(prog="python -m quadsim.report",
                       description="Rebuild DIR/report.md and its plots from DIR/trials.parquet, the table a "
                                   "campaign writes (python -m quadsim.campaign --out DIR).")
    p.add_argument("dir", type=path_option, nargs="?", default=None, metavar="DIR",
                   help="a campaign's output directory, as --out (default: --out's)")
    p.add_argument("--out", type=path_option, default=None, metavar="DIR",
                   help=f"a campaign's output directory, the campaign's --out (default: {DEFAULT_DIR}, the "
                        "campaign's default)")
    return p


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    p = build_parser()
    args = p.parse_args(argv)
    if args.dir is not None and args.out is not None and args.dir != args.out:
        p.error(f"the folder {args.dir} and --out {args.out} name two campaigns; give one")
    folder = args.out or args.dir or DEFAULT_DIR
    if folder.exists() and not folder.is_dir():
        fail(p.prog, f"--out {folder}: not a directory; give a campaign's output directory (its --out), which "
                     "holds trials.parquet")
    table = folder / "trials.parquet"
    if not table.is_file():
        fail(p.prog, f"{table}: no such file (run python -m quadsim.campaign --out {folder} first)")
    with handled_signals(p.prog):  # the report and its plots are written atomically: an interrupt keeps the old
        try:
            frame = pd.read_parquet(table)
        except Exception as err:  # not a campaign table (truncated, another format)
            fail(p.prog, f"{table}: cannot be read as a campaign table ({type(err).__name__}: {err})".splitlines()[0])
        missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
        if missing:
            fail(p.prog, f"{table}: not a campaign table (no column {', '.join(missing)}); give the --out folder of "
                         "python -m quadsim.campaign")
        earlier = {}
        if "config_hash" in frame and len(frame):
            current = frame.groupby("scenario").config_hash.first().to_dict()
            earlier = earlier_scenario_versions(folder / "trials", current, set(frame.trial_id))
        print(f"report: {write_report(frame, folder, notes=earlier_version_lines(earlier))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
