"""The checks on the data behind a report: one version of the code per filter, one of each scenario, the
same data for every filter at a seed."""

from __future__ import annotations

from pathlib import Path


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
    scenario named in ``current`` (name -> the ``config_hash`` of its file as it stands) whose ``config_hash``
    differs, i.e. computed from another version of its file. ``known`` are trial ids already accounted for (not read). Only files whose name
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
