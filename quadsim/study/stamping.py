"""The stamp of a results page: the commit, the date, the CPU, the Python and library versions, the command."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path

from quadsim.study.reading import ROOT

#: The libraries whose versions a page is stamped with.
LIBRARIES = ("numpy", "scipy", "mujoco", "numba", "filterpy", "pymoo", "pandas", "dask", "matplotlib", "rerun-sdk")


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

