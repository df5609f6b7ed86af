"""What the commands share: one-line errors with exit status 2, and a progress bar."""

from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager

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
