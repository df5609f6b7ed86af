"""``report.md``: the sections of the report put together, and the plots beside it."""

from __future__ import annotations

from pathlib import Path

from quadsim.cli import write_text_atomically
from quadsim.experiment.statistics import NEGLIGIBLE, bootstrap_mean
from quadsim.report.claims import claim_lines
from quadsim.report.envelope import envelope_lines, envelope_table, plot_envelope
from quadsim.report.plots import plot_nees, plot_rmse, plot_tradeoff
from quadsim.report.trials import (LEFT_OUT_TITLE, _filters, _is_estimator, accuracy_rows, left_out_lines, normalised,
                                   scenario_order, status_lines)
from quadsim.report.versions import code_check, truth_check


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
