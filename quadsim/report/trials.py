"""Which trials count: the statuses of every trial, those left out of the accuracy comparisons and why,
and the order of the scenarios and filters in every table."""

from __future__ import annotations

import functools

import numpy as np

from quadsim.filters import resolve
from quadsim.registry import FILTERS

#: Truth statuses of a trial, "error" for a trial that raised; filter statuses. Table columns in this order.
TRUTH_STATUSES = ("complete", "unstable", "crashed", "nonfinite", "aborted", "error")
FILTER_STATUSES = ("ok", "lost", "collapsed")
#: Status names a store may hold in another spelling, each read as its name in ``TRUTH_STATUSES``.
_LEGACY_STATUS = {"non-finite state": "nonfinite"}
LEFT_OUT_TITLE = "Trials left out"


def normalised(frame):
    """The table with the status columns every report needs, also for a store that lacks some of them:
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


def scenario_order(frame) -> list[str]:
    """Scenarios by increasing wind (W20), then name."""
    w20 = frame.groupby("scenario").w20_mps.first()
    return sorted(w20.index, key=lambda s: (w20[s], s))


def _filters(frame) -> list[str]:
    # registered filters in registration order, then the others
    order = FILTERS.names()
    return [f for f in order if f in set(frame["filter"])] + sorted(set(frame["filter"]) - set(order))


@functools.cache
def _is_estimator(name: str) -> bool:
    """False for a registered entry that does not estimate (the oracle); True for the others and for a filter
    this process cannot load."""
    try:
        return resolve(name).estimator
    except Exception:
        return True
