"""How a person sees a recording: the Rerun blueprint of the views and tabs (``blueprint``) that a run writes into
its file beside the data (``quadsim.experiment.record``)."""

from __future__ import annotations

from typing import Iterable

import rerun as rr
import rerun.blueprint as rrb

from estimators.model import STATE_NAMES
from quadsim.experiment.record import FIELD_UNITS, GUST_STATES, MEASURED, TIMELINE, entity_part

WINDOW_BEFORE_S, WINDOW_AFTER_S = 3.0, 1.0  # the position plots' window around the time cursor
LEGEND_STRIP = 0.25  # share of a plot's time axis left empty for its legend
END_MARGIN = 0.06  # whole-run plots end this share of the run after its last time, so that the last label shows
# The 3-D view looks along +y at the x-z plane (north to the right, up is up) from this far, following the truth's
# body (the viewer follows an entity with geometry, not a bare transform), over a 1 m grid standing behind it.
SIDE_VIEW_DISTANCE_M = 3.0
TRACKED_ENTITY = "/world/truth/body/frame"
SIDE_GRID = rrb.LineGrid3D(visible=True, spacing=1.0,
                           plane=rr.components.Plane3D(normal=(0.0, 1.0, 0.0), distance=-2.0))  # the plane y = 2


# The one palette of filters is the filter registry's: each entry's ``colour`` (quadsim/filters.py). A filter
# without one (a user's ``module:attribute``) gets a colour from a stable hash of its name.
# Line widths (UI points). Rerun draws the series of a plot in entity-path order, the last on top, so the filters'


def sensors_tab(fields: dict[str, tuple[str, ...]], duration_s: float | None) -> rrb.Container:
    """A tab with one plot per sensor component over the whole run, beside the truth it measures where the truth
    has it (the accelerometer's specific force has none)."""
    views = []
    for name, names in fields.items():
        s = entity_part(name)
        for field in names:
            contents = [f"/sensor/{s}/{entity_part(field)}"] + ([f"/truth/{field}"] if field in STATE_NAMES else [])
            unit = FIELD_UNITS.get(field)
            options = {}
            if duration_s is not None:
                options["axis_x"] = rrb.TimeAxis(view_range=rrb.TimeRange(
                    start=rrb.TimeRangeBoundary.absolute(seconds=-_strip(duration_s)),
                    end=rrb.TimeRangeBoundary.absolute(seconds=duration_s * (1.0 + END_MARGIN))))
            views.append(rrb.TimeSeriesView(name=f"{name} {field}" + (f" ({unit})" if unit else ""), origin="/",
                                            contents=contents, plot_legend=rrb.PlotLegend(corner="LeftTop",
                                                                                          visible=True), **options))
    columns = 2 if len(views) > 3 else 1
    return rrb.Grid(*views, grid_columns=columns, name="sensors")




def _strip(shown_s: float) -> float:
    """Seconds to add left of ``shown_s`` of data so that ``LEGEND_STRIP`` of the time axis is empty."""
    return shown_s * LEGEND_STRIP / (1.0 - LEGEND_STRIP)


def blueprint(*, filters: Iterable[str] = (), wind: bool = False, duration_s: float | None = None,
              flights: Iterable[str] = (), sensors: dict[str, tuple[str, ...]] | None = None) -> rrb.Blueprint:
    """The layout a recording opens with.

    Left: the 3-D side view following the vehicle, gusts and drag, the states u, w, theta and q over the whole run.
    Right: p_n and h with truth, measurements and every filter with its 2-sigma band in a window that follows the
    time cursor (the paper's Figs. 3 to 6), log10 NEES and NIS with their 95 % chi-square bands over the whole run,
    and the position errors in the cursor's window.

    ``duration_s`` (the last time of the recording) lets the whole-run plots keep an empty strip before t = 0 for
    their legend; without it their legend sits in the top-left corner over the data. ``flights`` (closed loop: the
    filters that flew their own vehicle) adds a second tab: each vehicle's p_n and h against its reference, the
    commanded F and tau, and the rotor thrusts, over the whole run; and in the first tab each filter's estimate is
    then plotted against the truth and the position fixes of its own vehicle (``/flight/<filter>/...``), and the
    3-D view shows every vehicle with its reference, following the first."""
    filters = [entity_part(f) for f in filters]
    flights = [entity_part(f) for f in flights]
    span_s = WINDOW_BEFORE_S + WINDOW_AFTER_S
    legend = rrb.PlotLegend(corner="LeftTop", visible=True)
    no_legend = rrb.PlotLegend(visible=False)

    def whole(strip: bool) -> dict:
        """Whole-run plots: the time axis starts before 0 (an empty strip for the legend) and ends a little after
        the last time, so that its label shows."""
        if duration_s is None:
            return {}
        return {"axis_x": rrb.TimeAxis(view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=-_strip(duration_s) if strip else 0.0),
            end=rrb.TimeRangeBoundary.absolute(seconds=duration_s * (1.0 + END_MARGIN))))}

    # The positions wander tens of metres while the filters differ by centimetres: these plots follow the time
    # cursor through a window (the paper's zoomed insets), their y range follows the data in it, and their time
    # axis reaches further back than the window: the empty strip holds the legend.
    window = {"time_ranges": rrb.VisibleTimeRange(
                  TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-WINDOW_BEFORE_S),
                  end=rrb.TimeRangeBoundary.cursor_relative(seconds=WINDOW_AFTER_S)),
              "axis_x": rrb.TimeAxis(view_range=rrb.TimeRange(
                  start=rrb.TimeRangeBoundary.cursor_relative(seconds=-WINDOW_BEFORE_S - _strip(span_s)),
                  end=rrb.TimeRangeBoundary.cursor_relative(seconds=WINDOW_AFTER_S)))}
    in_window = f"{span_s:g} s window"

    def state_view(name: str, title: str, *, measured: bool, **options) -> rrb.TimeSeriesView:
        if flights:  # closed loop: each filter's estimate against the truth (and fixes) of the vehicle it flew
            contents = [f"/flight/{f}/{name}" for f in flights]
            contents += [f"/flight/{f}/measurement/{name}" for f in flights] if measured else []
        else:
            contents = [f"/truth/{name}"] + ([f"/measurement/{name}"] if measured else [])
        for f in filters:
            contents.append(f"/estimate/{f}/{name}/**")  # the line and its band
        return rrb.TimeSeriesView(name=title, origin="/", contents=contents, **options)

    right, right_shares = [], []
    for name in MEASURED:
        title = f"{name} (m), {in_window}" if filters else f"{name} (m)"
        right.append(state_view(name, title, measured=bool(filters), plot_legend=legend,
                                **(window if filters else whole(True))))
        right_shares.append(3)
    if filters:
        right.append(rrb.Horizontal(*(rrb.TimeSeriesView(
            name=f"log10 {label}, 95% χ² band", origin="/", plot_legend=legend, **whole(True),
            contents=[f"/chi2_band/log10_{q}/**"] + [f"/consistency/{f}/log10_{q}" for f in filters])
            for q, label in (("nees", "NEES"), ("nis", "NIS")))))
        right.append(rrb.Horizontal(*(rrb.TimeSeriesView(
            name=f"{name} error (m), {in_window}", origin="/", plot_legend=legend, **window,
            contents=[f"/error/{f}/{name}" for f in filters]) for name in MEASURED)))
        right_shares += [2.5, 2.5]

    # Tracking keeps the eye's offset from the vehicle: SIDE_VIEW_DISTANCE_M along -y, level with it.
    # Closed loop the first filter's vehicle is /world/truth as well: shown (and followed) once, as its flight.
    tracked = f"/world/flight/{flights[0]}/body/frame" if flights else TRACKED_ENTITY
    camera = rrb.EyeControls3D(kind="Orbital", position=[0.0, -SIDE_VIEW_DISTANCE_M, 0.0],
                               look_target=[0.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0], tracking_entity=tracked)
    if flights:
        scene = {"name": "vehicles (light), estimates, references (white)",
                 "contents": ["/world/**", "- /world/truth/**"]}
    else:
        scene = {"name": "vehicle, side view: north to the right, up is up"}
    left = [rrb.Spatial3DView(origin="/world", eye_controls=camera, line_grid=SIDE_GRID, **scene)]
    left_shares = [3.0]
    if wind:
        # the true gusts, and the estimates of the filters that carry gust states, each with its 2-sigma band
        left.append(rrb.Horizontal(*(rrb.TimeSeriesView(
            name=f"{g} (m/s){', along north' if g == 'u_g' else ', positive down'}: truth and estimates", origin="/",
            contents=[f"/wind/{g}"] + [f"/estimate/{f}/{g}/**" for f in filters], plot_legend=legend, **whole(True))
            for g in GUST_STATES)))
        on = f" on {flights[0]}'s vehicle" if flights else ""  # closed loop each vehicle has its own drag
        left.append(rrb.TimeSeriesView(name=f"drag force{on} (N, world frame, z up)", origin="/wind/force",
                                       plot_legend=legend, **whole(True)))
        left_shares += [1.5, 1.5]
    units = {"u": "m/s", "w": "m/s, down", "theta": "rad", "q": "rad/s"}
    others = [state_view(name, f"{name} ({units[name]})", measured=False, plot_legend=no_legend, **whole(False))
              for name in STATE_NAMES[2:]]
    left += [rrb.Horizontal(*others[:2]), rrb.Horizontal(*others[2:])]
    left_shares += [1.5, 1.5]
    estimation = rrb.Horizontal(rrb.Vertical(*left, row_shares=left_shares),
                                rrb.Vertical(*right, row_shares=right_shares), column_shares=[2, 3],
                                name="estimation")
    tabs = [estimation]
    if flights:
        tabs.append(_flights_tab(flights, legend, whole))
    if sensors:
        tabs.append(sensors_tab(sensors, duration_s))
    if len(tabs) == 1:
        return rrb.Blueprint(estimation, collapse_panels=True)
    return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=True)


def _flights_tab(flights: list[str], legend, whole) -> rrb.Container:
    return rrb.Vertical(
        *(rrb.TimeSeriesView(name=f"{s} (m): each filter's vehicle and its reference", origin="/", plot_legend=legend,
                             contents=[f"/flight/{f}/{s}" for f in flights]
                             + [f"/flight/{f}/reference/{s}" for f in flights], **whole(True)) for s in MEASURED),
        rrb.Horizontal(*(rrb.TimeSeriesView(name=title, origin="/", plot_legend=legend, **whole(True),
                                            contents=[f"/flight/{f}/command/{s}" for f in flights])
                         for s, title in (("F", "commanded thrust F (N)"), ("tau", "commanded torque tau (N m)")))),
        rrb.TimeSeriesView(name="rotor thrusts (N), after mixing and clipping", origin="/", plot_legend=legend,
                           contents=[f"/flight/{f}/rotor/**" for f in flights], **whole(True)),
        name="closed loop")


