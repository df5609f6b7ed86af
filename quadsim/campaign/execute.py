"""The campaign's loop: the plan's missing trials submitted to a client as tasks (the missing filters of several
seeds of a scenario at once), a window of tasks at a time, each trial stored as its task's rows arrive."""

from __future__ import annotations

import itertools
import math
import sys
import time
import uuid
from dataclasses import dataclass

from quadsim.campaign.cluster import _cluster_threads, _WorkerLosses
from quadsim.campaign.common import _one_line
from quadsim.campaign.store import TrialStore
from quadsim.campaign.trial import batch_key, run_batch
from quadsim.cli import progress_bar

#: The most seeds of one scenario in one task. A task of several seeds of an open-loop scenario replays each
#: Kalman filter (ekf, ukf, the wind and strapdown filters) as one population over them, whose cost per seed falls
#: steeply with the population's size up to about ten and slowly beyond (benchmarks/bench_members.py), while what
#: runs seed by seed (the truth, the particle filters) does not change: beyond ten a campaign saves little more,
#: and fewer, longer tasks balance worse over the workers.
SEEDS_PER_TASK = 10


def task_sizes(n_keys: int, n_scenarios: int, threads: int, most_seeds: int = SEEDS_PER_TASK) -> list[int]:
    """Keys (scenario and seed) of each task, in order, for ``n_keys`` to run: at most ``most_seeds`` seeds of each
    of the ``n_scenarios`` scenarios (a seed-major plan interleaves them) and at least two tasks per worker thread,
    their count a multiple of the threads and their sizes within one of each other, so that the workers finish
    together; the last round of tasks (one per thread) split in two, so that what one worker still flies when the
    others are done (tasks take longer or shorter as their vehicles fly or crash) is at most half a task."""
    if n_keys <= 0:
        return [1]
    threads = max(threads, 1)
    largest = max(1, min(most_seeds * max(n_scenarios, 1), math.ceil(n_keys / (2 * threads))))
    count = min(n_keys, threads * math.ceil(math.ceil(n_keys / largest) / threads))
    sizes = [n_keys // count + (i < n_keys % count) for i in range(count)]
    if count <= 2 * threads:  # already no more than two rounds of tasks
        return sizes
    last = sizes[-threads:]
    return sizes[:-threads] + [size - size // 2 for size in last] + [size // 2 for size in last]


@dataclass(frozen=True)
class CampaignOutcome:
    n_total: int
    n_done_before: int
    n_run: int
    failures: dict[str, str]  # trial id -> one-line error
    lost_workers: tuple[str, ...] = ()  # addresses of the workers that died during the run
    retried: tuple[str, ...] = ()  # trial ids that were running on them and were run again


def tasks(specs, *, keys_per_task=1, unbatched=frozenset()):
    """The trials of ``specs`` as the campaign's tasks: each the trials of ``keys_per_task`` consecutive batches
    (``batch_key``: a scenario, seed and duration; a plan is seed-major, so one batch is all of a seed's missing
    filters), run by ``run_batch``; ``keys_per_task`` a number, or the numbers of the tasks in turn (the last one for
    the rest: ``task_sizes``). The trials of a scenario whose path is in ``unbatched`` are one per task."""
    sizes = iter([keys_per_task] if isinstance(keys_per_task, int) else keys_per_task)
    size = next(sizes)
    task, keys, names = [], [], set()
    for spec in specs:
        key = batch_key(spec)
        alone = spec.config_path in unbatched
        if not keys or key != keys[-1] or spec.filter in names or alone:  # a new batch
            if task and (len(keys) >= size or alone or task[-1].config_path in unbatched):
                yield task
                task, keys = [], []
                size = next(sizes, size)
            keys.append(key)
            names = set()
        task.append(spec)
        names.add(spec.filter)
    if task:
        yield task


def run_campaign(specs, store: TrialStore, client, *, progress: bool = False, min_in_flight: int = 64,
                 keys_per_task=None, most_seeds_per_task: int = SEEDS_PER_TASK,
                 unbatched=frozenset()) -> CampaignOutcome:
    """Run the trials of ``specs`` (a plan, or any re-iterable of TrialSpec) not yet in ``store`` on ``client``;
    store each as it finishes.

    The missing trials go as tasks (``tasks``): each the missing filters of ``keys_per_task`` scenarios and seeds
    (default ``task_sizes``: at most ``most_seeds_per_task`` seeds of each scenario), run together by
    ``run_batch`` (open loop one truth per seed and each Kalman filter as one population over the task's seeds, closed
    loop the filters' vehicles side by side), each of its rows stored as the task returns. Tasks are submitted as
    the plan is walked, keeping about four per worker thread (at least ``min_in_flight``) queued on the cluster:
    memory stays bounded whatever the campaign's size, and an interrupted campaign has little to cancel. A
    worker that dies is reported; the scheduler runs its task again, and a task that kills several workers
    ends as failures of its trials (``failures``), retried on the next run."""
    from distributed import as_completed

    done = store.finished()
    n_total = len(specs) if hasattr(specs, "__len__") else sum(1 for _ in specs)
    n_done = sum(1 for s in specs if s.trial_id in done) if done else 0
    failures: dict[str, str] = {}
    n_run = 0
    if keys_per_task is None:
        keys = {(s.config_path, s.seed) for s in specs if s.trial_id not in done and s.config_path not in unbatched}
        keys_per_task = task_sizes(len(keys), len({path for path, _ in keys}), _cluster_threads(client),
                                   most_seeds_per_task)
    todo = tasks((s for s in specs if s.trial_id not in done), keys_per_task=keys_per_task, unbatched=unbatched)
    # Keys name the trials (readable on a dashboard: the first trial and how many more) plus a token: a key
    # reused from an earlier, cancelled submission to the same scheduler could be mistaken for it.
    token = uuid.uuid4().hex[:8]
    trials_of_key: dict[str, list[str]] = {}
    in_flight = set()
    queue = as_completed()

    def submit(n: int) -> None:
        for task in itertools.islice(todo, n):
            more = f"+{len(task) - 1}" if len(task) > 1 else ""
            future = client.submit(run_batch, task, key=f"{task[0].trial_id}{more}-{token}", pure=False)
            trials_of_key[future.key] = [spec.trial_id for spec in task]
            in_flight.add(future)
            queue.add(future)

    window, checked = max(min_in_flight, 4 * _cluster_threads(client)), time.monotonic()
    with progress_bar(n_total - n_done, "campaign", enabled=progress, unit="trial") as bar, \
            _WorkerLosses(client, trials_of_key, write=lambda line: bar.write(line, file=sys.stderr)) as losses:
        try:
            submit(window)
            for future in queue:
                in_flight.discard(future)
                trials = trials_of_key.pop(future.key)
                if future.status == "finished":
                    for row in future.result():
                        store.save(row)
                        n_run += 1
                else:
                    message = _one_line(future.exception())
                    failures |= {trial: message for trial in trials}
                bar.update(len(trials))
                future.release()
                if time.monotonic() - checked > 10:  # workers may join (an adaptive cluster) or leave
                    window, checked = max(min_in_flight, 4 * _cluster_threads(client)), time.monotonic()
                submit(window - len(in_flight))
        finally:
            client.cancel(list(in_flight))
    return CampaignOutcome(n_total=n_total, n_done_before=n_done, n_run=n_run, failures=failures,
                           lost_workers=tuple(losses.workers), retried=tuple(losses.retried))
