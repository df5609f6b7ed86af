"""The flight envelope of the closed-loop trials: survival, time aloft and tracking per wind level, its
section of the report and its plot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quadsim.cli import written_atomically
from quadsim.experiment import statistics
from quadsim.experiment.statistics import Ratio, bootstrap_mean, wilson_interval
from quadsim.report.claims import paired_ratio, ratio_text
from quadsim.report.plots import _figure, _plain_log_labels, filter_colour
from quadsim.report.trials import _filters, scenario_order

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
