"""The compiled physics substeps (``quadsim.world.substeps``) fly the Python loop's flight bit for bit: the
truth, the applied drag and every sensor reading, with sensors sampling inside the control steps, the averaging
IMU, a centre-of-pressure offset and a streamed wind's chunk boundaries."""

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR
from quadsim.experiment.loop import fly_one
from quadsim.loading import load_scenario
from quadsim.registry import CONTROLLERS
from quadsim.world import substeps

pytestmark = pytest.mark.skipif(not substeps.AVAILABLE, reason="numba or MuJoCo's shared library is absent")

STREAMED_PX4 = """
name: substeps_px4
initial_state: {h: 30.0}
wind: {model: von_karman, altitude_m: 10.0, w20_mps: 40.0, generation: streamed, cop_offset_m: 0.05}
sensors: px4_like
"""


def assert_same_flight(flown, reference):
    """Two flights' truths (status and when, states, applied drag) and every sensor's readings, bit for bit."""
    (t1, r1), (t0, r0) = flown, reference
    assert (t1.status, t1.event_time_s, t1.status_detail) == (t0.status, t0.event_time_s, t0.status_detail)
    np.testing.assert_array_equal(t1.state, t0.state)
    np.testing.assert_array_equal(t1.wind_force, t0.wind_force)
    assert r1.keys() == r0.keys() and r1
    for name in r0:
        np.testing.assert_array_equal(r1[name].z, r0[name].z)
        np.testing.assert_array_equal(r1[name].time_s, r0[name].time_s)


def flight(config, duration_s, compiled, monkeypatch):
    """The flight with its substeps compiled (however short) or in the Python loop; how many compiled runs it
    flew."""
    runs = []
    kernel = substeps.fly_drag_span

    def counted(*args):
        runs.append(args[9])
        return kernel(*args)

    with monkeypatch.context() as m:
        m.setattr(substeps, "AVAILABLE", compiled)
        m.setattr(substeps, "WORTH_COMPILING_STEPS", 0)
        m.setattr(substeps, "fly_drag_span", counted)
        truth, readings = fly_one(config, CONTROLLERS["open_loop"](config), seed=4, duration_s=duration_s)
    return truth, readings, len(runs)


@pytest.mark.parametrize("source", ["paper", "streamed_px4"])
def test_compiled_substeps_fly_the_python_loops_flight(source, tmp_path, monkeypatch):
    if source == "paper":
        config, duration = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"), 3.0
    else:
        path = tmp_path / "streamed.yaml"
        path.write_text(STREAMED_PX4)
        config, duration = load_scenario(path), 12.0  # past the first of the wind's chunks (about 10 s)
    (t1, r1, compiled_runs), (t0, r0, python_runs) = (flight(config, duration, c, monkeypatch) for c in (True, False))
    assert compiled_runs >= len(t1.command) and python_runs == 0
    assert len(t1.state) > 1
    assert_same_flight((t1, r1), (t0, r0))


def test_the_constraint_pipeline_is_skipped_only_where_it_finds_nothing(tmp_path, monkeypatch):
    """The shipped vehicle has nothing to constrain, so its model skips the constraint pipeline; flown with the
    pipeline on, the flight is the same bit for bit (the ground is the h = 0 check, never a contact)."""
    import mujoco

    from quadsim.world import truth

    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    model = truth.build_model(config.vehicle, config.timing.physics_step_s)
    assert truth.constraint_free(model) and model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    fast = fly_one(config, CONTROLLERS["open_loop"](config), seed=2, duration_s=2.0)[0]  # (not compiled: short)
    built = truth.build_model

    def with_constraints(*args, **kwargs):
        model = built(*args, **kwargs)
        model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        return model

    monkeypatch.setattr(truth, "build_model", with_constraints)
    full = fly_one(config, CONTROLLERS["open_loop"](config), seed=2, duration_s=2.0)[0]
    np.testing.assert_array_equal(fast.state, full.state)
    # a geom that can collide brings the pipeline back
    spec = mujoco.MjSpec.from_string("<mujoco><worldbody><geom type='plane' size='1 1 1'/><body pos='0 0 1'>"
                                     "<freejoint/><geom size='0.1'/></body></worldbody></mujoco>")
    assert not truth.constraint_free(spec.compile())


def test_only_a_flight_long_enough_flies_compiled_until_the_loop_is_loaded(monkeypatch):
    for loaded in (False, True):
        monkeypatch.setattr(substeps, "loaded", lambda: loaded)
        assert substeps.worth_compiling(substeps.WORTH_COMPILING_STEPS)
        assert substeps.worth_compiling(substeps.WORTH_COMPILING_STEPS - 1) == loaded


def test_each_vehicle_of_a_population_flies_its_own_world_compiled(monkeypatch):
    """Vehicles side by side share one hook's wind, each its own world: compiled, each flies what the Python loop
    flies it (a sibling that pushed another vehicle's world would not)."""
    from quadsim.experiment.loop import fly
    from quadsim.experiment.vehicles import population

    config = load_scenario(CONFIG_DIR / "hold_mil_severe.yaml")
    n = 150
    flown = {}
    for compiled in (True, False):
        with monkeypatch.context() as m:
            m.setattr(substeps, "AVAILABLE", compiled)
            m.setattr(substeps, "WORTH_COMPILING_STEPS", 0)
            vehicles = population(config, 5, n, 3)
            assert all(v.hook.compiled == compiled for v in vehicles)
            controllers = [CONTROLLERS["open_loop"](config) for _ in vehicles]
            flights = fly(vehicles, controllers, dt_s=config.timing.control_step_s)
            flown[compiled] = [truth.state for truth, _ in flights]
    for fast, reference in zip(flown[True], flown[False]):
        np.testing.assert_array_equal(fast, reference)


@pytest.mark.parametrize(("height_m", "duration_s"), [(4.0, 4.0), (200.0, 10.5)], ids=["landing", "chunks"])
def test_a_fleet_flies_each_vehicle_of_a_population_as_it_flies_alone(height_m, duration_s, tmp_path, monkeypatch):
    """Vehicles of several seeds flown side by side in one compiled call per run of physics steps
    (``quadsim.experiment.vehicles.Fleet``) fly what each flies on its own: the truth, its status and when, the drag
    and every sensor reading, with sensors sampling inside the control steps; vehicles reaching the ground one after
    another while the others fly on, and flights across the streamed wind's first chunk boundary."""
    from quadsim.control.open_loop import Schedule
    from quadsim.experiment import vehicles as flown_vehicles
    from quadsim.experiment.loop import fly
    from quadsim.world import fleet

    path = tmp_path / "streamed.yaml"
    path.write_text(STREAMED_PX4.replace("h: 30.0", f"h: {height_m}"))
    config = load_scenario(path)
    seeds, n = [0, 1, 2], config.timing.n_control_steps(duration_s)
    hover_n = config.vehicle.mass_kg * config.vehicle.gravity_mps2

    def rocking(t_s, k):  # hover thrust, the rotors pitching the vehicle to and fro
        return np.array([hover_n, 0.05 * np.sin(4.0 * t_s)])

    monkeypatch.setattr(substeps, "WORTH_COMPILING_STEPS", 0)
    runs = []
    kernel = fleet._fly
    monkeypatch.setattr(fleet, "_fly", lambda *args: runs.append(args[5]) or kernel(*args))
    flown = {}
    for together in (True, False):
        with monkeypatch.context() as m:
            if not together:
                m.setattr(flown_vehicles.Fleet, "of", classmethod(lambda cls, vehicles: None))
            vehicles = flown_vehicles.seed_population(config, seeds, n)
            flown[together] = fly(vehicles, [Schedule(rocking, config.timing.control_step_s) for _ in seeds],
                                  dt_s=config.timing.control_step_s)
    longest = max(truth.n_steps for truth, _ in flown[True])
    assert sum(runs) >= longest * config.timing.substeps  # every physics step, all in the fleet
    ends = [truth.event_time_s for truth, _ in flown[True]]
    if height_m < 10:  # one after another
        assert all(t is not None for t in ends) and len(set(ends)) == len(seeds)
    else:
        assert longest == n and all(t is None for t in ends)
    for fast, reference in zip(flown[True], flown[False]):
        assert_same_flight(fast, reference)
