"""The PNG plots of estimation accuracy: position RMSE, accuracy against compute, NEES coverage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quadsim.cli import written_atomically
from quadsim.experiment.record import filter_style
from quadsim.experiment.statistics import bootstrap_mean, wilson_interval
from quadsim.report.trials import _filters


def filter_colour(name: str) -> str:
    """The filter's colour in the plots: the recording's, from the filter registry (one palette)."""
    return "#%02x%02x%02x" % filter_style(name).color


def _figure(width: float, height: float):
    from matplotlib.figure import Figure  # no pyplot: no global state, the Agg canvas writes the PNG

    return Figure(figsize=(width, height), dpi=110, layout="constrained")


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
