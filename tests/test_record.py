"""The Rerun recording as a person sees it: filter styles, the blueprint's views, data read back, clean failure."""

import os
import subprocess
import sys

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from scipy import stats

from estimators.model import STATE_NAMES
from quadsim.experiment import record, views
from quadsim.registry import FILTERS

BUILT_IN = ("ekf", "ukf", "pf")
PLUG_INS = ("examples.cv_filter:ConstantVelocityKF", "my_filters:KF2", "my_filters:KF10")


def synthetic_trial(n=60, seed=4):
    """Arrays shaped as a trial hands them to the recorder: truth at n + 1 times, filters at the last n."""
    rng = np.random.default_rng(seed)
    t = np.arange(n + 1) * 0.01
    truth = np.cumsum(rng.normal(size=(n + 1, 6)), axis=0)
    x = truth[1:] + rng.normal(scale=0.1, size=(n, 6))
    std = rng.uniform(0.05, 0.2, size=(n, 6))
    P = np.einsum("ni,ij->nij", std**2, np.eye(6))
    nees = rng.chisquare(6, size=n)
    nees[:4] = [0.0, np.inf, np.nan, 1e300]  # a zero, a collapsed cloud, a failed step, an absurd value
    nis = rng.chisquare(2, size=n)
    measurement = truth[1:, :2] + rng.normal(scale=0.1, size=(n, 2))
    return t, truth, x, P, std, nees, nis, measurement


def write(path, filters=BUILT_IN):
    t, truth, x, P, std, nees, nis, measurement = synthetic_trial()
    rec = record.Recording(path, recording_id="test")
    record.write_truth(rec, t, truth)
    record.write_measurements(rec, t[1:], measurement)
    for name in filters:
        record.write_estimate(rec, name, t[1:], x, P, truth[1:], nees, nis)
    rec.close(views.blueprint(filters=filters, wind=False, duration_s=float(t[-1])))
    return t, truth, x, std, nees, nis, measurement


def read_line_styles(path):
    """``{entity: (rgba as int, width, name)}`` of every SeriesLines logged to the file."""
    styles = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if "SeriesLines:widths" in batch.schema.names:
            styles[chunk.entity_path] = (batch.column("SeriesLines:colors").to_pylist()[-1][0],
                                         batch.column("SeriesLines:widths").to_pylist()[-1][0],
                                         batch.column("SeriesLines:names").to_pylist()[-1][0])
    return styles


def test_every_filter_of_a_recording_has_its_own_colour_and_width():
    names = BUILT_IN + PLUG_INS
    styles = {n: record.filter_style(n, names) for n in names}
    assert len({s.width for s in styles.values()}) == len(names)
    assert len({s.color for s in styles.values()}) == len(names)
    # the built-in filters take their colours from the one palette
    assert all(styles[n].color == FILTERS[n].colour for n in BUILT_IN)
    # colours stay far from truth (white) and measurements (grey): a filter is never mistaken for either
    for s in styles.values():
        assert max(s.color) - min(s.color) > 60, s


def test_widths_shrink_along_the_drawing_order_so_the_thinner_line_is_on_top():
    names = BUILT_IN + PLUG_INS
    drawn = sorted(names, key=record.draw_order_key)
    widths = [record.filter_style(n, names).width for n in drawn]
    assert widths == sorted(widths, reverse=True) and len(set(widths)) == len(widths)
    assert widths[-1] == record.THINNEST_WIDTH and widths[0] <= record.WIDEST_WIDTH
    assert record.TRUTH_WIDTH < widths[-1]  # truth, drawn last of all, never hides a filter
    # rerun orders entity-path parts naturally and case-insensitively: these examples are its own test cases
    for ordered in (["10", "a", "aa", "b", "c"], ["a", "a0", "a1", "a1a", "a1b", "a2", "a10", "a20"],
                    ["a", "B", "b", "c"]):
        assert sorted(reversed(ordered), key=record.draw_order_key) == ordered


def test_an_unknown_filter_name_gets_the_same_colour_in_every_process():
    # Python salts str hashes per process: a colour drawn from hash() would differ in a process with another seed.
    name = PLUG_INS[0]
    seed = "2" if os.environ.get("PYTHONHASHSEED") == "1" else "1"
    code = f"from quadsim.experiment.record import filter_style; print(filter_style({name!r}).color)"
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout.strip()
    assert child == str(record.filter_style(name).color)
    assert record.filter_style(name).color not in [FILTERS[n].colour for n in FILTERS]


def test_written_scalars_read_back_as_written(tmp_path):
    path = tmp_path / "r.rrd"
    t, truth, x, std, nees, nis, measurement = write(path)
    series = record.read_scalars(path)
    for i, state in enumerate(STATE_NAMES):
        np.testing.assert_array_equal(series[f"/truth/{state}"][1], truth[:, i])
        np.testing.assert_allclose(series[f"/truth/{state}"][0], t, atol=1e-9)
        np.testing.assert_array_equal(series[f"/estimate/ukf/{state}"][1], x[:, i])
        np.testing.assert_allclose(series[f"/estimate/pf/std/{state}"][1], std[:, i], rtol=1e-12)
        np.testing.assert_allclose(series[f"/estimate/ekf/{state}/band/upper"][1], x[:, i] + 2 * std[:, i], rtol=1e-12)
        np.testing.assert_allclose(series[f"/estimate/ekf/{state}/band/lower"][1], x[:, i] - 2 * std[:, i], rtol=1e-12)
    np.testing.assert_array_equal(series["/measurement/h"][1], measurement[:, 1])
    np.testing.assert_array_equal(series["/error/ekf/p_n"][1], x[:, 0] - truth[1:, 0])
    np.testing.assert_array_equal(series["/consistency/ekf/nees"][1], nees)
    np.testing.assert_array_equal(series["/consistency/ukf/nis"][1], nis)
    log_nees = series["/consistency/ekf/log10_nees"][1]
    lo, hi = record.LOG10_RANGE
    assert log_nees[0] == lo and log_nees[1] == hi and np.isnan(log_nees[2]) and log_nees[3] == hi
    np.testing.assert_allclose(log_nees[4:], np.log10(nees[4:]), rtol=1e-12)
    # the chi-square bands are the per-step 95 % quantiles, 6 degrees of freedom for NEES and 2 for NIS
    for quantity, dof in (("nees", 6), ("nis", 2)):
        for side, q in (("lower", 0.025), ("upper", 0.975)):
            values = series[f"/chi2_band/log10_{quantity}/{side}"][1]
            np.testing.assert_allclose(values, np.log10(stats.chi2.ppf(q, dof)), rtol=1e-12)


def test_the_file_holds_each_filters_style_and_an_escaped_plug_in_name(tmp_path):
    path = tmp_path / "r.rrd"
    names = ("ukf", PLUG_INS[0])
    write(path, filters=names)
    styles = read_line_styles(path)
    plug_in = f"/estimate/{rr.escape_entity_path_part(PLUG_INS[0])}/p_n"
    assert plug_in in record.read_scalars(path)
    for name, entity in (("ukf", "/estimate/ukf/p_n"), (PLUG_INS[0], plug_in)):
        style = record.filter_style(name, names)
        color, width, label = styles[entity]
        assert label == name and width == pytest.approx(style.width)
        assert color >> 8 == (style.color[0] << 16) | (style.color[1] << 8) | style.color[2]  # RGBA, alpha last
    # every filter's band shares one name: one legend entry shows or hides all the bands
    assert styles["/estimate/ukf/h/band/upper"][2] == styles[f"{plug_in[:-4]}/h/band/lower"][2] == record.BAND_NAME


def expressions(container):
    for item in container.contents:
        if isinstance(item, rrb.Container):
            yield from expressions(item)
        else:
            contents = [item.contents] if isinstance(item.contents, str) else list(item.contents)
            yield item, [c.replace("$origin", item.origin.rstrip("/")) for c in contents]


def matches(expression, entity):
    if expression.endswith("/**"):
        return entity == expression[:-3] or entity.startswith(expression[:-2])
    return entity == expression


def test_every_view_of_the_blueprint_shows_data_of_the_recording(tmp_path):
    path = tmp_path / "r.rrd"
    names = BUILT_IN + PLUG_INS[:1]
    write(path, filters=names)
    entities = set(record.read_scalars(path)) | {c.entity_path for c in rr.chunk.RrdReader(str(path)).stream()}
    shown = dict(expressions(views.blueprint(filters=names, wind=False, duration_s=0.6).root_container))
    titles = {view.name for view in shown}
    for promised in ("p_n (m), 4 s window", "h (m), 4 s window", "log10 NEES, 95% χ² band", "log10 NIS, 95% χ² band",
                     "p_n error (m), 4 s window", "h error (m), 4 s window", "u (m/s)", "q (rad/s)"):
        assert promised in titles
    for view, contents in shown.items():
        for expression in contents:
            assert any(matches(expression, e) for e in entities), (view.name, expression)
    consistency = next(c for v, c in shown.items() if v.name.startswith("log10 NEES"))
    assert "/chi2_band/log10_nees/**" in consistency
    assert {f"/consistency/{record.entity_part(n)}/log10_nees" for n in names} <= set(consistency)


def arrow(batch):
    return batch.as_arrow_array().to_pylist()


def test_the_3d_view_looks_along_y_level_with_the_vehicle_and_follows_it():
    shown = dict(expressions(views.blueprint(filters=BUILT_IN, wind=True, duration_s=20.0).root_container))
    (view,) = [v for v in shown if isinstance(v, rrb.Spatial3DView)]
    eye = view.properties["EyeControls3D"]
    (position,), (target,), (up,) = arrow(eye.position), arrow(eye.look_target), arrow(eye.eye_up)
    offset = np.subtract(position, target)
    assert offset[0] == 0 and offset[2] == 0 and offset[1] < 0  # from -y: north (+x) to the right, z up
    assert up == [0.0, 0.0, 1.0]
    assert arrow(eye.tracking_entity) == [views.TRACKED_ENTITY]
    assert views.TRACKED_ENTITY.startswith("/world/truth/body/")  # an entity with geometry, moved by the body


def test_position_plots_follow_the_cursor_with_room_for_their_legend():
    shown = dict(expressions(views.blueprint(filters=BUILT_IN, wind=True, duration_s=20.0).root_container))
    p_n = next(v for v in shown if v.name.startswith("p_n (m)"))
    (window,) = arrow(p_n.properties["VisibleTimeRanges"].ranges)
    assert window["timeline"] == record.TIMELINE
    assert window["range"] == {"start": -3_000_000_000, "end": 1_000_000_000}
    (axis,) = arrow(p_n.properties["TimeAxis"].view_range)
    assert axis["end"] == 1_000_000_000
    assert (-3e9 - axis["start"]) / (1e9 - axis["start"]) == pytest.approx(views.LEGEND_STRIP, abs=1e-6)
    legend = p_n.properties["PlotLegend"]
    assert arrow(legend.visible) == [True]
    assert arrow(legend.corner) == arrow(rrb.components.Corner2DBatch("LeftTop"))
    nees = next(v for v in shown if v.name.startswith("log10 NEES"))
    (axis,) = arrow(nees.properties["TimeAxis"].view_range)
    assert axis["start"] < 0 and axis["end"] > 20e9  # the legend's strip before t = 0, the last label after 20 s


def test_a_filter_written_twice_is_refused(tmp_path):
    t, truth, x, P, std, nees, nis, _ = synthetic_trial(n=5)
    rec = record.Recording(tmp_path / "r.rrd", recording_id="test")
    record.write_estimate(rec, "ukf", t[1:], x, P, truth[1:], nees, nis)
    with pytest.raises(ValueError, match="ukf"):
        record.write_estimate(rec, "ukf", t[1:], x, P, truth[1:], nees, nis)
    rec.abandon()


def test_an_abandoned_recording_leaves_no_file_and_the_earlier_one_untouched(tmp_path):
    fresh = tmp_path / "fresh.rrd"
    t, truth, *_ = synthetic_trial(n=5)
    rec = record.Recording(fresh, recording_id="test")
    record.write_truth(rec, t, truth)
    rec.abandon()
    assert list(tmp_path.iterdir()) == []

    earlier = tmp_path / "earlier.rrd"
    earlier.write_bytes(b"an earlier recording")
    rec = record.Recording(earlier, recording_id="test")
    record.write_truth(rec, t, truth)
    rec.abandon()
    assert earlier.read_bytes() == b"an earlier recording" and list(tmp_path.iterdir()) == [earlier]


def test_closed_loop_each_estimate_is_drawn_against_its_own_vehicle_and_its_reference(tmp_path):
    from quadsim.config import CONFIG_DIR
    from quadsim.loading import load_scenario
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_filter_params
    from quadsim.run import write_recording

    config = load_scenario(CONFIG_DIR / "figure8_mil_moderate.yaml")
    params = default_filter_params(config)
    result = run_trial(config, seed=0, duration_s=0.5, filters={"ekf": params, "ukf": params})
    path = write_recording(tmp_path / "closed.rrd", result)
    series = record.read_scalars(path)
    own = result.flights["ukf"].truth
    for i, state in enumerate(STATE_NAMES):
        np.testing.assert_array_equal(series[f"/flight/ukf/{state}"][1], own.state[:, i])
    assert not np.array_equal(series["/flight/ukf/p_n"][1], series["/truth/p_n"][1])  # /truth: the EKF's vehicle
    np.testing.assert_array_equal(series["/flight/ukf/measurement/h"][1], result.flights["ukf"].sensors["position"].z[:, 1])
    entities = set(series) | {c.entity_path for c in rr.chunk.RrdReader(str(path)).stream()}
    assert {"/world/flight/ukf/reference/path", "/world/flight/ukf/reference/setpoint"} <= entities
    layout = dict(expressions(views.blueprint(filters=("ekf", "ukf"), wind=True, duration_s=0.5,
                                              flights=("ekf", "ukf")).root_container))
    for view, contents in layout.items():
        for expression in contents:
            if not expression.startswith("- "):
                assert any(matches(expression, e) for e in entities), (view.name, expression)
    for state, title in (("p_n", "p_n (m), 4 s window"), ("theta", "theta (rad)")):
        shown = next(c for v, c in layout.items() if v.name == title)
        assert f"/truth/{state}" not in shown and {f"/flight/ekf/{state}", f"/flight/ukf/{state}"} <= set(shown)
    p_n = next(c for v, c in layout.items() if v.name == "p_n (m), 4 s window")
    assert "/flight/ukf/measurement/p_n" in p_n and "/measurement/p_n" not in p_n
    (scene,) = [v for v in layout if isinstance(v, rrb.Spatial3DView)]
    assert "- /world/truth/**" in layout[scene]  # the first vehicle once, as its flight
    assert arrow(scene.properties["EyeControls3D"].tracking_entity) == ["/world/flight/ekf/body/frame"]
