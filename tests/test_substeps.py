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


def flight(config, duration_s, compiled, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(substeps, "AVAILABLE", compiled)
        truth, readings = fly_one(config, CONTROLLERS["open_loop"](config), seed=4, duration_s=duration_s)
    return truth, readings


@pytest.mark.parametrize("source", ["paper", "streamed_px4"])
def test_compiled_substeps_fly_the_python_loops_flight(source, tmp_path, monkeypatch):
    if source == "paper":
        config, duration = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"), 3.0
    else:
        path = tmp_path / "streamed.yaml"
        path.write_text(STREAMED_PX4)
        config, duration = load_scenario(path), 12.0  # past the first of the wind's chunks (about 10 s)
    (t1, r1), (t0, r0) = (flight(config, duration, c, monkeypatch) for c in (True, False))
    assert t1.status == t0.status and len(t1.state) == len(t0.state) > 1
    np.testing.assert_array_equal(t1.state, t0.state)
    np.testing.assert_array_equal(t1.wind_force, t0.wind_force)
    assert r1.keys() == r0.keys() and r1
    for name in r0:
        np.testing.assert_array_equal(r1[name].z, r0[name].z)
        np.testing.assert_array_equal(r1[name].time_s, r0[name].time_s)
