"""Rerun recordings of a finished trial (SPEC section 7): an observer of the arrays, never of the physics.

Everything is written column-wise (``rr.send_columns``) on the ``sim_time`` timeline, so a 60 s run with three
filters costs a handful of calls. The file appears only when complete: it is written beside its target and
renamed into place.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from estimators.model import STATE_NAMES

TIMELINE = "sim_time"
TRUTH_COLOR = (235, 235, 235)
MEASUREMENT_COLOR = (150, 150, 150)


class Recording:
    """A recording stream bound to one output file, with helpers for time series and the 3-D vehicle."""

    def __init__(self, path: str | Path, *, recording_id: str, application_id: str = "quadsim"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(f".{self.path.name}.partial")
        self.stream = rr.RecordingStream(application_id, recording_id=recording_id)
        self.stream.save(self._partial)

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
        """Send the blueprint, finish the file and move it into place."""
        if blueprint is not None:
            self.stream.send_blueprint(blueprint)
        self.stream.flush()
        self.stream.disconnect()
        os.replace(self._partial, self.path)
        return self.path

    def abandon(self) -> None:
        """Drop a recording that failed half-way; an earlier file at ``path`` stays as it was."""
        self.stream.disconnect()
        self._partial.unlink(missing_ok=True)


def write_truth(rec: Recording, time_s: np.ndarray, state: np.ndarray) -> None:
    """``/truth/*`` series and the true vehicle under ``/world/truth``."""
    for name in STATE_NAMES:
        rec.style(f"/truth/{name}", TRUTH_COLOR, "truth", width=2.0)
    rec.states("/truth", time_s, state)
    rec.stream.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.vehicle("/world/truth", time_s, state, TRUTH_COLOR)


WIND_COLOR = (80, 200, 255)
FORCE_COLOR = (255, 170, 40)
WIND_ARROW_M_PER_MPS = 0.1  # 3-D wind arrow: 0.1 m per m/s of gust
FORCE_ARROW_M_PER_N = 0.1  # 3-D drag arrow: 0.1 m per newton


def write_wind(rec: Recording, time_s: np.ndarray, gust: np.ndarray, force: np.ndarray, state: np.ndarray) -> None:
    """``/wind/{u_g,w_g}`` (m/s, w_g positive down), ``/wind/force/{x,z}`` (N, world) and arrows at the vehicle.

    ``gust`` (n + 1, 2) at ``time_s``; ``force`` (n, 2) is the mean drag over each control step, logged at the step's
    start; ``state`` (n + 1, 6) places the arrows.
    """
    rec.style("/wind/u_g", WIND_COLOR, "u_g (along +p_n)")
    rec.style("/wind/w_g", (40, 120, 255), "w_g (positive down)")
    rec.style("/wind/force/x", FORCE_COLOR, "drag x")
    rec.style("/wind/force/z", (255, 110, 40), "drag z (up)")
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


FILTER_COLORS = {"ekf": (255, 90, 90), "ukf": (90, 200, 110), "pf": (190, 120, 255)}
BAND_SIGMAS = 2.0


def filter_color(name: str) -> tuple[int, int, int]:
    return FILTER_COLORS.get(name, (240, 200, 60))


def write_measurements(rec: Recording, time_s: np.ndarray, measurement: np.ndarray) -> None:
    """``/measurement/{p_n,h}`` as points (they are noisy samples, not a curve)."""
    for i, name in enumerate(("p_n", "h")):
        rec.points_style(f"/measurement/{name}", MEASUREMENT_COLOR, "measurement")
        rec.scalars(f"/measurement/{name}", time_s, measurement[:, i])


def write_estimate(rec: Recording, name: str, time_s: np.ndarray, x: np.ndarray, P: np.ndarray,
                   truth: np.ndarray, nees: np.ndarray, nis: np.ndarray) -> None:
    """One filter: ``/estimate/<name>/*`` with ``std/*`` (1 sigma) and a 2-sigma ``band/*``, ``/error/<name>/*``,
    ``/consistency/<name>/{nees,nis}`` and its vehicle in the 3-D view. Arrays are at ``time_s`` (n,)."""
    color = filter_color(name)
    std = np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), 0.0))
    faint = tuple(int(0.55 * c) for c in color)
    for i, state in enumerate(STATE_NAMES):
        rec.style(f"/estimate/{name}/{state}", color, name)
        rec.scalars(f"/estimate/{name}/{state}", time_s, x[:, i])
        rec.scalars(f"/estimate/{name}/std/{state}", time_s, std[:, i])
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            entity = f"/estimate/{name}/band/{state}/{side}"
            rec.style(entity, faint, f"{name} ±{BAND_SIGMAS:g}σ", width=0.8)
            rec.scalars(entity, time_s, x[:, i] + sign * BAND_SIGMAS * std[:, i])
    for i, state in enumerate(("p_n", "h")):
        rec.style(f"/error/{name}/{state}", color, f"{name} error")
        rec.scalars(f"/error/{name}/{state}", time_s, x[:, i] - truth[:, i])
    rec.style(f"/consistency/{name}/nees", color, f"{name} NEES")
    rec.style(f"/consistency/{name}/nis", faint, f"{name} NIS")
    rec.scalars(f"/consistency/{name}/nees", time_s, nees)
    rec.scalars(f"/consistency/{name}/nis", time_s, nis)
    rec.vehicle(f"/world/estimate/{name}", time_s, x, color)


def blueprint(*, filters: Iterable[str] = (), wind: bool = False) -> rrb.Blueprint:
    """The layout a recording opens with: the 3-D view beside position plots (truth, measurements and every
    filter with its 2-sigma band, the paper's Figs. 3 to 6), then the other states, errors and consistency."""
    filters = list(filters)

    def state_view(name: str, title: str, *, measured: bool, **options) -> rrb.TimeSeriesView:
        contents = [f"/truth/{name}"] + ([f"/measurement/{name}"] if measured else [])
        for f in filters:
            contents += [f"/estimate/{f}/{name}", f"/estimate/{f}/band/{name}/**"]
        return rrb.TimeSeriesView(name=title, origin="/", contents=contents, **options)

    no_legend = {"plot_legend": rrb.PlotLegend(visible=False)}
    # The positions wander tens of metres while the filters differ by centimetres: these two views follow the
    # time cursor through a 4 s window (the paper's zoomed insets); the 3-D view shows the whole path.
    window = {"time_ranges": rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-3.0),
                                                  end=rrb.TimeRangeBoundary.cursor_relative(seconds=1.0))}
    position = [state_view(name, f"{name} (m), 4 s around the cursor" if filters else f"{name} (m)",
                           measured=True, **(window if filters else {})) for name in ("p_n", "h")]
    units = {"u": "m/s", "w": "m/s, down", "theta": "rad", "q": "rad/s"}
    others = [state_view(name, f"{name} ({units[name]})", measured=False, **no_legend) for name in STATE_NAMES[2:]]
    if filters:
        others.append(rrb.TimeSeriesView(name="position error (m)", origin="/error", **no_legend))
        others.append(rrb.TimeSeriesView(name="NEES / NIS", origin="/consistency", **no_legend))
    camera = rrb.archetypes.EyeControls3D(position=[0.0, -4.0, 10.6], look_target=[0.0, 0.0, 10.0],
                                           eye_up=[0.0, 0.0, 1.0], tracking_entity="/world/truth/body")
    left = [rrb.Spatial3DView(name="vehicle (side view, north to the right)", origin="/world", eye_controls=camera)]
    if wind:
        left.append(rrb.TimeSeriesView(name="gust velocity (m/s)", origin="/", contents=["/wind/u_g", "/wind/w_g"]))
        left.append(rrb.TimeSeriesView(name="drag force (N, world)", origin="/wind/force"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*left, row_shares=[2, 1, 1][: len(left)]),
            rrb.Vertical(*position, rrb.Grid(*others), row_shares=[2, 2, 3]),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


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
