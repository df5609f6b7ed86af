"""Trials in a worker: the trials of one scenario and duration run at once (``run_batch``: a seed's filters one
``run_trial``, several seeds of an open-loop scenario one ``run_trials``; one trial alone is ``run_spec``), each
trial's row of flat metric columns, and the digest of the code that computed it."""

from __future__ import annotations

import functools
import hashlib
import os
import socket
import time
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from quadsim.campaign.common import _one_line
from quadsim.campaign.specs import TrialSpec
from quadsim.config import MODEL_PATH, ConfigError
from quadsim.experiment.metrics import metrics_dict  # the one schema of a trial's results
from quadsim.experiment.trial import filter_result, run_trial, run_trials
from quadsim.experiment.vehicles import gust_digest
from quadsim.filters import refusal, resolve

#: Columns whose values depend on the machine's load, not on the trial's inputs.
TIMING_COLUMNS = ("step_time_us_median", "step_time_us_p95", "wall_time_s", "worker")


def flatten_metrics(metrics: dict, name: str) -> dict:
    """The metrics of one filter (as ``metrics_dict`` gives them) as flat columns, with the trial's statuses.

    ``status`` is the truth status (complete, unstable, crashed, nonfinite, aborted), ``crash_time_s`` the time of a crash
    (None otherwise), ``filter_status`` ok, lost or collapsed and ``status_detail`` why; metrics written before
    these existed read as a complete trial with filter status ok."""
    f = metrics["filters"][name]
    row = {f"rmse_{state}": v for state, v in f["rmse"].items()}
    row |= {"rmse_position": f["rmse_position"], "nees_mean": f["nees_mean"],
            "nees_lo_95": f["nees_bounds_95"][0], "nees_hi_95": f["nees_bounds_95"][1],
            "nis_mean": f["nis_mean"], "nis_lo_95": f["nis_bounds_95"][0], "nis_hi_95": f["nis_bounds_95"][1],
            "cost_j1": f["cost_j1"], "cost_j2": f["cost_j2"],
            "step_time_us_median": f["step_time_us"]["median"], "step_time_us_p95": f["step_time_us"]["p95"],
            "measurement_rmse_p_n": metrics["measurement_rmse"]["p_n"],
            "measurement_rmse_h": metrics["measurement_rmse"]["h"],
            "degenerate_updates": f["degenerate_updates"], "underflow_updates": f["underflow_updates"]}
    row |= {f"nis_mean_{sensor}": v["mean"] for sensor, v in f.get("nis_by_sensor", {}).items()}
    # a filter with gust states: its wind RMSE per axis, and the true gusts' RMS (None for the others)
    wind, gust = f.get("wind_rmse") or {}, metrics.get("gust_rms") or {}
    row |= {f"wind_rmse_{axis}": wind.get(axis) for axis in ("u_g", "w_g")}
    row |= {f"gust_rms_{axis}": gust.get(axis) for axis in ("u_g", "w_g")}
    status = metrics.get("status", "complete")
    row |= {"status": _LEGACY_STATUS.get(status, status), "crash_time_s": metrics.get("crash_time_s"),
            "filter_status": f.get("status", "ok"), "status_detail": f.get("status_detail")}
    row["closed_loop"] = "flight" in f
    if "flight" in f:  # closed loop: how the filter's own vehicle flew (the flight envelope of the report)
        flight = f["flight"]
        tracking = flight.get("tracking_rmse") or {}
        crashed = flight["status"] == "crashed"
        row |= {"tracking_rmse_position": flight.get("tracking_rmse_position"),
                "tracking_rmse_p_n": tracking.get("p_n"), "tracking_rmse_h": tracking.get("h"),
                "tracking_p95": flight.get("tracking_p95"), "tracking_max": flight.get("tracking_max"),
                # time aloft: until the (interpolated) touchdown, else the whole flight
                "flight_time_s": flight["crash_time_s"] if crashed else flight["simulated_s"],
                **{key: flight.get(key) for key in ("saturation_fraction", "pitch_min_rad", "pitch_max_rad",
                                                    "effort_thrust_rms_n", "effort_torque_rms_nm")}}
    return row


#: Truth status names of older metrics, read as today's.
_LEGACY_STATUS = {"non-finite state": "nonfinite"}


#: Modules that never change a trial's numbers: editing them does not mark trials as computed by other code.
_NOT_IN_TRIALS = {"quadsim/report/", "quadsim/experiment/statistics.py", "quadsim/tune/", "quadsim/study/",
                  "quadsim/experiment/record.py", "quadsim/experiment/views.py",
                  "estimators/batched.py"}


def digest_of_code(root: Path, model_path: Path, *, packages=("quadsim", "estimators"),
                   excluded=frozenset(_NOT_IN_TRIALS)) -> str:
    """Hash of every ``.py`` file of ``packages`` under ``root`` (subpackages included) but ``excluded``
    (paths relative to ``root``; one ending in ``/`` a whole folder), and of the model file."""
    def kept(path: Path) -> bool:
        name = path.relative_to(root).as_posix()
        return not any(name == e or e.endswith("/") and name.startswith(e) for e in excluded)

    files = sorted(p for package in packages for p in (root / package).rglob("*.py") if kept(p))
    digest = hashlib.sha256()
    for path in [*files, model_path]:
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:12]


@functools.cache
def code_digest() -> str:
    """Hash of the code a trial runs (``quadsim``, ``estimators`` and their subpackages, the MJCF), read once
    per process.

    Not part of the trial id, so that a campaign survives edits elsewhere; the report warns when the trials of a
    campaign were computed by more than one version."""
    return digest_of_code(MODEL_PATH.parents[1], MODEL_PATH)


@functools.cache
def plugin_digest(filter_name: str) -> str | None:
    """Hash of the source file of a ``module:attribute`` filter (None for the package's own filters, which
    ``code_digest`` covers), so that editing a plug-in between resumed runs is seen as a change of code."""
    if ":" not in filter_name:
        return None
    import importlib.util

    spec = importlib.util.find_spec(filter_name.partition(":")[0])
    origin = Path(spec.origin) if spec is not None and spec.origin else None
    return hashlib.sha256(origin.read_bytes()).hexdigest()[:12] if origin and origin.is_file() else None


def batch_key(spec: TrialSpec) -> tuple:
    """What the trials of one batch share: the scenario, the seed and the duration (one ``run_trial``)."""
    return spec.config_path, spec.config_hash, spec.seed, float(spec.duration_s)


def batches(specs: Iterable[TrialSpec]) -> list[list[TrialSpec]]:
    """``specs`` as batches of one ``batch_key`` and distinct filters, in the order of their first trial (a filter
    named twice for one key goes into a second batch: ``run_trial`` takes each filter once)."""
    out: dict[tuple, list[TrialSpec]] = {}
    for spec in specs:
        key = batch_key(spec)
        n = 0
        while any(s.filter == spec.filter for s in out.get((key, n), ())):
            n += 1
        out.setdefault((key, n), []).append(spec)
    return list(out.values())


def groups(specs: Iterable[TrialSpec]) -> list[list[TrialSpec]]:
    """``specs`` as groups of one scenario and duration, each of batches (``batches``) of distinct seeds: the trials
    one ``run_trials`` runs (a second batch of a seed goes into a second group)."""
    out: dict[tuple, list[list[TrialSpec]]] = {}
    for batch in batches(specs):
        key = batch_key(batch[0])[:2] + batch_key(batch[0])[3:]
        n = 0
        while any(b[0].seed == batch[0].seed for b in out.get((key, n), ())):
            n += 1
        out.setdefault((key, n), []).append(batch)
    return [[spec for batch in group for spec in batch] for group in out.values()]


def run_batch(specs: Sequence[TrialSpec]) -> list[dict]:
    """Run trials (in a worker) and return their rows, one per spec, in order: the trials of one scenario and
    duration (``groups``) at once, each row what ``run_spec`` gives that trial alone (but its timing columns).

    The trials of one seed are one ``run_trial`` of all its filters: open loop one truth, each filter replayed over
    it; closed loop each filter's vehicle flies beside the others. The trials of several seeds are one
    ``run_trials``: each filter that has a population over seeds (``FilterEntry.seed_population``: ekf, ukf,
    ekf_wind, ukf_wind and the strapdown filters) runs as one population over the seeds (open loop replaying each
    seed's truth, flown once; closed loop flying one vehicle per seed), the others seed by seed (closed loop: their
    vehicles side by side, one per seed); their numbers are
    the single filters' bit for bit, so a trial's row does not depend on the seeds it ran beside. A run that raises (a filter whose build fails at
    this seed, say) runs its seeds one by one, and a seed that raises each of its trials alone, so that the one
    trial's "error" row does not become its neighbours'.

    ``wall_time_s`` of a row of a group of ``n`` rows: the filter's own stepping (the sum of its steps' times, as
    ``step_time_us`` measures them; a population's step shared evenly among its members) plus an ``n``-th of the rest
    of the group's wall time (the truths, the controllers, the scoring, the fixed costs); the rows of a group sum to
    its wall time, and a trial run alone has its whole wall time."""
    rows: dict[int, dict] = {}
    run = []
    for spec in specs:  # a filter that refuses its scenario (``quadsim.filters.refusal``): its line is the row's error
        t0 = time.perf_counter()
        why = refusal(spec.filter, resolve(spec.filter), spec.config)
        if why is None:
            run.append(spec)
        else:
            error = _error(ConfigError("--filter", spec.filter, why))
            rows[id(spec)] = _row(spec, error, time.perf_counter() - t0)
    for group in groups(run):
        for spec, row in zip(group, _run_group(group)):
            rows[id(spec)] = row
    return [rows[id(spec)] for spec in specs]


def run_spec(spec: TrialSpec) -> dict:
    """Run one trial (in a worker) and return its row: configuration, metrics, data digest, wall time (a batch of
    one: ``run_batch``).

    An exception out of the trial (a filter whose build fails at this seed, say; a filter breaking down is "lost" inside
    the trial, not an exception) is the trial's outcome: the row has status "error", the message in ``error`` and
    no metrics, and it is stored like any other, because the same inputs would fail the same way again. The row's
    ``code_digest`` covers the package and, for a ``module:attribute`` filter, that module's file. Failures
    outside the trial (a lost worker) are not rows: the scheduler
    runs the trial again, or the next run of the campaign does.
    """
    return run_batch([spec])[0]


def _error(err: Exception) -> dict:
    return {"status": "error", "error": _one_line(err), "truth_digest": None, "crash_time_s": None,
            "filter_status": None, "status_detail": None}


def _run_group(group: list[TrialSpec]) -> list[dict]:
    """The rows of one group (``groups``): one ``run_trials`` of its seeds, a seed alone by ``_run_batch``; if it
    raises, each seed alone."""
    by_seed = batches(group)
    if len(by_seed) == 1:
        return _run_batch(group)
    t0 = time.perf_counter()
    first = group[0]
    try:
        results = run_trials(first.config, {b[0].seed: {spec.filter: spec.params for spec in b} for b in by_seed},
                             duration_s=first.duration_s)
    except Exception:
        # Which seed raised is not known: each alone; the failed attempt's time is theirs, shared evenly.
        share = (time.perf_counter() - t0) / len(group)
        rows = {id(spec): row | {"wall_time_s": row["wall_time_s"] + share}
                for b in by_seed for spec, row in zip(b, _run_batch(b))}
        return [rows[id(spec)] for spec in group]
    return _rows(group, {spec.seed: results[spec.seed] for spec in group}, t0)


def _run_batch(batch: list[TrialSpec]) -> list[dict]:
    """The rows of one batch (``batches``): one ``run_trial``, or each trial alone if it raises."""
    t0 = time.perf_counter()
    first = batch[0]
    try:
        result = run_trial(first.config, seed=first.seed, duration_s=first.duration_s,
                           filters={spec.filter: spec.params for spec in batch})
    except Exception as err:
        if len(batch) == 1:
            return [_row(first, _error(err), time.perf_counter() - t0)]
        # Which filter raised is not known: each alone, as it would be run alone; the failed attempt's time is
        # theirs, shared evenly.
        share = (time.perf_counter() - t0) / len(batch)
        return [row | {"wall_time_s": row["wall_time_s"] + share} for spec in batch for row in _run_batch([spec])]
    return _rows(batch, {first.seed: result}, t0)


def _rows(specs: list[TrialSpec], results: dict, t0: float) -> list[dict]:
    """Each trial's row from its seed's ``TrialResult``; the wall time since ``t0`` shared as ``run_batch`` says."""
    outcomes, digests = [], {}
    for spec in specs:
        result = results[spec.seed]
        # What every filter at this seed must share, open or closed loop: the gusts its vehicle flies in (the
        # sensor noise comes from the seed's streams too), the whole record: a vehicle that crashes early has flown
        # only part of it; one digest per seed
        if spec.seed not in digests:
            if spec.config.wind.streamed:  # drawn as the flight went: digested chunk by chunk
                n = spec.config.timing.n_control_steps(spec.duration_s)
                digests[spec.seed] = gust_digest(spec.config, spec.seed, n)
            else:
                data = b"" if result.gusts is None else result.gusts.tobytes()
                digests[spec.seed] = hashlib.sha256(data).hexdigest()[:16]
        digest = digests[spec.seed]
        try:  # a filter whose scoring raises is that trial's error, as it would be alone
            outcomes.append(flatten_metrics(metrics_dict(filter_result(result, spec.filter), spec.duration_s),
                                            spec.filter) | {"error": None, "truth_digest": digest})
        except Exception as err:
            outcomes.append(_error(err))
    own = [float(np.nansum(results[spec.seed].filters[spec.filter].step_time_s)) for spec in specs]
    shared = (time.perf_counter() - t0 - sum(own)) / len(specs)
    return [_row(spec, outcome, mine + shared) for spec, outcome, mine in zip(specs, outcomes, own)]


def _row(spec: TrialSpec, outcome: dict, wall_s: float) -> dict:
    plugin = plugin_digest(spec.filter)
    digest = code_digest() if plugin is None else f"{code_digest()}+{plugin}"
    return spec.describe() | outcome | {"code_digest": digest, "wall_time_s": wall_s,
                                        "worker": f"{socket.gethostname()}:{os.getpid()}"}
