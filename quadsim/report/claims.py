"""Paired comparisons of two filters per seed, and the paper's claims checked with them."""

from __future__ import annotations

import numpy as np

from quadsim.experiment import statistics
from quadsim.experiment.statistics import NEGLIGIBLE, Ratio
from quadsim.report.trials import LEFT_OUT_TITLE, _filters, accuracy_rows, timing_rows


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
