"""Rerun recordings of a finished trial: an observer of the arrays, never of the physics.

Everything is written column-wise (``rr.send_columns``) on the ``sim_time`` timeline, so a 60 s run with three
filters costs a handful of calls. The file appears only when complete: it is written beside its target and
renamed into place.

How a person sees it: every filter has a colour of its own (``filter_style``) and a line width of its own, the
widest drawn first, so that two filters that agree still show as a thin line inside a wide one; NEES and NIS are
also logged as log10, with their chi-square bands; ``quadsim.experiment.views.blueprint`` lays the views out.
"""

from __future__ import annotations

import colorsys
import os
import re
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from estimators.model import STATE_NAMES
from quadsim.experiment.metrics import chi2_mean_bounds
from quadsim.filters import resolve
from quadsim.registry import FILTERS

TIMELINE = "sim_time"
TRUTH_COLOR = (235, 235, 235)
MEASUREMENT_COLOR = (150, 150, 150)
WIND_COLOR = (80, 200, 255)
FORCE_COLOR = (255, 170, 40)
REFERENCE_COLOR = (255, 255, 255)  # closed loop: what a vehicle was asked to fly
WIND_ARROW_M_PER_MPS = 0.1  # 3-D wind arrow: 0.1 m per m/s of gust
GUST_STATES = ("u_g", "w_g")  # the gusts a filter's state may carry (the wind filters'), named as the truth's
FORCE_ARROW_M_PER_N = 0.1  # 3-D drag arrow: 0.1 m per newton
# widths shrink along that order: where two filters agree, the later, thinner line lies inside the wider one.
THINNEST_WIDTH = 1.5
WIDTH_STEP = 2.0
WIDEST_WIDTH = 9.5
TRUTH_WIDTH = 1.25  # truth is drawn last of all (``/truth`` sorts after ``/estimate``): thinner than any filter
# Series only shown over the whole run (u, w, theta, q, NEES, NIS) are dense: half the steps, from a thinner base.
DENSE_THINNEST_WIDTH = 1.0
DENSE_TRUTH_WIDTH = 0.75
WHOLE_RUN_STATES = ("u", "w", "theta", "q")
BAND_WIDTH = 0.75  # each filter's 2-sigma band, in a darker shade of its colour
BAND_SIGMAS = 2.0
BAND_NAME = f"±{BAND_SIGMAS:g}σ bands"
# NEES and NIS are logged as log10 too: a lost filter reaches 1e2..1e6 and would flatten the others on a linear
# axis, and the time-series view has no log scale. A collapsed particle cloud has an infinite NEES: the log is
# clamped to this range so that one such step does not take the axis with it.
LOG10_RANGE = (-3.0, 12.0)
CHI2_CONFIDENCE = 0.95
CHI2_BAND_COLOR = (200, 200, 200)
MEASURED = ("p_n", "h")


class Recording:
    """A recording stream bound to one output file, with helpers for time series and the 3-D vehicle."""

    def __init__(self, path: str | Path, *, recording_id: str, application_id: str = "quadsim"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(f".{self.path.name}.partial")
        self.stream = rr.RecordingStream(application_id, recording_id=recording_id)
        # rerun's own file sink writes from a thread of its own: a full disk there is a log line and a flush that
        # never returns. Read from a binary stream and written here, the file's OSError reaches the command, which
        # names the file and keeps the earlier one. The stream is read once, at the end: rerun's reader refuses a
        # file assembled from reads taken while logging went on.
        self._sink = self.stream.binary_stream()
        self._file = open(self._partial, "wb")
        self.filters: list[str] = []  # in the order written
        self.chi2_band_written = False

    def scalars(self, entity: str, time_s: np.ndarray, values: np.ndarray) -> None:
        """One scalar series, ``values`` of shape (n,) at ``time_s`` (n,)."""
        rr.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=time_s)],
                        columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)), recording=self.stream)

    def states(self, prefix: str, time_s: np.ndarray, states: np.ndarray, names: Iterable[str] = STATE_NAMES):
        for i, name in enumerate(names):
            self.scalars(f"{prefix}/{name}", time_s, states[:, i])

    def style(self, entity: str, color: tuple[int, int, int], name: str, *, width: float = 1.5) -> None:
        self.stream.log(entity, rr.SeriesLines(colors=[color], names=[name], widths=[width]), static=True)

    def points_style(self, entity: str, color: tuple[int, int, int], name: str) -> None:
        self.stream.log(entity, rr.SeriesPoints(colors=[color], names=[name], marker_sizes=[1.5]), static=True)

    def vehicle(self, entity: str, time_s: np.ndarray, states: np.ndarray, color: tuple[int, int, int]) -> None:
        """A vehicle at ``states[:, (p_n, h, theta)]`` over time, with its path drawn as a line."""
        p_n, h, theta = states[:, 0], states[:, 1], states[:, 4]
        translation = np.stack([p_n, np.zeros_like(p_n), h], axis=1)
        # Rotation of theta about -y (nose-up positive), as an xyzw quaternion.
        half = 0.5 * theta
        quaternion = np.stack([np.zeros_like(half), -np.sin(half), np.zeros_like(half), np.cos(half)], axis=1)
        rr.send_columns(f"{entity}/body", indexes=[rr.TimeColumn(TIMELINE, duration=time_s)],
                        columns=rr.Transform3D.columns(translation=translation, quaternion=quaternion),
                        recording=self.stream)
        log = self.stream.log
        log(f"{entity}/body/frame", rr.Boxes3D(centers=[[0, 0, 0], [0, 0, 0]],
                                               half_sizes=[[0.06, 0.06, 0.025], [0.2, 0.012, 0.012]],
                                               colors=[color], fill_mode="solid"), static=True)
        log(f"{entity}/body/rotors", rr.Cylinders3D(centers=[[0.2, 0, 0.03], [-0.2, 0, 0.03]], lengths=[0.008, 0.008],
                                                    radii=[0.09, 0.09], colors=[(220, 70, 50), (50, 110, 220)]),
            static=True)
        log(f"{entity}/path", rr.LineStrips3D([translation], colors=[color], radii=[0.01]), static=True)

    def close(self, blueprint: rrb.BlueprintLike | None = None) -> Path:
        """Write the filters' line styles (their widths depend on every filter written), send the blueprint, finish
        the file and move it into place."""
        write_filter_styles(self, self.filters)
        if blueprint is not None:
            self.stream.send_blueprint(blueprint)
        self.stream.disconnect()
        try:
            self._file.write(self._sink.read(flush=True) or b"")
        finally:
            self._file.close()
        os.replace(self._partial, self.path)
        return self.path

    def abandon(self) -> None:
        """Drop a recording that failed half-way; an earlier file at ``path`` stays as it was."""
        self.stream.disconnect()
        self._file.close()
        self._partial.unlink(missing_ok=True)


def write_truth(rec: Recording, time_s: np.ndarray, state: np.ndarray) -> None:
    """``/truth/*`` series and the true vehicle under ``/world/truth``."""
    for name in STATE_NAMES:
        rec.style(f"/truth/{name}", TRUTH_COLOR, "truth",
                  width=DENSE_TRUTH_WIDTH if name in WHOLE_RUN_STATES else TRUTH_WIDTH)
    rec.states("/truth", time_s, state)
    rec.stream.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.vehicle("/world/truth", time_s, state, TRUTH_COLOR)


def write_wind(rec: Recording, time_s: np.ndarray, gust: np.ndarray, force: np.ndarray, state: np.ndarray) -> None:
    """``/wind/{u_g,w_g}`` (m/s, w_g positive down), ``/wind/force/{x,z}`` (N, world) and arrows at the vehicle.

    ``gust`` (n + 1, 2) at ``time_s``; ``force`` (n, 2) is the mean drag over each control step, logged at the step's
    start; ``state`` (n + 1, 6) places the arrows.
    """
    # Short legend names: the views' titles carry the units and the signs.
    rec.style("/wind/u_g", TRUTH_COLOR, "truth u_g")  # beside the filters' gust estimates, as the truth elsewhere
    rec.style("/wind/w_g", TRUTH_COLOR, "truth w_g")
    rec.style("/wind/force/x", FORCE_COLOR, "x")
    rec.style("/wind/force/z", (255, 110, 40), "z")
    rec.scalars("/wind/u_g", time_s, gust[:, 0])
    rec.scalars("/wind/w_g", time_s, gust[:, 1])
    rec.scalars("/wind/force/x", time_s[:-1], force[:, 0])
    rec.scalars("/wind/force/z", time_s[:-1], force[:, 1])
    at = np.stack([state[:, 0], np.zeros(len(state)), state[:, 1]], axis=1)
    wind_vec = np.stack([gust[:, 0], np.zeros(len(gust)), -gust[:, 1]], axis=1) * WIND_ARROW_M_PER_MPS
    force_vec = np.stack([force[:, 0], np.zeros(len(force)), force[:, 1]], axis=1) * FORCE_ARROW_M_PER_N
    for entity, origins, vectors, color, t in (("/world/wind/gust", at, wind_vec, WIND_COLOR, time_s),
                                              ("/world/wind/drag", at[:-1], force_vec, FORCE_COLOR, time_s[:-1])):
        rr.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                        columns=rr.Arrows3D.columns(vectors=vectors, origins=origins), recording=rec.stream)
        rec.stream.log(entity, rr.Arrows3D.from_fields(colors=[color], radii=[0.015]), static=True)


@dataclass(frozen=True)
class FilterStyle:
    """How one filter is drawn: ``color`` everywhere, ``width`` for its lines in the windowed plots (p_n, h,
    errors), ``dense_width`` in the whole-run ones."""

    color: tuple[int, int, int]
    width: float
    dense_width: float

    @property
    def faint(self) -> tuple[int, int, int]:
        """The colour of its 2-sigma band."""
        return tuple(int(0.55 * c) for c in self.color)


def registered_colour(name: str) -> tuple[int, int, int] | None:
    """The colour of a registered filter's entry, or None."""
    return resolve(name).colour if name in FILTERS else None


def _fallback_color(name: str) -> tuple[int, int, int]:
    # crc32, not hash(): Python salts str hashes per process, and a name must keep its colour between recordings.
    hue = zlib.crc32(name.encode("utf-8")) / 2**32
    return tuple(int(round(255 * c)) for c in colorsys.hsv_to_rgb(hue, 0.6, 0.95))


def draw_order_key(name: str) -> list[tuple]:
    """Sort key close to rerun's own order of entity-path parts (natural: ``f9`` before ``f10``, case-insensitive)."""
    return [(0, int(part), "") if part.isdigit() else (1, part.lower(), part) for part in re.findall(r"\d+|\D+", name)]


def filter_style(name: str, among: Iterable[str] = ()) -> FilterStyle:
    """The style of filter ``name`` in a recording that also holds the filters ``among``.

    The colour depends on the name only (the palette, else a stable hash of the name); the width on the name's place
    in rerun's drawing order among all of them, the first drawn the widest, so that every filter of one recording
    has a width of its own and the thinner lines lie on top."""
    names = sorted(set(among) | {name}, key=draw_order_key)
    above = len(names) - 1 - names.index(name)  # filters drawn over this one
    step = min(WIDTH_STEP, (WIDEST_WIDTH - THINNEST_WIDTH) / max(len(names) - 1, 1))
    return FilterStyle(registered_colour(name) or _fallback_color(name), THINNEST_WIDTH + above * step,
                       DENSE_THINNEST_WIDTH + above * step / 2)


def entity_part(name: str) -> str:
    """``name`` as one entity-path part (a filter named ``examples.cv_filter:ConstantVelocityKF`` has a ``:``)."""
    return rr.escape_entity_path_part(name)


def write_measurements(rec: Recording, time_s: np.ndarray, measurement: np.ndarray) -> None:
    """``/measurement/{p_n,h}`` as points (they are noisy samples, not a curve)."""
    for i, name in enumerate(MEASURED):
        rec.points_style(f"/measurement/{name}", MEASUREMENT_COLOR, "measurement")
        rec.scalars(f"/measurement/{name}", time_s, measurement[:, i])


#: Each sensor's points in the recording; a sensor not listed takes a colour from its name's hash.
SENSOR_COLORS = {"position": MEASUREMENT_COLOR, "gnss": (255, 200, 80), "barometer": (120, 220, 120),
                 "imu": (230, 120, 230)}
#: Units of the sensors' fields, for the views' titles, and the truth series each one measures.
FIELD_UNITS = {"p_n": "m", "h": "m", "f_x": "m/s^2, body x", "f_z": "m/s^2, body z down", "q": "rad/s"}


def sensor_fields(name: str, size: int, fields=()) -> tuple[str, ...]:
    """The entity names of a sensor's components: its own ``fields``, else ``z0, z1, ...``."""
    return tuple(fields) if len(fields) == size else tuple(f"z{i}" for i in range(size))


def write_sensors(rec: Recording, readings: dict, fields: dict[str, tuple[str, ...]]) -> None:
    """``/sensor/<name>/<field>``: every delivered reading of each sensor as points at the time it describes (its
    sample time, not its arrival), in the sensor's colour. ``readings`` maps a name to its ``SensorRecord``,
    ``fields`` to the names of its components."""
    for name, r in readings.items():
        s = entity_part(name)
        color = SENSOR_COLORS.get(name) or _fallback_color(name)
        for i, field in enumerate(fields[name]):
            entity = f"/sensor/{s}/{entity_part(field)}"
            rec.points_style(entity, color, name)
            rec.scalars(entity, r.time_s, r.z[:, i])


def log10_clamped(values: np.ndarray) -> np.ndarray:
    """``log10(values)`` clamped to ``LOG10_RANGE`` (0 and inf included); NaN stays NaN."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.clip(np.log10(np.asarray(values, dtype=float)), *LOG10_RANGE)


def chi2_band(dof: int) -> tuple[float, float]:
    """The two-sided 95 % interval of one chi-square(dof) sample: where one step's NEES (dof = state size) or NIS
    (dof = measurement size) of a consistent filter falls 95 % of the time."""
    return chi2_mean_bounds(dof, 1, confidence=CHI2_CONFIDENCE)


def write_chi2_band(rec: Recording, time_s: np.ndarray, *, nees_dof: int, nis_dof: int) -> None:
    """``/chi2_band/log10_{nees,nis}/{lower,upper}``: log10 of the per-step 95 % chi-square interval, as lines."""
    # A constant: a few hundred samples draw it as well as every step would, in any time window.
    t = time_s[np.unique(np.linspace(0, len(time_s) - 1, min(len(time_s), 400)).astype(int))]
    for quantity, dof in (("nees", nees_dof), ("nis", nis_dof)):
        for side, bound in zip(("lower", "upper"), chi2_band(dof)):
            entity = f"/chi2_band/log10_{quantity}/{side}"
            rec.style(entity, CHI2_BAND_COLOR, f"{CHI2_CONFIDENCE:.0%} band", width=1.0)
            rec.scalars(entity, t, np.full(len(t), np.log10(bound)))


def write_estimate(rec: Recording, name: str, time_s: np.ndarray, x: np.ndarray, P: np.ndarray,
                   truth: np.ndarray, nees: np.ndarray, nis: np.ndarray, *,
                   extra: dict[str, tuple[np.ndarray, np.ndarray]] | None = None, nees_dof: int | None = None) -> None:
    """One filter: ``/estimate/<name>/<state>`` with its 2-sigma ``<state>/band/{upper,lower}`` and
    ``std/<state>`` (1 sigma), ``/error/<name>/{p_n,h}``, ``/consistency/<name>/{nees,nis}`` with
    ``log10_{nees,nis}``, and its vehicle under ``/world/estimate/<name>``; the first filter also writes the
    chi-square bands. Arrays are at ``time_s`` (n,). A vehicle state the filter does not estimate (all NaN) is left
    out; ``extra`` (name -> (estimate, std)) are the filter's own further states (gusts, biases), written as
    ``/estimate/<name>/<state>`` and ``std/<state>`` too. The line styles are written by ``Recording.close``, once
    every filter is known."""
    if name in rec.filters:
        raise ValueError(f"filter {name!r} written twice to {rec.path}")
    rec.filters.append(name)
    f = entity_part(name)
    std = np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), 0.0))
    for i, state in enumerate(STATE_NAMES):
        if np.isnan(x[:, i]).all():
            continue
        rec.scalars(f"/estimate/{f}/{state}", time_s, x[:, i])
        rec.scalars(f"/estimate/{f}/std/{state}", time_s, std[:, i])
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            rec.scalars(f"/estimate/{f}/{state}/band/{side}", time_s, x[:, i] + sign * BAND_SIGMAS * std[:, i])
    for state, (values, sigma) in (extra or {}).items():
        rec.scalars(f"/estimate/{f}/{entity_part(state)}", time_s, values)
        rec.scalars(f"/estimate/{f}/std/{entity_part(state)}", time_s, sigma)
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            rec.scalars(f"/estimate/{f}/{entity_part(state)}/band/{side}", time_s, values + sign * BAND_SIGMAS * sigma)
    for i, state in enumerate(MEASURED):
        rec.scalars(f"/error/{f}/{state}", time_s, x[:, i] - truth[:, i])
    for quantity, values in (("nees", nees), ("nis", nis)):
        rec.scalars(f"/consistency/{f}/{quantity}", time_s, values)
        rec.scalars(f"/consistency/{f}/log10_{quantity}", time_s, log10_clamped(values))
    if not rec.chi2_band_written:
        write_chi2_band(rec, time_s, nees_dof=nees_dof or x.shape[1], nis_dof=len(MEASURED))
        rec.chi2_band_written = True
    # a filter without a pitch estimate is drawn level
    rec.vehicle(f"/world/estimate/{f}", time_s, np.where(np.isnan(x), 0.0, x), filter_style(name).color)


def vehicle_colour(name: str) -> tuple[int, int, int]:
    """The colour of the truth of the vehicle filter ``name`` flew (closed loop): its colour, lightened towards the
    truth's white, so that beside the estimate in the same plot the two tell apart."""
    return tuple(int(round(c + 0.55 * (t - c))) for c, t in zip(filter_style(name).color, TRUTH_COLOR))


def write_flight(rec: Recording, name: str, time_s: np.ndarray, state: np.ndarray, command: np.ndarray,
                 rotors: np.ndarray, reference: np.ndarray | None,
                 measurement: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Closed loop, the vehicle filter ``name`` flew: ``/flight/<name>/<state>`` (its truth, SI units, each of
    ``p_n, h, u, w, theta, q``) beside ``/flight/<name>/reference/{p_n,h}`` (what it was asked to fly),
    ``/flight/<name>/measurement/{p_n,h}`` (the position fixes of this vehicle, ``measurement = (time_s, z)``),
    ``/flight/<name>/command/{F,tau}`` (N, N m, held over each step, at its start), ``/flight/<name>/rotor/{front,
    rear}`` (N, after mixing and clipping), and under ``/world/flight/<name>`` the vehicle, with its reference's path
    (``reference/path``) and the setpoint of the moment (``reference/setpoint``). ``state`` (n + 1, 6) and
    ``reference`` (n + 1, 2) at ``time_s``; ``command``, ``rotors`` (n, 2)."""
    f = entity_part(name)
    style = filter_style(name)
    for i, s in enumerate(STATE_NAMES):
        rec.scalars(f"/flight/{f}/{s}", time_s, state[:, i])
        rec.style(f"/flight/{f}/{s}", vehicle_colour(name), f"{name}'s vehicle",
                  width=DENSE_TRUTH_WIDTH if s in WHOLE_RUN_STATES else 1.5)
    for i, s in enumerate(MEASURED):
        if reference is not None:
            rec.scalars(f"/flight/{f}/reference/{s}", time_s, reference[:, i])
            rec.style(f"/flight/{f}/reference/{s}", (255, 255, 255), f"{name}: reference", width=1.0)
        if measurement is not None:
            rec.scalars(f"/flight/{f}/measurement/{s}", measurement[0], measurement[1][:, i])
            rec.points_style(f"/flight/{f}/measurement/{s}", style.faint, f"{name}: measurement")
    if reference is not None:  # in the 3-D view: the whole path (a hold is one point), and where it is now
        at = np.stack([reference[:, 0], np.zeros(len(reference)), reference[:, 1]], axis=1)
        rec.stream.log(f"/world/flight/{f}/reference/path", rr.LineStrips3D([at], colors=[REFERENCE_COLOR],
                                                                            radii=[0.006]), static=True)
        rr.send_columns(f"/world/flight/{f}/reference/setpoint", indexes=[rr.TimeColumn(TIMELINE, duration=time_s)],
                        columns=rr.Points3D.columns(positions=at), recording=rec.stream)
        rec.stream.log(f"/world/flight/{f}/reference/setpoint",
                       rr.Points3D.from_fields(colors=[REFERENCE_COLOR], radii=[0.03]), static=True)
    for i, s in enumerate(("F", "tau")):
        rec.scalars(f"/flight/{f}/command/{s}", time_s[:-1], command[:, i])
        rec.style(f"/flight/{f}/command/{s}", style.color, name, width=1.0)
    for i, (s, colour) in enumerate((("front", style.color), ("rear", style.faint))):
        rec.scalars(f"/flight/{f}/rotor/{s}", time_s[:-1], rotors[:, i])
        rec.style(f"/flight/{f}/rotor/{s}", colour, f"{name} {s}", width=1.0)
    rec.vehicle(f"/world/flight/{f}", time_s, state, style.color)


def write_filter_styles(rec: Recording, names: Iterable[str]) -> None:
    """The plot styles of every filter's series; widths depend on all of ``names`` (see ``filter_style``)."""
    names = list(names)
    for name in names:
        style = filter_style(name, names)
        f = entity_part(name)
        for state in STATE_NAMES:
            width = style.dense_width if state in WHOLE_RUN_STATES else style.width
            rec.style(f"/estimate/{f}/{state}", style.color, name, width=width)
            rec.style(f"/estimate/{f}/std/{state}", style.faint, f"{name} 1σ", width=BAND_WIDTH)
            for side in ("upper", "lower"):
                # One name for every filter's band: one legend entry that shows or hides all bands at once.
                rec.style(f"/estimate/{f}/{state}/band/{side}", style.faint, BAND_NAME, width=BAND_WIDTH)
        for state in GUST_STATES:  # a filter with gust states: beside the true gusts (written only if it has them)
            rec.style(f"/estimate/{f}/{state}", style.color, f"{name} {state}", width=style.dense_width)
            for side in ("upper", "lower"):
                rec.style(f"/estimate/{f}/{state}/band/{side}", style.faint, BAND_NAME, width=BAND_WIDTH)
        for state in MEASURED:
            rec.style(f"/error/{f}/{state}", style.color, name, width=style.width)
        for quantity in ("nees", "nis"):
            rec.style(f"/consistency/{f}/{quantity}", style.color, name, width=style.dense_width)
            rec.style(f"/consistency/{f}/log10_{quantity}", style.color, name, width=style.dense_width)


def read_scalars(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read every scalar series of a recording back with rerun's own reader: ``{entity: (time_s, values)}``."""
    series: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if TIMELINE not in names or "Scalars:scalars" not in names:
            continue
        t = batch.column(TIMELINE).to_numpy().astype("timedelta64[ns]").astype(np.int64) * 1e-9
        v = batch.column("Scalars:scalars").flatten().to_numpy(zero_copy_only=False).astype(float)  # one scalar a row
        series.setdefault(chunk.entity_path, []).append((t, v))
    out = {}
    for entity, parts in series.items():
        t = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], v[order])
    return out
