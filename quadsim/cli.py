"""What the commands share: one-line errors (exit status 2), signals (130, 143), output checks, a progress bar.

Exit statuses of every command: 0 done, 2 bad input (one line naming it, before any work), 3 the work itself failed
(run: unstable or non-finite physics, its files still written; tune: a tuning truth that failed, nothing written;
campaign: trials lost for good), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from contextlib import contextmanager
from pathlib import Path


def _quiet_interrupts(kind, value, traceback, _default=sys.excepthook):
    """An interrupt that escapes a command before its ``handled_signals`` (during its imports, say) is one line
    too; Python still exits by the signal (status 130 in a shell)."""
    if issubclass(kind, KeyboardInterrupt):
        command = Path(sys.argv[0]).stem if sys.argv and sys.argv[0] else "python"
        print(f"\npython -m quadsim.{command}: interrupted", file=sys.stderr)
        return
    _default(kind, value, traceback)


if sys.excepthook is sys.__excepthook__:
    sys.excepthook = _quiet_interrupts


# the hook is installed before the slower imports: an interrupt while they load is one line too
from tqdm import tqdm  # noqa: E402

from quadsim.config import BOUNDS, ConfigError  # noqa: E402

EXIT_USAGE = 2
EXIT_FAILED_RUN = 3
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
    probe = path.with_name(f".{path.name}.probe")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        fail(prog, f"cannot write {path}: {err.strerror or err}")


def check_outputs(prog: str, outputs: dict[str, tuple[Path | None, str]]) -> None:
    """Refuse, before any work, outputs that would destroy something: ``outputs[option] = (path, suffix)``.

    Each path must end in its suffix (``""`` for a directory), must not be an existing directory (for a file) or
    file (for a directory), must not lie inside the package's shipped ``configs/``, and no two options may name
    the same path. Overwriting an earlier output of the same kind is allowed (it is replaced in one step).
    """
    seen: dict[Path, str] = {}
    for option, (path, suffix) in outputs.items():
        if path is None:
            continue
        if suffix and path.suffix != suffix:
            fail(prog, f"{option} must end in {suffix}, got {path}")
        if suffix and path.is_dir():
            fail(prog, f"{option} {path} is a directory; give a file name ending in {suffix}")
        if not suffix and path.exists() and not path.is_dir():
            fail(prog, f"{option} {path} is a file; give a directory")
        resolved = path.resolve()
        if resolved == PACKAGE_CONFIGS or PACKAGE_CONFIGS in resolved.parents:
            fail(prog, f"{option} {path} is inside the shipped configs/ folder; write outputs elsewhere "
                       "(e.g. runs/)")
        if resolved in seen:
            fail(prog, f"{option} and {seen[resolved]} both name {path}; give each output its own file")
        seen[resolved] = option
        check_writable(prog, path / ".probe-dir" if not suffix else path)



class Terminated(BaseException):
    """SIGTERM, raised in the main thread like KeyboardInterrupt, so that every ``finally`` and every
    ``written_atomically`` cleans up before the process exits."""


def _raise_terminated(signum, frame):
    raise Terminated()


@contextmanager
def handled_signals(prog: str):
    """Ctrl-C and SIGTERM as one line and exit status 130 / 143 (no traceback); partial files are removed by
    the writers' own cleanup on the way out, earlier outputs are left as they were."""
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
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
