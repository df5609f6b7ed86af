"""``python -m quadsim.report``: rebuild a campaign's report from its table of trials."""

from __future__ import annotations

from pathlib import Path

from quadsim.cli import ArgumentParser, fail, handled_signals, path_option
from quadsim.report.document import write_report
from quadsim.report.versions import earlier_scenario_versions, earlier_version_lines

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
