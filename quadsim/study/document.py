"""The results page: its tables (a run part's per seed and filter, a campaign part's summary and report), the
plot of a run part, and the page itself."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from quadsim.study.reading import CLOSED_LOOP_SUMMARY, OPEN_LOOP_SUMMARY, Part, Study, _rel


def plot_runs(metrics: list[dict], path: Path) -> Path:
    """Bars of each filter's position RMSE per seed beside the raw measurements' (and, closed loop, the tracking
    RMSE of each filter's vehicle)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from quadsim.report import filter_colour

    names = list(dict.fromkeys(n for m in metrics for n in m["filters"]))
    closed = any("flight" in f for m in metrics for f in m["filters"].values())
    panels = [("position RMSE (m)", lambda f: f.get("rmse_position"))]
    if closed:
        panels.append(("tracking RMSE (m)", lambda f: (f.get("flight") or {}).get("tracking_rmse_position")))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels) + 1.5, 3.4), squeeze=False)
    width = 0.8 / max(len(names), 1)
    x = np.arange(len(metrics))
    for ax, (label, value) in zip(axes[0], panels):
        for i, name in enumerate(names):
            heights = [value(m["filters"][name]) if name in m["filters"] else None for m in metrics]
            offsets = x + (i - (len(names) - 1) / 2) * width
            ax.bar(offsets, [np.nan if h is None else h for h in heights], width, label=name,
                   color=filter_colour(name))
            for at, m, h in zip(offsets, metrics, heights):  # a filter that is not ok says so on its bar
                status = m["filters"].get(name, {}).get("status", "ok")
                if status != "ok" and h is not None:
                    ax.annotate(status, (at, h), ha="center", va="bottom", fontsize=7)
        if label.startswith("position"):
            raw = [float(np.hypot(m["measurement_rmse"]["p_n"], m["measurement_rmse"]["h"])) for m in metrics]
            ax.scatter(x, raw, marker="_", s=400, color="black", label="measurements", zorder=3)
        shown = [v for m in metrics for f in m["filters"].values() if (v := value(f)) is not None and v > 0]
        if label.startswith("position"):
            shown += raw
        if shown and max(shown) > 30 * min(shown):  # a lost filter's error would flatten the others' bars
            ax.set_yscale("log")
        ax.set_xticks(x, [f"seed {m['seed']}\n{m['status']}" for m in metrics])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0][-1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@dataclass
class PartResult:
    part: Part
    commands: list[str]
    seconds: float
    lines: list[str]
    plots: dict[str, Path] = field(default_factory=dict)  # page file name -> file to copy


def _number(value) -> str:
    """A figure as the page's tables show it: four significant digits; missing is a dash."""
    if value is None or (isinstance(value, float) and value != value):
        return "–"
    if isinstance(value, (int,)) and not isinstance(value, bool):
        return str(value)
    return f"{float(value):.4g}"


def run_table(metrics: list[dict]) -> list[str]:
    """One row per (seed, filter) of ``quadsim.run --metrics`` files."""
    closed = any("flight" in f for m in metrics for f in m["filters"].values())
    head = ["seed", "truth", "simulated s", "filter", "status", "RMSE p_n (m)", "RMSE h (m)", "position RMSE (m)",
            "mean NEES", "mean NIS"] + (["tracking RMSE (m)"] if closed else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 4 + "---|" + "---:|" * (len(head) - 5)]
    for m in metrics:
        truth = m["status"] + (f" at {m['crash_time_s']:.1f} s" if m.get("crash_time_s") is not None else "")
        lines.append("| " + " | ".join([str(m["seed"]), truth, _number(m["simulated_s"]), "measurements", "",
                                        _number(m["measurement_rmse"]["p_n"]), _number(m["measurement_rmse"]["h"]),
                                        "", "", ""] + ([""] if closed else [])) + " |")
        for name, f in m["filters"].items():
            row = [str(m["seed"]), truth, _number(m["simulated_s"]), f"`{name}`", f["status"],
                   _number(f["rmse"].get("p_n")), _number(f["rmse"].get("h")), _number(f.get("rmse_position")),
                   _number(f.get("nees_mean")), _number(f.get("nis_mean"))]
            if closed:
                row.append(_number((f.get("flight") or {}).get("tracking_rmse_position")))
            lines.append("| " + " | ".join(row) + " |")
    return lines + [""]


def campaign_lines(part: Part, out_dir: Path) -> tuple[list[str], dict[str, Path]]:
    """A campaign part's summary table (medians over the trials that count) and its report, with its plots."""
    import pandas as pd

    frame = pd.read_parquet(out_dir / "trials.parquet")
    closed = "tracking_rmse_position" in frame and frame["tracking_rmse_position"].notna().any()
    columns = list(part.summary or (CLOSED_LOOP_SUMMARY if closed else OPEN_LOOP_SUMMARY))
    columns = [c for c in columns if c in frame]
    lines = ["Medians over the trials whose truth completed and whose filter stayed `ok`:", "",
             "| scenario | filter | trials | complete | crashed | filter ok | " + " | ".join(columns) + " |",
             "|---|---|---:|---:|---:|---:|" + "---:|" * len(columns)]
    for (scenario, name), group in frame.groupby(["scenario", "filter"], sort=False):
        used = group[(group.status == "complete") & (group.filter_status == "ok")]
        row = [scenario, f"`{name}`", str(len(group)), str(int((group.status == "complete").sum())),
               str(int((group.status == "crashed").sum())), str(int((group.filter_status == "ok").sum()))]
        row += [_number(used[c].median()) if len(used) else "–" for c in columns]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    report = (out_dir / "report.md").read_text()
    plots = {}
    for png in sorted(out_dir.glob("*.png")):
        plots[f"{part.name}_{png.name}"] = png
    study_name = out_dir.parent.name
    report = re.sub(r"\]\(([\w.-]+\.png)\)", lambda m: f"]({study_name}/{part.name}_{m.group(1)})", report)
    report = re.sub(r"^(#+) ", lambda m: "##" + m.group(1) + " ", report, flags=re.M)
    report = re.sub(r"^### Monte Carlo campaign", "### The campaign's report", report, count=1, flags=re.M)
    return lines + ["The campaign's own report (`report.md`, as `python -m quadsim.report` writes it):", "",
                    report.strip(), ""], plots


def page(study: Study, stamp_: dict[str, str], results: list[PartResult], seconds: float) -> str:
    rel = _rel(study.path)
    link = f"[{rel}](../../{rel})" if not Path(rel).is_absolute() else f"`{rel}`"
    lines = [f"# {study.title}", "",
             f"*Generated by `python -m quadsim.study {rel}` from {link}; do not edit by hand: rerun the command.*",
             ""]
    if study.about:
        lines += [study.about, ""]
    if study.guide:
        lines += [f"**In the guide**: {study.guide}", ""]
    if study.size:
        lines += [f"**Size**: {study.size}", ""]
    lines += ["| stamp | |", "|---|---|"]
    lines += [f"| {k} | {'`' + v + '`' if k in ('commit', 'command') else v} |" for k, v in stamp_.items()]
    lines += [f"| time | {seconds:.0f} s wall for the whole study |", ""]
    for result in results:
        part = result.part
        lines += [f"## {part.name} ({part.kind}, {result.seconds:.0f} s)", ""]
        if part.about:
            lines += [part.about, ""]
        lines += ["```bash", *result.commands, "```", ""]
        lines += result.lines
    lines += ["## The study file", "", "```yaml", study.text.rstrip(), "```", ""]
    return "\n".join(lines)

