"""``python -m quadsim.run``: one trial (MuJoCo truth, measurements, filters), a table and a Rerun recording.

Examples::

    python -m quadsim.run --filter ukf
    python -m quadsim.run --filter all --duration 60 --metrics runs/metrics.json
    python -m quadsim.run --filter ekf --params configs/filters/paper_ekf_j1.yaml
    python -m quadsim.run --filter none --config configs/paper_hover.yaml --duration 5000 --out runs/hover.rrd
    python -m quadsim.run --filter oracle --config configs/hold_mil_severe.yaml --controller lqr
"""

from __future__ import annotations

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)
import json
import sys
from pathlib import Path

import numpy as np

from estimators.model import STATE_NAMES
from quadsim.experiment import record, views
from quadsim.world.sensors import warn_silent_sensors
from quadsim.world.truth import mix
from quadsim.cli import (EXIT_FAILED_RUN, ArgumentParser, check_outputs, duration_option, fail, filter_list_option,
                         filters_chosen, handled_signals, path_option, progress_bar, reported_errors, seed_option,
                         written_together)
from quadsim.config import CONFIG_DIR, SENSOR_PRESETS, with_sensor_preset
from quadsim.loading import load_filter_params, load_scenario
from quadsim.control.references import REFERENCES
from quadsim.registry import CONTROLLERS, FILTERS
from quadsim.experiment.metrics import FilterStatus, metrics_dict, nees_per_step, normalised_squared
from quadsim.experiment.memory import check_memory
from quadsim.experiment.records import TrialResult
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_params_for, estimator_names, refusal, refuse, resolve, sensors_of
from quadsim.control.build import build_controller

PROG = "python -m quadsim.run"
DEFAULT_CONFIG = CONFIG_DIR / "hurricane_cat5.yaml"


def parse_args(argv: list[str] | None):
    p = ArgumentParser(prog=PROG, description="Simulate the MuJoCo quadrotor in turbulence, estimate its position "
                       "with the paper's filters, print a table and write a Rerun recording (open it with "
                       "`rerun FILE.rrd`).")
    p.add_argument("--filter", default="ukf", type=filter_list_option, metavar="NAME[,NAME...]",
                   help=f"estimators: one or a comma-separated list of {', '.join(FILTERS.names())} or "
                        "module:attribute (a filter class of your own, see README 'Your own filter'), all on the same "
                        "truth and measurements (with a closed-loop controller each flies its own vehicle); all "
                        "(every registered estimator the scenario can run, the oracle aside); none (truth only). "
                        "Default: ukf")
    p.add_argument("--config", type=path_option, default=DEFAULT_CONFIG,
                   help=f"scenario YAML (default: {DEFAULT_CONFIG.relative_to(CONFIG_DIR.parent)}, the paper's case)")
    p.add_argument("--params", type=path_option, default=None,
                   help="filter parameters YAML (e.g. configs/filters/paper_ukf_j1.yaml), for every filter given "
                        "(default: none; each filter's own defaults, R = the true measurement covariance, Q sized to "
                        "the scenario's wind)")
    p.add_argument("--duration", type=duration_option, default=None, metavar="SECONDS",
                   help="simulated time (default: the config's timing.duration_s)")
    p.add_argument("--seed", type=seed_option, default=0, help="seed of every random stream (default: 0)")
    p.add_argument("--out", type=path_option, default=Path("runs/run.rrd"),
                   help="recording to write (default: runs/run.rrd)")
    p.add_argument("--metrics", type=path_option, default=None, metavar="PATH.json",
                   help="also write the metrics as strict JSON (fields: docs/reference.md; default: none); it "
                        "and the recording replace earlier files together, at the end")
    p.add_argument("--controller", default=None, choices=CONTROLLERS.names(), metavar="NAME",
                   help=f"what flies the vehicle: {', '.join(CONTROLLERS.names())} (default: the scenario's "
                        "control.controller, else open_loop, the paper's hover F = m g, tau = 0); a closed-loop "
                        "controller flies each filter's own vehicle on its estimate (--filter oracle: on the truth)")
    p.add_argument("--reference", default=None, choices=tuple(REFERENCES), metavar="KIND",
                   help=f"what a closed-loop controller tracks: {', '.join(REFERENCES)} (default: the scenario's "
                        "control.reference, else hold the initial position)")
    p.add_argument("--sensors", default=None, choices=tuple(SENSOR_PRESETS), metavar="PRESET",
                   help=f"the sensors the vehicle carries, a preset: {', '.join(SENSOR_PRESETS)} (default: the "
                        "scenario's sensors: section, else paper, the position fix every control step)")
    p.add_argument("--no-progress", action="store_true",
                   help="do not show the progress bar on stderr (default: shown for runs long enough to need it)")
    args = p.parse_args(argv)
    if args.params is not None and args.filter == "none":
        p.error("--params needs a filter (--filter NAME or all)")
    return args


def filter_names(choice, config=None) -> tuple[str, ...]:
    """The filters of ``--filter``: "all" is every estimator the scenario ``config`` can run."""
    return filters_chosen(choice, config)


def write_recording(path: Path, result: TrialResult) -> Path:
    truth, t = result.truth, result.truth.time_s
    v = result.config.vehicle

    rec = record.Recording(path, recording_id=f"{result.config.name}-seed{result.seed}")
    try:
        record.write_truth(rec, t, truth.state)
        has_wind = result.config.wind.model != "none"
        if has_wind:
            record.write_wind(rec, t, truth.gust, truth.wind_force, truth.state)
        if result.filters:
            record.write_measurements(rec, t[1:], result.measurement)
        fields = {s.name: record.sensor_fields(s.name, s.size, getattr(s, "fields", ()))
                  for s in sensors_of(result.config)}
        record.write_sensors(rec, result.sensors, fields)
        for name, f in result.filters.items():
            own = result.truth_of(name).state[1:]  # closed loop: the vehicle this filter flew
            with np.errstate(all="ignore"):  # a lost filter's NaN are its record, not a warning
                nees = nees_per_step(f.x - own, f.P, f.estimated)
                nis = normalised_squared(f.y, f.S)
            record.write_estimate(rec, name, t[1:len(own) + 1], f.x, f.P, own, nees, nis, extra=f.extra_states,
                                  nees_dof=len(f.estimated))
        flown = [f for f in result.vehicles if f.flown_by is not None]  # each a filter flew on its own estimate
        for flight in flown:
            own = flight.truth
            # the rotor thrusts MuJoCo flew: the mixing, then each rotor clipped to its range
            rotors = np.clip(np.array([mix(F, tau, v.arm_length_m) for F, tau in own.command]).reshape(-1, 2),
                             0.0, v.max_rotor_thrust_n)
            fixes = flight.sensors.get("position")
            record.write_flight(rec, flight.flown_by, own.time_s, own.state, own.command, rotors,
                                flight.reference_path, None if fixes is None else (fixes.time_s, fixes.z))
        flights = tuple(f.flown_by for f in flown)
        # the paper's position fix is the estimation tab's measurement; any other sensor has a tab of its own
        shown = fields if set(fields) != {"position"} else None
        return rec.close(views.blueprint(filters=result.filters, wind=has_wind, duration_s=float(t[-1]),
                                          flights=flights, sensors=shown))
    except BaseException:
        rec.abandon()
        raise


def flight_table(result: TrialResult) -> str:
    """Closed loop: how each filter's own vehicle flew (tracking against the reference, saturation, pitch)."""
    flown = [flight for flight in result.vehicles if flight.flown_by is not None]
    width = max([6, *(len(flight.flown_by) for flight in flown)])
    rows = [f"{'flew on':{width}s} {'track p_n':>9s} {'track h':>8s} {'p95':>7s} {'max':>7s} {'sat.':>6s} "
            f"{'pitch range':>14s} flight"]
    for flight in flown:
        name, f, truth = flight.flown_by, flight.score, flight.truth
        track = f.get("tracking_rmse", {"p_n": float("nan"), "h": float("nan")})
        sat = f["saturation_fraction"]
        rows.append(f"{name:{width}s} {track['p_n']:9.4f} {track['h']:8.4f} {f.get('tracking_p95', float('nan')):7.3f} "
                    f"{f.get('tracking_max', float('nan')):7.3f} {'-' if sat is None else f'{100 * sat:5.1f}%':>6s} "
                    f"{f['pitch_min_rad']:+6.2f}..{f['pitch_max_rad']:+6.2f} {truth.status.value}")
    return "\n".join(rows)


def table(result: TrialResult) -> str:
    m = result.measurement_rmse
    width = max([6, *map(len, result.scores)])
    rows = [f"{'filter':{width}s} {'RMSE p_n':>9s} {'RMSE h':>8s} {'NEES':>9s} {'95% band':>13s} {'NIS':>7s} "
            f"{'95% band':>11s} {'J1':>10s} {'J2':>9s} {'us/step':>8s} status",
            f"{'meas.':{width}s} {m[0]:9.4f} {m[1]:8.4f}"]
    for name, s in result.scores.items():
        rows.append(f"{name:{width}s} {s.rmse[0]:9.4f} {s.rmse[1]:8.4f} {s.nees_mean:9.3g} "
                    f"{s.nees_bounds[0]:6.2f}-{s.nees_bounds[1]:<6.2f} {s.nis_mean:7.3g} "
                    f"{s.nis_bounds[0]:5.2f}-{s.nis_bounds[1]:<5.2f} {s.cost_j1:10.4g} {s.cost_j2:9.4g} "
                    f"{s.step_time_us_median:8.1f} {result.statuses[name][0].value}")
        record = result.filters[name]
        if record.n_degenerate_updates or record.n_underflow_updates:
            rows.append(f"       {name}: {record.n_degenerate_updates} updates in which no particle explained the "
                        f"measurement (prior kept), {record.n_underflow_updates} with every particle beyond 37 "
                        "sigma (lost track)")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with handled_signals(PROG):
        return _main(args)


def _main(args) -> int:
    with reported_errors(PROG):
        config = with_sensor_preset(load_scenario(args.config), args.sensors)
        names = filter_names(args.filter, config)
        for name in names:  # a filter that refuses this scenario's sensors: said first, before any warning
            refuse(name, resolve(name), config)
        if args.filter == "all":  # left out for a sensor they refuse: said, so that nobody looks for them
            refused = [n for n in estimator_names() if refusal(n, resolve(n), config) is not None]
            if refused:
                print(f"{PROG}: note: --filter all leaves out {', '.join(refused)}, which refuse this scenario's "
                      f"sensors (--filter {refused[0]} says why)", file=sys.stderr)
        preset = load_filter_params(args.params) if args.params else None
        defaults = {name: default_params_for(name, config) for name in names}
        params = {name: preset.apply(defaults[name]) if preset else defaults[name] for name in names}
    with reported_errors(PROG):
        controller = build_controller(config, args.controller, args.reference)
    if args.reference is not None and controller.open_loop:
        fail(PROG, f"--reference {args.reference} needs a closed-loop controller (--controller "
             f"{', '.join(n for n in CONTROLLERS.names() if n != 'open_loop')})")
    if not controller.open_loop and not names:
        fail(PROG, "a closed-loop controller flies on a filter's estimate: give --filter NAME (oracle: the truth)")
    if preset is not None and preset.filter is not None and any(n != preset.filter for n in names):
        print(f"{PROG}: note: {args.params} was tuned for {preset.filter}; using it for {', '.join(names)}",
              file=sys.stderr)
    duration_s = args.duration if args.duration is not None else config.timing.duration_s
    with reported_errors(PROG):
        n_steps = config.timing.check_duration(duration_s, "--duration" if args.duration else "timing.duration_s",
                                               None if args.duration else str(args.config))
    warn_silent_sensors(PROG, config, duration_s)
    check_outputs(PROG, {"--out": (args.out, ".rrd"), "--metrics": (args.metrics, ".json")},
                  inputs={"--config": args.config, "--params": args.params})
    with reported_errors(PROG):
        check_memory(config, n_steps, params, duration_option="--duration" if args.duration else "timing.duration_s",
                     params_source=str(args.params) if args.params else None)
    show = not args.no_progress and n_steps * (1 + len(names)) > 6000
    with progress_bar(n_steps, f"{config.name}: truth", enabled=show) as bar:
        current = ["truth"]

        def progress(stage, k, n):  # each stage (truth, then each filter) counts the run's n control steps
            if stage != current[0]:
                current[0] = stage
                bar.reset(total=n)
                bar.set_description(f"{config.name}: {stage}")
            bar.update(k - bar.n)

        with reported_errors(PROG):  # a filter that cannot be built is named before any step is taken
            result = run_trial(config, seed=args.seed, duration_s=duration_s, filters=params, controller=controller,
                               progress=progress)
    with written_together(PROG) as outputs:  # an interrupt or a full disk keeps both earlier files
        write_recording(outputs.partial(args.out), result)
        if args.metrics:
            metrics = metrics_dict(result, duration_s)
            outputs.write_text(args.metrics, json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    out = args.out

    truth = result.truth
    print(f"{config.name}: {truth.time_s[-1]:g} s simulated, {truth.n_steps} steps of "
          f"{config.timing.control_step_s * 1e3:g} ms, seed {args.seed}, {truth.status.value}")
    if names:
        print(table(result))
        if any(f.flown_by is not None for f in result.vehicles):
            print(flight_table(result))
    else:
        drift = np.abs(truth.state - truth.state[0]).max(axis=0)
        print("largest change from the initial state: "
              + ", ".join(f"{name} {d:.3g}" for name, d in zip(STATE_NAMES, drift)))
    print(f"recording: {out}  (open with: rerun {out})")
    if args.metrics:
        print(f"metrics: {args.metrics}")
    flown = {f.label: f.truth for f in result.vehicles}  # one truth, or each filter's own vehicle
    for label, flight in flown.items():
        if flight.status.value != "complete":
            print(f"{PROG}: {'error' if flight.status.failed else 'warning'}: {label} {flight.status.value}: "
                  f"{flight.status_detail}", file=sys.stderr)
    for name, (status, detail, _) in result.statuses.items():
        if status is not FilterStatus.OK:
            print(f"{PROG}: warning: {name} {status.value}: {detail}", file=sys.stderr)
    return EXIT_FAILED_RUN if any(flight.status.failed for flight in flown.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
