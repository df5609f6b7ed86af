"""The campaign's loop: the plan's missing trials submitted to a client a window at a time, each stored as it
arrives."""

from __future__ import annotations

import itertools
import sys
import time
import uuid
from dataclasses import dataclass

from quadsim.campaign.cluster import _cluster_threads, _WorkerLosses
from quadsim.campaign.common import _one_line
from quadsim.campaign.store import TrialStore
from quadsim.campaign.trial import run_spec
from quadsim.cli import progress_bar


@dataclass(frozen=True)
class CampaignOutcome:
    n_total: int
    n_done_before: int
    n_run: int
    failures: dict[str, str]  # trial id -> one-line error
    lost_workers: tuple[str, ...] = ()  # addresses of the workers that died during the run
    retried: tuple[str, ...] = ()  # trial ids that were running on them and were run again


def run_campaign(specs, store: TrialStore, client, *, progress: bool = False,
                 min_in_flight: int = 64) -> CampaignOutcome:
    """Run the trials of ``specs`` (a plan, or any re-iterable of TrialSpec) not yet in ``store`` on ``client``;
    store each as it finishes.

    Trials are submitted as the plan is walked, keeping about four per worker thread (at least
    ``min_in_flight``) queued on the cluster: memory stays bounded whatever the campaign's size, and an
    interrupted campaign has little to cancel. A worker that dies is reported; the scheduler runs its trial
    again, and a trial that kills several workers ends as a failure (``failures``), retried on the next run."""
    from distributed import as_completed

    done = store.finished()
    n_total = len(specs) if hasattr(specs, "__len__") else sum(1 for _ in specs)
    n_done = sum(1 for s in specs if s.trial_id in done) if done else 0
    failures: dict[str, str] = {}
    n_run = 0
    todo = (s for s in specs if s.trial_id not in done)
    # Keys name the trials (readable on a dashboard) plus a token: a key reused from an earlier, cancelled
    # submission to the same scheduler could be mistaken for it.
    token = uuid.uuid4().hex[:8]
    trial_of_key: dict[str, str] = {}
    in_flight = set()
    queue = as_completed()

    def submit(n: int) -> None:
        for spec in itertools.islice(todo, n):
            future = client.submit(run_spec, spec, key=f"{spec.trial_id}-{token}", pure=False)
            trial_of_key[future.key] = spec.trial_id
            in_flight.add(future)
            queue.add(future)

    window, checked = max(min_in_flight, 4 * _cluster_threads(client)), time.monotonic()
    with progress_bar(n_total - n_done, "campaign", enabled=progress, unit="trial") as bar, \
            _WorkerLosses(client, trial_of_key, write=lambda line: bar.write(line, file=sys.stderr)) as losses:
        try:
            submit(window)
            for future in queue:
                in_flight.discard(future)
                trial = trial_of_key.pop(future.key)
                if future.status == "finished":
                    store.save(future.result())
                    n_run += 1
                else:
                    failures[trial] = _one_line(future.exception())
                bar.update(1)
                future.release()
                if time.monotonic() - checked > 10:  # workers may join (an adaptive cluster) or leave
                    window, checked = max(min_in_flight, 4 * _cluster_threads(client)), time.monotonic()
                submit(window - len(in_flight))
        finally:
            client.cancel(list(in_flight))
    return CampaignOutcome(n_total=n_total, n_done_before=n_done, n_run=n_run, failures=failures,
                           lost_workers=tuple(losses.workers), retried=tuple(losses.retried))
