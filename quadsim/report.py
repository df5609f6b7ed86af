"""The campaign report: ``report.md`` and its PNG plots from a table of trials (``quadsim.campaign``).

    python -m quadsim.report runs/campaign          # rebuild DIR/report.md from DIR/trials.parquet

The statistics are those of ``quadsim.experiment.statistics``: paired ratios per seed (geometric mean, 95%
t-interval on the log ratio), pooled over scenarios with equal weight per scenario; a claim "A < B" holds when the whole interval of
``m_A / m_B`` lies below 1, is contradicted when it lies above 1, and is not resolved otherwise.

Which trials count. Every trial has a truth status (complete, unstable, crashed, nonfinite; error when the trial
raised) and a filter status (ok, lost, collapsed). Accuracy (RMSE, NEES) is compared only over trials that completed
with filter status ok, and a pair at a seed counts only when both filters qualify; step times are compared over
every trial that ran (all but errors), since a filter's cost per step is measured whatever became of its estimate.
The report counts every status per scenario and filter and lists the trials left out, with their reasons.

NEES coverage: the fraction of trials whose mean NEES lies inside the chi-square 95% band of one run's mean
(``quadsim.experiment.metrics.chi2_mean_bounds``; it treats the steps of a run as independent, which they are
not, so even a consistent filter falls outside it more often than 5% of the time).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from quadsim.experiment import statistics
from quadsim.cli import write_text_atomically, written_atomically
from quadsim.experiment.statistics import NEGLIGIBLE, Ratio, bootstrap_mean, wilson_interval



def filter_colour(name: str) -> str:
    """The filter's colour in the plots: the recording's, from the filter registry (one palette)."""
    from quadsim.experiment.record import filter_style

    return "#%02x%02x%02x" % filter_style(name).color
#: Truth statuses of a trial, "error" for a trial that raised; filter statuses. Table columns in this order.
TRUTH_STATUSES = ("complete", "unstable", "crashed", "nonfinite", "error")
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
    """Per (scenario, filter): number of trials, of each truth and filter status, and of those used for accuracy."""
    import pandas as pd

    frame = normalised(frame)
    used = accuracy_rows(frame)
    rows = []
    for (scenario, name), block in frame.groupby(["scenario", "filter"], sort=False):
        truth = block["status"].value_counts()
        filt = block["filter_status"].value_counts()
        extra = sorted(set(truth.index) - set(TRUTH_STATUSES)) + sorted(set(filt.index) - set(FILTER_STATUSES))
        row = {"scenario": scenario, "filter": name, "trials": len(block)}
        row |= {s: int(truth.get(s, 0)) for s in TRUTH_STATUSES}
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
    table = status_counts(frame)
    table["filter"] = table["filter"].str.upper()
    return table.to_string(index=False)


def status_lines(frame) -> list[str]:
    """The status counts as a markdown table."""
    table = status_counts(frame)
    header = list(table.columns)
    lines = ["| " + " | ".join(header) + " |", "|---|---|" + "---:|" * (len(header) - 2)]
    for row in table.itertuples(index=False):
        cells = [str(row[0]), str(row[1]).upper(), *(str(int(v)) for v in row[2:])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _reason(row) -> str:
    """Why one trial does not count for accuracy, in a few words."""
    status, filter_status = row["status"], row["filter_status"]
    if status == "error":
        return f"error: {row['error']}" if isinstance(row["error"], str) else "error"
    parts = []
    if status != "complete":
        crash = row["crash_time_s"]
        parts.append(f"crashed at {float(crash):.3g} s" if status == "crashed" and crash is not None
                     and np.isfinite(float(crash)) else status)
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
    out = out.assign(reason=[_reason(row) for _, row in out.iterrows()])
    lines = [f"## {LEFT_OUT_TITLE}", "",
             f"{len(out)} of {len(frame)} trials are left out of the accuracy comparisons (RMSE, NEES), which use "
             "only trials that completed with filter status ok; the step-time comparisons leave out only the "
             "trials with status error. Every trial is in trials.parquet (columns status, filter_status, "
             "status_detail, crash_time_s, error).", ""]
    for (scenario, name, reason), group in out.groupby(["scenario", "filter", "reason"], sort=False):
        seeds = sorted(int(s) for s in group.seed)
        shown = ", ".join(map(str, seeds[:max_seeds])) + (f", ... ({len(seeds) - max_seeds} more)"
                                                            if len(seeds) > max_seeds else "")
        total = int(((frame.scenario == scenario) & (frame["filter"] == name)).sum())
        lines.append(f"- {name.upper()} at {scenario}: {len(group)} of {total} trials, {reason} "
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
        return f"no {name.upper()} trial of this campaign has finished; run the campaign again to run them"
    if not (rows["filter"] == name).any():
        which = "completed with filter status ok" if accuracy else "ran without an error"
        return f"none of the {total} {name.upper()} trials {which}; see {LEFT_OUT_TITLE} above"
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
            note = (f" ({'closest: ' if len(pooled) > 1 else ''}{a.upper()}/{b.upper()} = {_ratio(r.value)}"
                    f"{', negligible in practice' if within else ''})")
        lines.append(f"- **{label}: {verdict.upper()}**{note} pooled over the scenarios; per scenario it holds in "
                     f"{len(holds_in)} of {len(scenarios)}" + (f" ({', '.join(holds_in)})" if holds_in else "")
                     + (f", is contradicted in {', '.join(against)}" if against else "") + ".")
        for a, b, r in pooled:
            lines.append(f"  - {METRIC_WORDS[metric]} {a.upper()} / {b.upper()} = {ratio_text(r)}"
                         + (f", i.e. {a.upper()} {_percent(r)}" if r.n else "") + " (pooled; claim: below 1)")
        for s in scenarios:
            parts = [f"{a.upper()}/{b.upper()} {ratio_text(paired_ratio(rows, metric, a, b, scenario=s))}"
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


def _filters(frame) -> list[str]:
    from quadsim.filters import FILTERS  # registered filters in registration order, then the others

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
        ax.plot([], [], "s", color=colour, label=name.upper())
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
            ax.errorbar(x, mean, xerr=xerr, yerr=yerr, fmt="o", capsize=4, color=colour, label=name.upper())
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
        left.bar(pos, fractions, width * 0.9, yerr=errors, capsize=3, color=colour, alpha=0.8, label=name.upper())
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
            lines.append(f"| {s} | {name.upper()} | {len(block)} | {mean:.4g} [{lo:.4g}, {hi:.4g}] | "
                         f"{block.rmse_position.median():.4g} | {block.nees_mean.median():.3g} | {inside:.0%} | "
                         f"{block.step_time_us_median.median():.0f} | {block.wall_time_s.mean():.2f} |")
    return lines


def code_check(frame) -> list[str]:
    """A warning when the trials were computed by more than one version of the code."""
    if "code_digest" not in frame or frame.code_digest.nunique() <= 1:
        return []
    counts = frame.code_digest.value_counts()
    return ["", f"**Warning**: these trials were computed by {len(counts)} versions of the code ("
            + ", ".join(f"{digest}: {n} trials" for digest, n in counts.items())
            + "); rerun the campaign into a new directory to compare like with like."]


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


def write_report(frame, out_dir: Path, *, title: str = "Monte Carlo campaign",
                 filters: list[str] | None = None) -> Path:
    """Write ``out_dir/report.md`` with ``rmse_position.png``, ``tradeoff.png`` and ``nees.png``.

    ``frame`` holds every finished trial of the campaign, whatever its status; ``filters`` are the filters the
    campaign was asked to run (default: those in ``frame``), so that a claim about a filter that was not run says
    so rather than pointing at failures."""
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
             f"{len(requested)} filters ({', '.join(f.upper() for f in requested)}), {durations} s simulated "
             f"each; {len(used)} count for accuracy"
             + (f", {dropped} are left out (see {LEFT_OUT_TITLE})." if dropped else "."), "",
             "## Trial statuses", "",
             "Truth status of each trial (error: the trial raised), the filter's status, and how many trials "
             "count for accuracy (truth complete, filter ok).", "",
             *status_lines(frame), "", *left_out_lines(frame)]
    if not len(used):
        lines += ["No trial completed with filter status ok: no claim about accuracy can be checked, and there "
                  "are no plots.", ""]
        lines += ["## The paper's claims, checked here", "", *claim_lines(frame, scenarios, requested)]
        write_text_atomically(path, "\n".join(lines))
        return path
    plotted = scenario_order(used)
    plots = {"rmse": plot_rmse(used, plotted, out_dir / "rmse_position.png"),
             "tradeoff": plot_tradeoff(used, plotted, out_dir / "tradeoff.png"),
             "nees": plot_nees(used, plotted, out_dir / "nees.png")}
    params = frame[frame.status != "error"].groupby("filter").params_path.first()
    particles = frame["n_particles"].dropna().unique()  # only filters with particles have a count
    lines += ["Filter parameters: " + ", ".join(f"{f.upper()} {params[f]}" for f in _filters(frame) if f in params)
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


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    from quadsim.cli import ArgumentParser, fail, handled_signals

    p = ArgumentParser(prog="python -m quadsim.report", description="Rebuild DIR/report.md from DIR/trials.parquet.")
    p.add_argument("dir", type=Path, help="a campaign's output directory")
    args = p.parse_args(argv)
    table = args.dir / "trials.parquet"
    if not table.is_file():
        fail(p.prog, f"{table}: no such file (run python -m quadsim.campaign first)")
    with handled_signals(p.prog):  # the report and its plots are written atomically: an interrupt keeps the old
        try:
            frame = pd.read_parquet(table)
        except Exception as err:  # not a campaign table (truncated, another format)
            fail(p.prog, f"{table}: cannot be read as a campaign table ({type(err).__name__}: {err})".splitlines()[0])
        print(f"report: {write_report(frame, args.dir)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
