"""``python -m quadsim.study``: the options, the check of every study named before any runs, and the run of
each in turn."""

from __future__ import annotations

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)
import shlex
import sys

from quadsim.cli import EXIT_FAILED_RUN, ArgumentParser, fail, handled_signals, path_option
from quadsim.config import ConfigError
from quadsim.study.reading import RESULTS_DIR, STUDY_DIR, WORK_DIR, _rel, read_study
from quadsim.study.running import PROG, PartFailed, _say, run_study


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Rerun study files (studies/*.yaml) and write their results pages "
                       "(docs/results/NAME.md and its plots), stamped with the commit, date, CPU, versions and the "
                       "command.")
    p.add_argument("studies", nargs="*", type=path_option, metavar="STUDY.yaml", help="study files to run")
    p.add_argument("--all", action="store_true", help="every study in studies/ (default: only those named)")
    p.add_argument("--results", type=path_option, default=RESULTS_DIR, metavar="DIR",
                   help=f"where the pages go (default: {_rel(RESULTS_DIR)})")
    p.add_argument("--work", type=path_option, default=WORK_DIR, metavar="DIR",
                   help=f"where the commands' own outputs go, one folder per study (default: {WORK_DIR})")
    p.add_argument("--resume", action="store_true",
                   help="keep the commands' earlier outputs in --work (a campaign then runs only missing trials; "
                        "default: each study starts afresh)")
    p.add_argument("--check", action="store_true", help="check the study files and stop (nothing is run)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (default: bars on stderr)")
    return p


def parse_args(argv: list[str] | None):
    p = build_parser()
    args = p.parse_args(argv)
    if args.all:
        args.studies = sorted({*args.studies, *STUDY_DIR.glob("*.yaml")})
    if not args.studies:
        p.error("name at least one study file, or give --all")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    command = "python -m quadsim.study " + " ".join(
        shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    with handled_signals(PROG):
        try:
            studies = [read_study(path) for path in args.studies]
        except ConfigError as err:
            fail(PROG, str(err))
        names = [s.name for s in studies]
        for study in studies:
            if names.count(study.name) > 1:
                fail(PROG, f"{study.path}: two study files named {study.name} would write one page")
        if args.check:
            _say(f"{len(studies)} stud{'ies' if len(studies) != 1 else 'y'} checked: " + ", ".join(names))
            return 0
        times, failed = {}, []
        for i, study in enumerate(studies, 1):  # a study that fails leaves its page as it was; the others run
            try:
                times[study.name] = run_study(study, results_dir=args.results, work_root=args.work,
                                              command=command, resume=args.resume, progress=not args.no_progress,
                                              index=f"[{i}/{len(studies)}]")
            except PartFailed as err:
                print(f"{PROG}: error: {study.path}: {err}; its page was left as it was", file=sys.stderr)
                failed.append(study.name)
        if len(studies) > 1:
            _say("done: " + ", ".join(f"{name} {t:.0f} s" for name, t in times.items())
                 + (f"; failed: {', '.join(failed)}" if failed else ""))
    return EXIT_FAILED_RUN if failed else 0

