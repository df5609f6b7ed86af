"""The store: ``DIR/trials/<trial id>.json``, one file per finished trial written atomically, the lock that keeps
one campaign at a time in ``DIR``, and the table rebuilt from the files (resuming is reading what is there)."""

from __future__ import annotations

import json
import os
import socket
from contextlib import contextmanager
from pathlib import Path

from quadsim.campaign.common import _one_line
from quadsim.cli import fail, written_atomically
from quadsim.experiment.metrics import finite_or_none


class TrialStore:
    """``DIR/trials/<trial id>.json`` per finished trial; ``DIR/trials.parquet`` assembled from them."""

    #: what the store writes in ``DIR`` (besides the trial files in ``trials/``)
    WRITES = ("trials", "trials.parquet", ".lock")

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.trials_dir = self.directory / "trials"

    def path(self, trial_id: str) -> Path:
        return self.trials_dir / f"{trial_id}.json"

    @contextmanager
    def locked(self, prog: str):
        """Hold ``DIR/.lock`` (an exclusive ``flock``) while a campaign writes the store; a second campaign into
        the same ``DIR`` is refused in one line. Two at once would run the same missing trials twice and each
        rebuild the table and the report from its own plan, the last silently replacing the other's. The lock
        goes with the process that holds it, however that process ends."""
        import fcntl

        self.directory.mkdir(parents=True, exist_ok=True)
        lock_path = self.directory / ".lock"
        with open(lock_path, "a+") as f:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                f.seek(0)
                holder = f.read().strip() or "another process"
                fail(prog, f"--out {self.directory} is in use by another campaign ({holder}); wait for it to "
                           "finish or give another --out")
            f.seek(0)
            f.truncate()
            f.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
            f.flush()
            try:
                yield
            finally:
                f.seek(0)
                f.truncate()
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)

    def finished(self) -> set[str]:
        """Ids of the trials stored so far (a crash mid-write leaves only a hidden ``.partial``, ignored)."""
        if not self.trials_dir.is_dir():
            return set()
        return {p.stem for p in self.trials_dir.glob("*.json")}

    def save(self, row: dict) -> Path:
        """Write one trial durably: temporary file, fsync, atomic rename."""
        self.trials_dir.mkdir(parents=True, exist_ok=True)
        path = self.path(row["trial_id"])
        with written_atomically(path) as partial, open(partial, "w") as f:
            f.write(json.dumps(finite_or_none(row), indent=1, allow_nan=False) + "\n")
            f.flush()
            os.fsync(f.fileno())
        return path

    def load(self, trial_id: str) -> dict:
        """The stored row of ``trial_id``; ValueError naming the file when it is not one."""
        path = self.path(trial_id)
        try:
            row = json.loads(path.read_text())
        except ValueError as err:
            raise ValueError(f"{path.name} is not a stored trial ({_one_line(err)})") from None
        if not isinstance(row, dict):
            raise ValueError(f"{path.name} is not a stored trial (not a JSON object)")
        return row

    def table(self, specs):
        """One row per finished trial among ``specs`` (any iterable of TrialSpec), in campaign order (a DataFrame)."""
        import pandas as pd

        done = self.finished()
        rows = [self.load(s.trial_id) for s in specs if s.trial_id in done]
        frame = pd.DataFrame(rows)
        for column in ("status", "filter_status", "status_detail", "crash_time_s", "error"):
            if len(frame) and column not in frame:  # stores written before these columns existed
                frame[column] = None
        for column in ("n_particles", "degenerate_updates", "underflow_updates"):
            if column in frame:
                frame[column] = frame[column].astype("Int64")
        return frame

    def write_table(self, specs, frame=None) -> Path:
        """Write ``DIR/trials.parquet`` from ``frame``, or from the store when ``frame`` is None."""
        frame = self.table(specs) if frame is None else frame
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / "trials.parquet"
        with written_atomically(path) as partial:
            frame.to_parquet(partial, index=False)
        return path


def count_finished(specs, store: TrialStore) -> int:
    """How many trials of ``specs`` are in ``store`` (one pass over the plan)."""
    done = store.finished()
    return sum(1 for s in specs if s.trial_id in done) if done else 0
