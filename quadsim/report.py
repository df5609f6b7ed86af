"""The campaign report: ``report.md`` and its PNG plots from a table of trials (``quadsim.campaign``).

    python -m quadsim.report runs/campaign          # rebuild DIR/report.md from DIR/trials.parquet

Statistics. Every filter of a campaign runs on the same truth and measurements at a (scenario, seed), so filters are
compared by paired ratios per seed: for a metric m, ``r = m_A / m_B`` at each (scenario, seed), summarised as the
geometric mean of r with a t-interval on ``log r`` (95%). Pooled over scenarios, each scenario weighs the same
(the mean of the per-scenario means of log r, its standard error from theirs). A claim "A < B" holds when the whole
interval of ``m_A / m_B`` lies below 1, is contradicted when it lies above 1, and is not resolved otherwise.

NEES coverage: the fraction of trials whose mean NEES lies inside the chi-square 95% band of one run's mean
(``quadsim.metrics.chi2_mean_bounds``; it treats the steps of a run as independent, which they are not, so even a
consistent filter falls outside it more often than 5% of the time).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from quadsim.cli import write_text_atomically

FILTER_ORDER = ("ekf", "ukf", "pf")
FILTER_COLOURS = {"ekf": "#1f77b4", "ukf": "#2ca02c", "pf": "#d62728"}
CONFIDENCE = 0.95


# --- statistics ------------------------------------------------------------------------------------------------


def t_interval(values, *, confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """Mean of ``values`` and its two-sided t-interval; the interval is NaN for fewer than two values."""
    x = np.asarray(values, dtype=float)
    mean = float(np.mean(x)) if len(x) else math.nan
    if len(x) < 2:
        return mean, math.nan, math.nan
    half = stats.t.ppf(0.5 + confidence / 2, len(x) - 1) * np.std(x, ddof=1) / math.sqrt(len(x))
    return mean, mean - half, mean + half


def bootstrap_mean(values, *, confidence: float = CONFIDENCE, n_resamples: int = 4000) -> tuple[float, float, float]:
    """Mean of ``values`` and its percentile-bootstrap interval (fixed seed: the report is reproducible).

    Unlike the t-interval it stays inside the data's range, which matters for a positive, heavy-tailed quantity
    such as the RMSE of a filter that sometimes loses track."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return (float(np.mean(x)) if len(x) else math.nan), math.nan, math.nan
    means = np.random.default_rng(0).choice(x, size=(n_resamples, len(x))).mean(axis=1)
    tail = 50 * (1 - confidence)
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return float(np.mean(x)), float(lo), float(hi)


def wilson_interval(k: int, n: int, *, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a proportion k / n."""
    if n == 0:
        return math.nan, math.nan
    z = stats.norm.ppf(0.5 + confidence / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


@dataclass(frozen=True)
class Ratio:
    """Geometric-mean paired ratio ``A / B`` of a metric with its 95% interval, over ``n`` pairs."""

    value: float
    lo: float
    hi: float
    n: int

    def verdict(self, claim_below_one: bool) -> str:
        if not np.isfinite(self.lo):
            return "not resolved"
        below, above = self.hi < 1.0, self.lo > 1.0
        if (below and claim_below_one) or (above and not claim_below_one):
            return "holds"
        if below or above:
            return "contradicted"
        return "not resolved"

    def text(self) -> str:
        if not np.isfinite(self.lo):
            return f"{_ratio(self.value)} (n = {self.n}, no interval)"
        return f"{_ratio(self.value)} [{_ratio(self.lo)}, {_ratio(self.hi)}] (n = {self.n})"


def _ratio(value: float) -> str:
    """Four decimals near 1 (where the differences are), four significant digits elsewhere."""
    return f"{value:.4f}" if 0.1 <= value < 10 else f"{value:.4g}"


def paired_log_ratios(frame, metric: str, a: str, b: str) -> dict[str, np.ndarray]:
    """Per scenario, ``log(metric_a / metric_b)`` at every seed where both filters have a finite positive value."""
    wide = frame.pivot_table(index=["scenario", "seed"], columns="filter", values=metric, aggfunc="first")
    out = {}
    for scenario, block in wide.groupby(level="scenario", sort=False):
        if a not in block or b not in block:
            continue
        ratio = np.asarray(block[a] / block[b], dtype=float)
        out[scenario] = np.log(ratio[np.isfinite(ratio) & (ratio > 0)])
    return out


def paired_ratio(frame, metric: str, a: str, b: str, *, scenario: str | None = None) -> Ratio:
    """Paired ratio ``A / B`` in one scenario, or pooled (equal weight per scenario) when ``scenario`` is None."""
    logs = paired_log_ratios(frame, metric, a, b)
    if scenario is not None:
        x = logs.get(scenario, np.array([]))
        mean, lo, hi = t_interval(x)
        return Ratio(math.exp(mean) if np.isfinite(mean) else math.nan, math.exp(lo), math.exp(hi), len(x))
    groups = [x for x in logs.values() if len(x)]
    if not groups:
        return Ratio(math.nan, math.nan, math.nan, 0)
    mean = float(np.mean([x.mean() for x in groups]))
    n = sum(len(x) for x in groups)
    if any(len(x) < 2 for x in groups):
        return Ratio(math.exp(mean), math.nan, math.nan, n)
    se = math.sqrt(sum(x.var(ddof=1) / len(x) for x in groups)) / len(groups)
    half = stats.t.ppf(0.5 + CONFIDENCE / 2, sum(len(x) - 1 for x in groups)) * se
    return Ratio(math.exp(mean), math.exp(mean - half), math.exp(mean + half), n)


# --- the paper's claims ----------------------------------------------------------------------------------------

#: (label, metric, [(A, B), ...]): the claim is that metric_A < metric_B for every pair.
CLAIMS = (
    ("(a) the UKF is more accurate than the EKF", "rmse_position", [("ukf", "ekf")]),
    ("(b) the EKF is the fastest", "step_time_us_median", [("ekf", "ukf"), ("ekf", "pf")]),
    ("(c) the PF is the slowest", "step_time_us_median", [("ukf", "pf"), ("ekf", "pf")]),
    ("(d) the PF is the least accurate", "rmse_position", [("ekf", "pf"), ("ukf", "pf")]),
)
#: A paired ratio whose whole interval lies within 1 +- NEGLIGIBLE is reported as a negligible difference.
NEGLIGIBLE = 0.01
METRIC_WORDS = {"rmse_position": "position RMSE", "step_time_us_median": "median step time"}


def combine(verdicts: list[str]) -> str:
    if "contradicted" in verdicts:
        return "contradicted"
    return "holds" if verdicts and all(v == "holds" for v in verdicts) else "not resolved"


def claim_lines(frame, scenarios: list[str]) -> list[str]:
    """Markdown lines: each claim's verdict, pooled and per scenario, with the paired ratios behind it."""
    present = set(frame["filter"])
    lines = []
    for label, metric, pairs in CLAIMS:
        missing = sorted({f for pair in pairs for f in pair} - present)
        if missing:
            lines += [f"- **{label}**: not tested (no completed {', '.join(m.upper() for m in missing)} trials in "
                      "this campaign; see the trials left out above).", ""]
            continue
        pooled = [(a, b, paired_ratio(frame, metric, a, b)) for a, b in pairs]
        verdict = combine([r.verdict(True) for _, _, r in pooled])
        per_scenario = {s: combine([paired_ratio(frame, metric, a, b, scenario=s).verdict(True) for a, b in pairs])
                        for s in scenarios}
        holds_in = [s for s, v in per_scenario.items() if v == "holds"]
        against = [s for s, v in per_scenario.items() if v == "contradicted"]
        closest = max(pooled, key=lambda p: p[2].value)  # the pair nearest to contradicting "A < B"
        within = all(np.isfinite(r.lo) and 1 - NEGLIGIBLE < r.lo and r.hi < 1 + NEGLIGIBLE for _, _, r in pooled)
        if verdict == "not resolved":
            note = f" (any difference is within ±{NEGLIGIBLE:.0%})" if within else ""
        else:
            a, b, r = closest
            note = (f" ({'closest: ' if len(pooled) > 1 else ''}{a.upper()}/{b.upper()} = {_ratio(r.value)}"
                    f"{', negligible in practice' if within else ''})")
        lines.append(f"- **{label}: {verdict.upper()}**{note} pooled over the scenarios; per scenario it holds in "
                     f"{len(holds_in)} of {len(scenarios)}" + (f" ({', '.join(holds_in)})" if holds_in else "")
                     + (f", is contradicted in {', '.join(against)}" if against else "") + ".")
        for a, b, r in pooled:
            lines.append(f"  - {METRIC_WORDS[metric]} {a.upper()} / {b.upper()} = {r.text()}, i.e. "
                         f"{a.upper()} {_percent(r)} (pooled; claim: below 1)")
        for s in scenarios:
            parts = [f"{a.upper()}/{b.upper()} {paired_ratio(frame, metric, a, b, scenario=s).text()}"
                     for a, b in pairs]
            lines.append(f"  - {s}: {per_scenario[s]}; " + "; ".join(parts))
        lines.append("")
    return lines


def _percent(r: Ratio) -> str:
    change = (r.value - 1.0) * 100
    side = "lower" if change < 0 else "higher"
    if not np.isfinite(r.lo):
        return f"{abs(change):.2g}% {side}"
    return f"{abs(change):.3g}% {side} (95% CI {(r.lo - 1) * 100:+.3g}% to {(r.hi - 1) * 100:+.3g}%)"


# --- plots -----------------------------------------------------------------------------------------------------


def _figure(width: float, height: float):
    from matplotlib.figure import Figure  # no pyplot: no global state, the Agg canvas writes the PNG

    return Figure(figsize=(width, height), dpi=110, layout="constrained")


def _filters(frame) -> list[str]:
    return [f for f in FILTER_ORDER if f in set(frame["filter"])] + sorted(set(frame["filter"]) - set(FILTER_ORDER))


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
        colour = FILTER_COLOURS.get(name, "grey")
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
    fig.savefig(path)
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
            colour = FILTER_COLOURS.get(name, "grey")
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
    fig.savefig(path)
    return path


def plot_nees(frame, scenarios: list[str], path: Path) -> Path:
    """Left: fraction of trials inside the single-run 95% band (Wilson CI). Right: mean NEES, log axis."""
    filters = _filters(frame)
    fig = _figure(max(9.0, 3.0 + 2.6 * len(scenarios)), 4.6)
    left, right = fig.subplots(1, 2)
    width = 0.8 / len(filters)
    rng = np.random.default_rng(0)  # horizontal jitter of the points only
    for j, name in enumerate(filters):
        colour = FILTER_COLOURS.get(name, "grey")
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
    fig.savefig(path)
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


def excluded_lines(frame) -> list[str]:
    """One bullet per (scenario, filter, status) of the trials left out, with the first error message."""
    bad = frame[(frame.status != "complete") | ~np.isfinite(frame.rmse_position.astype(float))]
    if not len(bad):
        return []
    lines = [""]
    for (scenario, name, status), group in bad.groupby(["scenario", "filter", "status"], sort=False):
        total = int(((frame.scenario == scenario) & (frame["filter"] == name)).sum())
        message = group.error.dropna().iloc[0] if "error" in group and group.error.notna().any() else status
        lines.append(f"- {name.upper()} at {scenario}: {len(group)} of {total} trials {status} "
                     f"(seeds {', '.join(str(s) for s in group.seed.head(10))}; {message})")
    return lines + [""]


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
        return (f"Every filter at a (scenario, seed) ran on identical truth and measurements "
                f"({len(per_seed)} (scenario, seed) pairs; same data digest), so the comparisons below are paired.")
    return (f"**Warning**: {len(bad)} of {len(per_seed)} (scenario, seed) pairs have different truth or "
            f"measurements across filters ({', '.join(f'{s} seed {k}' for s, k in bad.index[:5])}); the paired "
            "comparisons are not valid for them.")


def write_report(frame, out_dir: Path, *, title: str = "Monte Carlo campaign") -> Path:
    """Write ``out_dir/report.md`` with ``rmse_position.png``, ``tradeoff.png`` and ``nees.png``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    complete = frame[(frame.status == "complete") & np.isfinite(frame.rmse_position)]
    dropped = len(frame) - len(complete)
    scenarios = scenario_order(complete) if len(complete) else []
    if not scenarios:
        path = out_dir / "report.md"
        path.write_text(f"# {title}\n\nNo complete trial with a finite RMSE ({len(frame)} trials).\n")
        return path
    plots = {"rmse": plot_rmse(complete, scenarios, out_dir / "rmse_position.png"),
             "tradeoff": plot_tradeoff(complete, scenarios, out_dir / "tradeoff.png"),
             "nees": plot_nees(complete, scenarios, out_dir / "nees.png")}
    params = complete.groupby("filter").params_path.first()
    particles = complete.loc[complete["filter"] == "pf", "n_particles"].dropna().unique()
    durations = ", ".join(f"{d:g}" for d in sorted(complete.duration_s.unique()))
    seeds = sorted(complete.seed.unique())
    lines = [f"# {title}", "",
             f"{len(frame)} trials: {len(scenarios)} scenarios x {len(seeds)} seeds "
             f"({seeds[0]}..{seeds[-1]}) x {len(params)} filters, {durations} s simulated each."
             + (f" {dropped} trials did not complete or gave a non-finite RMSE and are left out of everything "
                f"below:" if dropped else ""),
             *excluded_lines(frame),
             "", "Filter parameters: " + ", ".join(f"{f.upper()} {params[f]}" for f in _filters(complete))
             + (f"; PF with {', '.join(str(int(n)) for n in particles)} particles." if len(particles) else "."),
             "", "Scenarios: " + "; ".join(
                 f"{s} (W20 {g.w20_mps.iloc[0]:.4g} m/s, sigma_u {g.sigma_u_mps.iloc[0]:.3g}, "
                 f"sigma_w {g.sigma_w_mps.iloc[0]:.3g} m/s, {g.wind_model.iloc[0]})"
                 for s, g in ((s, complete[complete.scenario == s]) for s in scenarios)) + ".",
             "", truth_check(complete), *code_check(frame), "",
             "## The paper's claims, checked here", "",
             "Paired ratios per seed (geometric mean, 95% t-interval on the log ratio; pooled: every scenario weighs "
             "the same). A claim holds when the whole interval is on its side of 1, is contradicted when the whole "
             "interval is on the other side, and is not resolved otherwise. Step times are wall-clock per "
             "filter step in busy worker processes: compare them within a campaign, not across machines.", ""]
    lines += claim_lines(complete, scenarios)
    lines += ["## Per scenario and filter", ""] + summary_lines(complete, scenarios) + [""]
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
    path = out_dir / "report.md"
    write_text_atomically(path, "\n".join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    from quadsim.cli import ArgumentParser, fail

    p = ArgumentParser(prog="python -m quadsim.report", description="Rebuild DIR/report.md from DIR/trials.parquet.")
    p.add_argument("dir", type=Path, help="a campaign's output directory")
    args = p.parse_args(argv)
    table = args.dir / "trials.parquet"
    if not table.is_file():
        fail(p.prog, f"{table}: no such file (run python -m quadsim.campaign first)")
    print(f"report: {write_report(pd.read_parquet(table), args.dir)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
