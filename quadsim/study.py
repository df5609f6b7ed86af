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
"""

from __future__ import annotations

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)

import contextlib
import datetime
import importlib
import importlib.metadata
import io
import json
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from quadsim.cli import (EXIT_FAILED_RUN, ArgumentParser, fail, handled_signals, path_option,
                         written_together)
from quadsim.config import CONFIG_DIR, ConfigError

PROG = "python -m quadsim.study"
ROOT = CONFIG_DIR.parent
STUDY_DIR = ROOT / "studies"
RESULTS_DIR = ROOT / "docs" / "results"
WORK_DIR = Path("runs/studies")
#: The libraries whose versions a page is stamped with.
LIBRARIES = ("numpy", "scipy", "mujoco", "numba", "filterpy", "pymoo", "pandas", "dask", "matplotlib", "rerun-sdk")

TOP_KEYS = {"title", "about", "guide", "size", "parts"}
PART_KEYS = {"name", "about", "summary"}
#: The options each command takes from a study file (its own options, less the outputs, which the runner names):
#: option -> "list" (several values), "flag" (true/false) or "value".
COMMANDS = {
    "campaign": {"filter": "comma", "seeds": "value", "seed": "value", "config": "list", "params": "list",
                 "duration": "value", "workers": "value", "sensors": "value"},
    "run": {"filter": "comma", "seed": "value", "config": "value", "params": "value", "duration": "value",
            "controller": "value", "reference": "value", "sensors": "value"},
    "tune": {"filter": "value", "cost": "value", "config": "value", "tuning": "value", "generations": "value",
             "population": "value", "duration": "value", "seeds": "value", "seed": "value", "particles": "value",
             "sensors": "value"},
}
BENCHMARK_KEYS = {"script", "args"}
PATH_OPTIONS = {"config", "params", "tuning"}
KINDS = (*COMMANDS, "benchmark")
NAME = re.compile(r"[a-z][a-z0-9_]*")
#: Summary columns of a campaign part when the study gives none: open loop and closed loop.
OPEN_LOOP_SUMMARY = ("rmse_position", "nees_mean", "step_time_us_median")
CLOSED_LOOP_SUMMARY = ("tracking_rmse_position", "rmse_position", "nees_mean")


class StudyError(ConfigError):
    """A study file that cannot be run: one line naming the file, the key and the value."""


@dataclass
class Part:
    name: str
    kind: str
    options: dict
    about: str = ""
    summary: tuple[str, ...] = ()
    seeds: tuple[int, ...] = ()  # run: the seeds it is run at, one run each


@dataclass
class Study:
    path: Path
    name: str
    title: str
    text: str
    about: str = ""
    guide: str = ""
    size: str = ""
    parts: list[Part] = field(default_factory=list)


# --- reading a study file -----------------------------------------------------------------------------------------


def _rel(path: Path) -> str:
    """A path as the page shows it: relative to the checkout's root when it is inside it."""
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def _text(value, key: str, source: str) -> str:
    if not isinstance(value, str):
        raise StudyError(key, value, "must be text", source)
    return value.strip()


def _root_path(value: str) -> Path:
    path = Path(value)
    return path if path.is_absolute() else ROOT / path


def _option_value(kind: str, option: str, value, key: str, source: str) -> list[str] | None:
    """One command option as argv words (None: a flag that is off); a path must name an existing file."""
    shape = COMMANDS[kind][option]
    if shape == "comma" and isinstance(value, list):
        if not value or not all(isinstance(v, str) for v in value):
            raise StudyError(key, value, "must be a name or a non-empty list of names", source)
        value = ",".join(value)
    values = value if shape == "list" and isinstance(value, list) else [value]
    if shape == "list" and not values:
        raise StudyError(key, value, "must not be an empty list", source)
    words = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (str, int, float)):
            raise StudyError(key, value, "must be a number or text" + (" (or a list of them)" * (shape == "list")),
                             source)
        word = str(v)
        if option in PATH_OPTIONS:
            prefix, path_text = "", word
            head, sep, tail = word.partition("=")
            if option == "params" and sep and re.fullmatch(r"[A-Za-z0-9_.:]+", head):  # FILTER=PATH
                prefix, path_text = f"{head}=", tail
            if not path_text.strip() or not _root_path(path_text).is_file():
                raise StudyError(key, v, f"no such file (paths are relative to the checkout, {ROOT})", source)
            word = prefix + str(_root_path(path_text))
        words.append(word)
    return words


def _check_with_command(kind: str, argv: list[str], options: dict, key: str, source: str) -> None:
    """Let the command's own parser judge the options (names, ranges, choices), before anything runs; its one-line
    refusal becomes the study's, naming the file and the part."""
    module = importlib.import_module(f"quadsim.{kind}")
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            module.parse_args(argv)
    except SystemExit as stop:
        if stop.code not in (0, None):
            message = err.getvalue().strip().splitlines()
            reason = message[-1] if message else f"refused (exit status {stop.code})"
            reason = re.sub(r"^python -m quadsim\.\w+: error: ", "", reason).removesuffix(" (see --help)")
            named = re.match(r"argument --([\w-]+)[^:]*: (.*)", reason)
            if named and named.group(1) in options:  # one option: name its key and its value
                option = named.group(1)
                raise StudyError(f"{key}.{option}", options[option],
                                 f"python -m quadsim.{kind} refuses it: {named.group(2)}", source) from None
            raise StudyError(key, _display(argv), f"python -m quadsim.{kind} refuses it: {reason}", source) from None


def _display(words: list[str]) -> str:
    """argv as the page shows it: paths inside the checkout relative to its root."""
    return " ".join(shlex.quote(w.replace(str(ROOT) + os.sep, "")) for w in words)


def read_study(path: Path) -> Study:
    """Read and check a study file; StudyError (one line) on anything wrong with it."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyError(None, None, "no such study file", source) from None
    except (OSError, UnicodeDecodeError) as err:
        raise StudyError(None, None, f"cannot be read: {getattr(err, 'strerror', None) or err}", source) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        raise StudyError(None, None, f"is not valid YAML: {getattr(err, 'problem', None) or err}", source,
                         mark.line + 1 if mark else None) from None
    if not isinstance(data, dict):
        raise StudyError(None, data, "must be a mapping with title and parts", source)
    name = Path(path).stem
    if not NAME.fullmatch(name):
        raise StudyError(None, name, "a study's file name must be a lower-case word (it names its results page)",
                         source)
    for key in data:
        if key not in TOP_KEYS:
            raise StudyError(str(key), data[key], f"unknown key (known: {', '.join(sorted(TOP_KEYS))})", source)
    for key in ("title", "parts"):
        if key not in data:
            raise StudyError(key, None, "is required", source)
    study = Study(path=Path(path), name=name, title=_text(data["title"], "title", source), text=text,
                  **{k: _text(data[k], k, source) for k in ("about", "guide", "size") if k in data})
    parts = data["parts"]
    if not isinstance(parts, list) or not parts:
        raise StudyError("parts", parts, "must be a non-empty list of parts", source)
    for i, raw in enumerate(parts):
        study.parts.append(_read_part(raw, f"parts[{i}]", source, [p.name for p in study.parts]))
    return study


def _read_part(raw, where: str, source: str, earlier: list[str]) -> Part:
    if not isinstance(raw, dict):
        raise StudyError(where, raw, "must be a mapping with name and one of " + ", ".join(KINDS), source)
    kinds = [k for k in raw if k in KINDS]
    for key in raw:
        if key not in PART_KEYS and key not in KINDS:
            raise StudyError(f"{where}.{key}", raw[key],
                             f"unknown key (known: {', '.join(sorted(PART_KEYS | set(KINDS)))})", source)
    if len(kinds) != 1:
        raise StudyError(where, sorted(raw), f"needs exactly one of {', '.join(KINDS)}", source)
    name = raw.get("name")
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise StudyError(f"{where}.name", name, "is required: a lower-case word", source)
    if name in earlier:
        raise StudyError(f"{where}.name", name, "is the name of an earlier part", source)
    kind = kinds[0]
    options = raw[kind]
    if not isinstance(options, dict):
        raise StudyError(f"{where}.{kind}", options, "must be a mapping of options", source)
    summary = raw.get("summary", ())
    if kind != "campaign" and "summary" in raw:
        raise StudyError(f"{where}.summary", summary, "is for campaign parts only", source)
    if not isinstance(summary, (list, tuple)) or not all(isinstance(c, str) for c in summary):
        raise StudyError(f"{where}.summary", summary, "must be a list of trial-table columns", source)
    part = Part(name=name, kind=kind, options={}, about=_text(raw.get("about", ""), f"{where}.about", source),
                summary=tuple(summary))
    if kind == "benchmark":
        _read_benchmark(part, options, f"{where}.benchmark", source, earlier)
        return part
    known = COMMANDS[kind]
    argv: list[str] = []
    for option, value in options.items():
        key = f"{where}.{kind}.{option}"
        if option not in known:
            raise StudyError(key, value, f"unknown option of {kind} (known: {', '.join(sorted(known))})", source)
        if kind == "run" and option == "seed":
            seeds = value if isinstance(value, list) else [value]
            if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
                raise StudyError(key, value, "must be a seed or a list of seeds (integers, 0 or more)", source)
            part.seeds = tuple(seeds)
            continue
        words = _option_value(kind, option, value, key, source)
        part.options[option] = words
        argv += [f"--{option}", *words]
    if kind == "run" and not part.seeds:
        part.seeds = (0,)
    _check_with_command(kind, argv + (["--seed", str(part.seeds[0])] if kind == "run" else []), options,
                        f"{where}.{kind}", source)
    if kind == "campaign":
        _check_summary(part, f"{where}.summary", source)
    return part


def _check_summary(part: Part, key: str, source: str) -> None:
    from quadsim.campaign import flatten_metrics  # noqa: F401  (the columns are the trial table's)

    allowed = {"rmse_p_n", "rmse_h", "rmse_u", "rmse_w", "rmse_theta", "rmse_q", "rmse_position", "nees_mean",
               "nis_mean", "cost_j1", "cost_j2", "step_time_us_median", "step_time_us_p95", "crash_time_s",
               "tracking_rmse_position", "tracking_rmse_p_n", "tracking_rmse_h", "tracking_p95", "tracking_max",
               "wind_rmse_u_g", "wind_rmse_w_g",
               "wall_time_s"}
    for column in part.summary:
        if column not in allowed:
            raise StudyError(key, column, f"not a summary column (known: {', '.join(sorted(allowed))})", source)


def _read_benchmark(part: Part, options: dict, key: str, source: str, earlier: list[str]) -> None:
    for option in options:
        if option not in BENCHMARK_KEYS:
            raise StudyError(f"{key}.{option}", options[option],
                             f"unknown key (known: {', '.join(sorted(BENCHMARK_KEYS))})", source)
    script = options.get("script")
    if not isinstance(script, str) or not script.strip():
        raise StudyError(f"{key}.script", script, "is required: a script under benchmarks/", source)
    path = _root_path(script)
    if not path.is_file() or path.suffix != ".py":
        raise StudyError(f"{key}.script", script, f"no such Python script (relative to the checkout, {ROOT})",
                         source)
    args = options.get("args", [])
    if not isinstance(args, list) or not all(isinstance(a, (str, int, float)) and not isinstance(a, bool)
                                             for a in args):
        raise StudyError(f"{key}.args", args, "must be a list of arguments", source)
    for arg in map(str, args):
        for ref in re.findall(r"\{([^}]*)\}", arg):
            if ref not in earlier:
                raise StudyError(f"{key}.args", arg, f"{{{ref}}} names no earlier part of this study", source)
    part.options = {"script": path, "args": [str(a) for a in args]}


# --- the stamp ----------------------------------------------------------------------------------------------------


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def commit_stamp() -> str:
    """The checkout's commit, ``+dirty`` when anything but the results pages differs from it."""
    head = _git("rev-parse", "HEAD")
    if head is None:
        return "unknown (not a git checkout)"
    changes = _git("status", "--porcelain", "--", ".", ":(exclude)docs/results")
    return head + ("+dirty" if changes else "")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def versions() -> str:
    found = []
    for name in LIBRARIES:
        try:
            found.append(f"{name} {importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            pass
    return ", ".join(found)


def stamp(command: str) -> dict[str, str]:
    return {"commit": commit_stamp(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "CPU": f"{cpu_model()} ({os.cpu_count()} logical cores, shared)",
            "Python": f"{platform.python_version()} ({platform.system()} {platform.machine()})",
            "libraries": versions(),
            "command": command}


# --- running the parts --------------------------------------------------------------------------------------------


def _say(message: str) -> None:
    print(f"{PROG}: {message}", file=sys.stderr, flush=True)


def _in_process(kind: str, argv: list[str]) -> tuple[int, str]:
    """Run ``python -m quadsim.<kind> argv`` through its ``main()``: its exit status and what it printed on stdout
    (its progress bar and warnings stay on stderr)."""
    module = importlib.import_module(f"quadsim.{kind}")
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            code = module.main(argv)
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    return code or 0, out.getvalue()


class PartFailed(Exception):
    def __init__(self, part: Part, code: int, command: str):
        super().__init__(f"part {part.name} failed: `{command}` exited with status {code}")
        self.code = code


@dataclass
class PartResult:
    part: Part
    commands: list[str]
    seconds: float
    lines: list[str]
    plots: dict[str, Path] = field(default_factory=dict)  # page file name -> file to copy


def run_part(study: Study, part: Part, work: Path, outputs: dict[str, Path], progress: bool) -> PartResult:
    out_dir = work / part.name
    outputs[part.name] = out_dir
    start = time.perf_counter()
    quiet = [] if progress else ["--no-progress"]
    if part.kind == "campaign":
        argv = [w for option, words in part.options.items() for w in (f"--{option}", *words)]
        argv += ["--out", str(out_dir), *quiet]
        command = f"python -m quadsim.campaign {_display(argv[:len(argv) - len(quiet)])}"
        _run_checked(part, "campaign", argv, command)
        lines, plots = campaign_lines(part, out_dir)
        commands = [command]
    elif part.kind == "run":
        commands, lines, plots = _run_seeds(part, out_dir, quiet)
    elif part.kind == "tune":
        argv = [w for option, words in part.options.items() for w in (f"--{option}", *words)]
        argv += ["--out", str(out_dir / "tuned.yaml"), *quiet]
        command = f"python -m quadsim.tune {_display(argv[:len(argv) - len(quiet)])}"
        printed = _run_checked(part, "tune", argv, command)
        tuned = (out_dir / "tuned.yaml").read_text()
        lines = ["What the command printed:", "", "```", printed.rstrip(), "```", "", "The tuned parameters:", "",
                 "```yaml", tuned.rstrip(), "```", ""]
        plots = {}
        trace = out_dir / "tuned.trace.png"  # the params file's name with .trace.png for .yaml
        if trace.is_file():
            plots[f"{part.name}_trace.png"] = trace
            lines += [f"![{part.name}: best and mean cost per generation]({study.name}/{part.name}_trace.png)", ""]
        commands = [command]
    else:
        commands, lines = _run_benchmark(part, out_dir, outputs)
        plots = {}
    return PartResult(part, commands, time.perf_counter() - start, lines, plots)


def _run_checked(part: Part, kind: str, argv: list[str], command: str) -> str:
    _say(f"  {command}")
    code, printed = _in_process(kind, argv)
    if code in (130, 143):
        raise SystemExit(code)
    if code != 0:
        raise PartFailed(part, code, command)
    return printed


def _run_seeds(part: Part, out_dir: Path, quiet: list[str]):
    base = [w for option, words in part.options.items() for w in (f"--{option}", *words)]
    commands, printed, metrics = [], [], []
    for seed in part.seeds:
        json_path = out_dir / f"seed{seed}.json"
        argv = base + ["--seed", str(seed), "--out", str(out_dir / f"seed{seed}.rrd"), "--metrics", str(json_path)]
        command = f"python -m quadsim.run {_display(argv)}"
        printed.append(_run_checked(part, "run", argv + quiet, command).rstrip())
        commands.append(command)
        metrics.append(json.loads(json_path.read_text()))
    lines = run_table(metrics)
    plot = plot_runs(metrics, out_dir / "runs.png")
    study_name = out_dir.parent.name
    lines += [f"![{part.name}: position RMSE per seed and filter]({study_name}/{part.name}_runs.png)", ""]
    lines += ["What the command printed:", "", "```", "\n\n".join(printed), "```", ""]
    return commands, lines, {f"{part.name}_runs.png": plot}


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


def _run_benchmark(part: Part, out_dir: Path, outputs: dict[str, Path]):
    args = [re.sub(r"\{([^}]*)\}", lambda m: str(outputs[m.group(1)]), a) for a in part.options["args"]]
    script = part.options["script"]
    command = f"python {_rel(script)} {_display(args)}".rstrip()
    _say(f"  {command}")
    out_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    process = subprocess.Popen([sys.executable, str(script), *args], stdout=subprocess.PIPE, text=True, env=env)
    lines = []
    try:
        for line in process.stdout:  # shown as it comes: the benchmark's own progress
            lines.append(line.rstrip("\n"))
            print(f"    {line}", end="", file=sys.stderr, flush=True)
        code = process.wait()
    except BaseException:
        process.kill()
        process.wait()
        raise
    if code != 0:
        raise PartFailed(part, code, command)
    (out_dir / "stdout.txt").write_text("\n".join(lines) + "\n")
    return [command], ["What the script printed:", "", "```", "\n".join(lines).rstrip(), "```", ""]


# --- the page -----------------------------------------------------------------------------------------------------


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


def run_study(study: Study, *, results_dir: Path, work_root: Path, command: str, resume: bool,
              progress: bool, index: str) -> float:
    work = work_root / study.name
    if not resume and work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    stamp_ = stamp(command)
    _say(f"{index} {study.name}: {study.title} ({len(study.parts)} part{'s' * (len(study.parts) > 1)})")
    start = time.perf_counter()
    outputs: dict[str, Path] = {}
    results = []
    for i, part in enumerate(study.parts, 1):
        _say(f"{index} {study.name}: part {i}/{len(study.parts)} {part.name} ({part.kind})")
        results.append(run_part(study, part, work, outputs, progress))
        _say(f"{index} {study.name}: part {part.name} done in {results[-1].seconds:.0f} s")
    seconds = time.perf_counter() - start
    plot_dir = results_dir / study.name
    with written_together(PROG) as group:
        group.write_text(results_dir / f"{study.name}.md", page(study, stamp_, results, seconds))
        for result in results:
            for name, source in result.plots.items():
                shutil.copyfile(source, group.partial(plot_dir / name, suffix=".png"))
    kept = {name for r in results for name in r.plots}
    for old in plot_dir.glob("*.png") if plot_dir.is_dir() else ():  # plots of an earlier version of the study
        if old.name not in kept:
            old.unlink()
    _say(f"{index} {study.name}: wrote {results_dir / (study.name + '.md')} ({seconds:.0f} s)")
    return seconds


# --- the command --------------------------------------------------------------------------------------------------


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


if __name__ == "__main__":
    sys.exit(main())
