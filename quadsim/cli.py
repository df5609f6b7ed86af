"""What the commands share: one-line errors (exit status 2), signals (130, 143), output checks, outputs written
together, the filter-list option, a progress bar.

Exit statuses of every command: 0 done, 2 bad input (one line naming it, before any work; an output that would
replace one of the command's inputs too), 3 the work itself failed (run: unstable or non-finite physics, its files
still written; tune: a tuning truth that failed, or no candidate with a finite cost, nothing written; campaign:
trials lost for good), 4 an output could not be written (a full disk, say: one line naming the file and the
reason; every earlier output is kept), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM; also while the command
is still importing).
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path


def _command_path() -> Path | None:
    """The file of the ``python -m quadsim.X`` this process runs, ``quadsim/X.py`` or, for a command that is a
    package, ``quadsim/X/__main__.py``; None when ``argv[0]`` names none. While ``python -m`` imports a package,
    before its ``__main__`` runs, ``argv[0]`` is still ``-m`` and the module is read from ``sys.orig_argv``."""
    argv0 = sys.argv[0] if sys.argv else ""
    if argv0 == "-m":
        argv = getattr(sys, "orig_argv", [])
        module = argv[argv.index("-m") + 1] if "-m" in argv[:-1] else ""
        return Path(*module.split("."), "__main__.py") if module else None
    return Path(argv0) if argv0 else None


def _command_name(path: Path) -> str:
    return path.parent.name if path.name == "__main__.py" else path.stem


def _quiet_interrupts(kind, value, traceback, _default=sys.excepthook):
    """An interrupt that escapes a command before its ``handled_signals`` (during its imports, say) is one line
    too; Python still exits by the signal (status 130 in a shell)."""
    if issubclass(kind, KeyboardInterrupt):
        path = _command_path()
        command = _command_name(path) if path else "python"
        print(f"\npython -m quadsim.{command}: interrupted", file=sys.stderr)
        return
    _default(kind, value, traceback)


if sys.excepthook is sys.__excepthook__:
    sys.excepthook = _quiet_interrupts


def _terminated_while_loading(signum, frame):
    """SIGTERM before a command's ``handled_signals``: nothing is written yet, so one line and 143 at once."""
    path = _command_path()
    command = _command_name(path) if path else "python"
    try:
        sys.stderr.write(f"\npython -m quadsim.{command}: terminated\n")
        sys.stderr.flush()
    finally:
        os._exit(128 + signal.SIGTERM)


# Python's default for SIGTERM is to die silently. Only a command (``python -m quadsim.X``, whose argv[0] is then
# quadsim/X.py, or quadsim/X/__main__.py for a package) gets this handler; a program that imports the package keeps
# its own.
_COMMAND = _command_path()
_IS_COMMAND = _COMMAND is not None and (
    _COMMAND.parent.parent if _COMMAND.name == "__main__.py" else _COMMAND.parent).name == "quadsim"
if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL and _IS_COMMAND:
    try:
        signal.signal(signal.SIGTERM, _terminated_while_loading)
    except ValueError:  # imported outside the main thread: signals are not ours to handle there
        pass


# A command imports mujoco, scipy, numba, rerun and pandas at once, and the cyclic collector would scan that growing
# heap again and again while none of it is garbage: a command collects only once its imports are done
# (``imports_done``, when its main starts handling signals). Only the command's own process does so (its __main__
# is the command's module); a worker it starts, and a program that imports the package, keep their collector.
_MAIN_SPEC = getattr(sys.modules.get("__main__"), "__spec__", None)
_COLLECTS_AFTER_IMPORTS = _MAIN_SPEC is not None and _MAIN_SPEC.name.startswith("quadsim.")
if _COLLECTS_AFTER_IMPORTS:
    gc.disable()


def imports_done() -> None:
    """The end of a command's imports: the collector runs again, with the objects the imports made (modules,
    classes, tables, which live as long as the process) kept out of its scans (``gc.freeze``)."""
    global _COLLECTS_AFTER_IMPORTS
    if _COLLECTS_AFTER_IMPORTS:
        _COLLECTS_AFTER_IMPORTS = False
        gc.freeze()
        gc.enable()


# the hook is installed before the slower imports: an interrupt while they load is one line too
from tqdm import tqdm  # noqa: E402

from quadsim import interrupts  # noqa: E402
from quadsim.config import BOUNDS, ConfigError  # noqa: E402

EXIT_USAGE = 2
EXIT_FAILED_RUN = 3
EXIT_WRITE_FAILED = 4
EXIT_INTERRUPTED = 128 + signal.SIGINT  # 130
EXIT_TERMINATED = 128 + signal.SIGTERM  # 143
#: Where the shipped scenarios and presets live: no command ever writes there.
PACKAGE_CONFIGS = (Path(__file__).resolve().parents[1] / "configs")


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a bad option in one line (exit status 2), without the usage block."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


#: The largest seed any command takes: numpy's SeedSequence takes any non-negative integer, but a seed is stored
#: in the campaign's table as a signed 64-bit integer (Parquet's), so one seed means one thing everywhere.
MAX_SEED = 2**63 - 1


def seed_option(value: str) -> int:
    """argparse type of ``--seed``: an integer 0 .. MAX_SEED, else one line naming the bound."""
    try:
        seed = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {value!r}") from None
    if not 0 <= seed <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be an integer from 0 to 2^63-1 = {MAX_SEED}, got {value}")
    return seed


def duration_option(value: str) -> float:
    """argparse type of ``--duration``: seconds within the bound of ``timing.duration_s`` (:data:`BOUNDS`), the
    same cap a scenario file has; whole control steps are checked once the scenario is known
    (``TimingConfig.check_duration``)."""
    try:
        seconds = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {value!r}") from None
    bound = BOUNDS["timing.duration_s"]
    if not bound.holds(seconds):
        raise argparse.ArgumentTypeError(f"{value} {bound.describe()}, as timing.duration_s")
    return seconds


def path_option(value: str) -> Path:
    """argparse type of every file or folder option: a path, but not an empty one (``Path("")`` is the current
    folder, which the option did not mean)."""
    if not value.strip():
        raise argparse.ArgumentTypeError(f"an empty path {value!r}: give a file or folder name")
    return Path(value)


def fail(prog: str, message: str) -> "NoReturn":  # noqa: F821
    print(f"{prog}: error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_USAGE)


@contextmanager
def written_atomically(path: Path, *, suffix: str = ""):
    """Yield a hidden partial file beside ``path`` to write; on success it replaces ``path`` in one step, on
    failure it is removed, so a reader never sees half a file and an earlier ``path`` survives a failed write.
    ``suffix`` keeps an extension that a writer needs to see (``.png`` for matplotlib)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial{suffix}")
    try:
        yield partial
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    os.replace(partial, path)


def write_text_atomically(path: Path, text: str) -> None:
    with written_atomically(path) as partial:
        partial.write_text(text)


def check_writable(prog: str, path: Path) -> None:
    """Fail now, before any work, if ``path`` could not be written later (a missing or read-only folder)."""
    # as long a name as the longest partial file a writer makes beside ``path`` (``.NAME.partial.png``)
    probe = path.with_name(f".{path.name}.partial-probe")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        fail(prog, f"cannot write {path}: {err.strerror or err}")


def _same_file(a: Path, b: Path) -> bool:
    """One file under two names: the same path once resolved (symbolic links), or a hard link to it."""
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist yet: then they are not one file
        return False


def check_outputs(prog: str, outputs: dict[str, tuple[Path | None, str]],
                  inputs: dict[str, Path | Sequence[Path] | None] | None = None, *,
                  contents: dict[str, Sequence[str]] | None = None) -> None:
    """Refuse, before any work, outputs that would destroy something: ``outputs[option] = (path, suffix)``,
    ``inputs[option] = path`` (or a list of paths) every file the command reads (its --config, --params,
    --tuning, ...), ``contents[option]`` the names a directory output writes inside itself.

    Each path must end in its suffix (``""`` for a directory), must not be an existing directory (for a file) or
    file (for a directory), must not lie inside the package's shipped ``configs/``, must not be one of the
    command's inputs (the same path, a symbolic or a hard link to it), nor may a directory output write one of its
    ``contents`` onto an input; no two options may name the same path. Overwriting an earlier output of the same
    kind is allowed (it is replaced in one step).
    """
    read_by: list[tuple[str, Path]] = []
    for source, paths in (inputs or {}).items():
        for read in ([] if paths is None else [paths] if isinstance(paths, (str, Path)) else paths):
            read_by.append((source, Path(read)))
    seen: dict[Path, str] = {}
    for option, (path, suffix) in outputs.items():
        if path is None:
            continue
        try:  # a name the system cannot even look up (too long, say) is refused here, not mid-run
            is_dir, exists = path.is_dir(), path.exists()
            resolved = path.resolve()
        except OSError as err:
            fail(prog, f"{option} {path}: {err.strerror or err}")
        if suffix and path.suffix != suffix:
            fail(prog, f"{option} must end in {suffix}, got {path}")
        if suffix and is_dir:
            fail(prog, f"{option} {path} is a directory; give a file name ending in {suffix}")
        if not suffix and exists and not is_dir:
            fail(prog, f"{option} {path} is a file; give a directory")
        if resolved == PACKAGE_CONFIGS or PACKAGE_CONFIGS in resolved.parents:
            fail(prog, f"{option} {path} is inside the shipped configs/ folder; write outputs elsewhere "
                       "(e.g. runs/)")
        for source, read in read_by:
            if _same_file(path, read):
                names = (f"and {source} both name {read}" if path == read
                         else f"{path} and {source} {read} are one file")
                fail(prog, f"{option} {names}: the output would replace the input; write it elsewhere")
            for name in (contents or {}).get(option, ()):
                if _same_file(path / name, read):
                    fail(prog, f"{option} {path} writes {path / name}, which is {source} {read}: the output would "
                               "replace the input; move the input or write elsewhere")
        if resolved in seen:
            fail(prog, f"{option} and {seen[resolved]} both name {path}; give each output its own file")
        seen[resolved] = option
    for option, (path, suffix) in outputs.items():  # only once every output is known to destroy nothing
        if path is not None:
            check_writable(prog, path / ".probe-dir" if not suffix else path)


class OutputGroup:
    """The outputs of one command, replaced together: each is written to a hidden partial file beside its
    target (``partial``), and ``commit`` moves them all into place at the end; until then every earlier output
    is as it was. Use it through ``written_together``."""

    def __init__(self):
        self._partials: dict[Path, Path] = {}  # target -> partial, in the order given

    def partial(self, path: Path, *, suffix: str = "") -> Path:
        """The hidden partial file to write ``path``'s content to; ``suffix`` keeps an extension that a writer
        needs to see (``.png`` for matplotlib)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f".{path.name}.partial{suffix}")
        self._partials[path] = partial
        return partial

    def write_text(self, path: Path, text: str) -> None:
        self.partial(path).write_text(text)

    def target_of(self, filename) -> Path | None:
        """The output a failed write's file name belongs to (its partial or itself); the last one begun if the
        error names no file."""
        for target, partial in self._partials.items():
            if filename is not None and Path(filename).name in (partial.name, target.name):
                return target
        return next(reversed(self._partials), None) if self._partials else None

    def discard(self) -> None:
        for partial in self._partials.values():
            partial.unlink(missing_ok=True)

    def commit(self) -> None:
        """Every partial into place, with Ctrl-C and SIGTERM held back meanwhile so that a signal cannot land
        between two of them (it is acted on right after)."""
        signals = {signal.SIGINT, signal.SIGTERM}
        blocked = hasattr(signal, "pthread_sigmask")
        if blocked:
            signal.pthread_sigmask(signal.SIG_BLOCK, signals)
        try:
            for target, partial in self._partials.items():
                os.replace(partial, target)
        finally:
            if blocked:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, signals)


@contextmanager
def written_together(prog: str):
    """Yield an ``OutputGroup``; when the block ends normally, its outputs replace the earlier ones together.
    Anything raised in the block (an interrupt included) removes the partial files and keeps every earlier
    output; an ``OSError`` (a full disk, a quota, a folder gone) is one line naming the file and the reason and
    exit status 4 (``EXIT_WRITE_FAILED``)."""
    group = OutputGroup()
    try:
        yield group
        group.commit()
    except OSError as err:
        group.discard()
        target = group.target_of(getattr(err, "filename", None))
        print(f"{prog}: error: cannot write {target if target is not None else err.filename}: "
              f"{err.strerror or err}; earlier outputs were kept", file=sys.stderr)
        raise SystemExit(EXIT_WRITE_FAILED) from None
    except BaseException:
        group.discard()
        raise


def filter_list_option(value: str) -> str | tuple[str, ...]:
    """argparse type of a ``--filter`` that takes several: ``all``, ``none``, or a comma-separated list of
    registered names or ``module:attribute`` (one name is a list of one), each validated by the filter registry,
    none twice. ``filters_chosen`` turns it into names."""
    import argparse

    from quadsim.filters import filter_option  # here: the registry's imports are slow, and this module loads first

    if value in ("all", "none"):
        return value
    names = tuple(name.strip() for name in value.split(","))
    if any(not name for name in names):
        raise argparse.ArgumentTypeError(f"an empty name in the list {value!r}")
    for name in names:
        if name in ("all", "none"):
            raise argparse.ArgumentTypeError(f"{name} stands alone, not in a list: got {value!r}")
        filter_option(name)
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise argparse.ArgumentTypeError(f"{', '.join(repeated)} given twice in {value!r}")
    return names


def filters_chosen(choice: str | tuple[str, ...], config=None) -> tuple[str, ...]:
    """The filter names of a ``filter_list_option`` value: ``all`` is every estimator the scenario ``config``
    can run (``quadsim.filters.estimator_names``), ``none`` is none."""
    from quadsim.filters import estimator_names

    if choice == "all":
        return estimator_names(config)
    if choice == "none":
        return ()
    return (choice,) if isinstance(choice, str) else tuple(choice)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread like KeyboardInterrupt, so that every ``finally`` and every
    ``written_atomically`` cleans up before the process exits."""


def _raise_terminated(signum, frame):
    interrupts.note(signum)
    raise Terminated()


@contextmanager
def handled_signals(prog: str):
    """Ctrl-C and SIGTERM as one line and exit status 130 / 143 (no traceback); partial files are removed by
    the writers' own cleanup on the way out, earlier outputs are left as they were.

    Both signals are noted (``quadsim.interrupts``), so that a ``KeyboardInterrupt`` a plug-in raises itself, with
    no Ctrl-C behind it, is that plug-in's failure (a filter status) rather than the user's. A SIGINT that the
    process was started ignoring (a background job) stays ignored."""
    imports_done()  # each command's main starts here, after its imports
    interrupts.reset()
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    previous_int = signal.getsignal(signal.SIGINT)
    if previous_int is signal.default_int_handler:
        signal.signal(signal.SIGINT, interrupts.on_sigint)
    try:
        yield
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted; nothing half-written was kept", file=sys.stderr)
        raise SystemExit(EXIT_INTERRUPTED) from None
    except Terminated:
        print(f"\n{prog}: terminated; nothing half-written was kept", file=sys.stderr)
        raise SystemExit(EXIT_TERMINATED) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
        if previous_int is signal.default_int_handler:
            signal.signal(signal.SIGINT, previous_int)
        interrupts.reset()


@contextmanager
def reported_errors(prog: str):
    """Turn configuration errors into one line on stderr and exit status 2 (no traceback)."""
    try:
        yield
    except ConfigError as err:
        fail(prog, str(err))


def progress_bar(total: int, description: str, *, enabled: bool, unit: str = "step"):
    """A tqdm bar on stderr; disabled bars cost nothing."""
    return tqdm(total=total, desc=description, unit=unit, disable=not enabled, leave=False, dynamic_ncols=True,
                mininterval=0.5, file=sys.stderr)
