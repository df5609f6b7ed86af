"""``python -m quadsim.study``: rerun a study file and write its results page.

Examples::

    python -m quadsim.study studies/envelope.yaml
    python -m quadsim.study studies/*.yaml
    python -m quadsim.study --all

A study file (``studies/NAME.yaml``) says what a measured table or figure group of the guide is made from: its
``parts``, each one run of a command of this package (``campaign``, ``run``, ``tune``) with that command's own
options as keys, or a ``benchmark`` script whose printed figures are kept. The runner checks every study named
before it runs any (an unknown key, a bad value or a missing file is one line naming the file, the key and the
value; exit status 2), runs the parts in turn with the commands' own machinery, and writes ``docs/results/NAME.md``
with its plots in ``docs/results/NAME/``: the figures, each part's exact command, and a stamp (commit, date, CPU,
Python and library versions, the runner's command). A study's page and plots replace the earlier ones together,
only once every part has run; a part that fails (its command exits non-zero) leaves them as they were (exit
status 3). The commands' own outputs (campaign stores, recordings) go to ``--work`` (default ``runs/studies``),
started afresh for each study unless ``--resume`` is given.

Keys of a study file: ``title`` (required), ``about`` (what it measures), ``guide`` (where the guide uses it),
``size`` (how it was sized against the figures it replaces), ``parts`` (required, a list). Keys of a part: ``name``
(required; a word, unique in the study), ``about``, ``summary`` (campaign: the trial-table columns of its summary
table), and exactly one of ``campaign``, ``run``, ``tune`` (a mapping of that command's options: ``filter``,
``seeds``, ``config``, ... as on its command line, without the dashes; ``run`` also takes a list of seeds) or
``benchmark`` (``script``: a file under ``benchmarks/``; ``args``: its arguments, where ``{NAME}`` is the output
folder of the study's part NAME). Paths are relative to the checkout's root.

The package's rooms: ``reading`` (the study file and its checks), ``running`` (the parts, run in turn, and the
page and plots written together), ``document`` (the page and its tables and plots), ``stamping`` (the page's
stamp) and ``command`` (``python -m quadsim.study``).
"""

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)
from quadsim.study.command import build_parser, main, parse_args
from quadsim.study.document import PartResult, campaign_lines, page, plot_runs, run_table
from quadsim.study.reading import (BENCHMARK_KEYS, CLOSED_LOOP_SUMMARY, COMMANDS, KINDS, NAME, OPEN_LOOP_SUMMARY,
                                   PART_KEYS, PATH_OPTIONS, RESULTS_DIR, ROOT, STUDY_DIR, TOP_KEYS, WORK_DIR, Part,
                                   Study, StudyError, read_study)
from quadsim.study.running import PROG, PartFailed, run_part, run_study
from quadsim.study.stamping import LIBRARIES, commit_stamp, cpu_model, stamp, versions

__all__ = ["BENCHMARK_KEYS", "CLOSED_LOOP_SUMMARY", "COMMANDS", "KINDS", "LIBRARIES", "NAME", "OPEN_LOOP_SUMMARY",
           "PART_KEYS", "PATH_OPTIONS", "PROG", "Part", "PartFailed", "PartResult", "RESULTS_DIR", "ROOT",
           "STUDY_DIR", "Study", "StudyError", "TOP_KEYS", "WORK_DIR", "build_parser", "campaign_lines",
           "commit_stamp", "cpu_model", "main", "page", "parse_args", "plot_runs", "read_study", "run_part",
           "run_study", "run_table", "stamp", "versions"]
