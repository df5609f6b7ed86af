"""What the commands share: one-line errors with exit status 2, and a progress bar."""

from __future__ import annotations

import argparse
import os
import sys
from contextlib import contextmanager
from pathlib import Path

from tqdm import tqdm

from quadsim.config import ConfigError

EXIT_USAGE = 2


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a bad option in one line (exit status 2), without the usage block."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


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
