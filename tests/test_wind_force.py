"""Wind enters MuJoCo as drag where it is claimed to (quadsim.world.aero; docs/reference.md, "Wind as a force"),
and a gust model added through the registry drives the truth with nothing but its registration."""

import dataclasses

import numpy as np
import pytest

from estimators import model
from quadsim.config import CONFIG_DIR, InitialState
from quadsim.loading import load_scenario
from quadsim.registry import GUST_MODELS
from quadsim.world.truth import TruthWorld
from quadsim.experiment.loop import simulate_truth
from quadsim.filters import model_params
from quadsim.wind import gust_model
from quadsim.world.aero import WindForce, drag_force, drag_xz, gust_to_world_wind

RHO = 1.225
CDA = np.array([0.05, 0.1])


def test_gust_to_world_wind_signs():
    gusts = np.array([[3.0, 2.0], [-1.0, -4.0]])  # [u_g along +p_n, w_g positive down]
    np.testing.assert_array_equal(gust_to_world_wind(gusts), [[3.0, -2.0], [-1.0, 4.0]])
    np.testing.assert_array_equal(gust_to_world_wind(gusts, mean_wind_x_mps=10.0), [[13.0, -2.0], [9.0, 4.0]])


def test_zero_air_relative_velocity_gives_zero_force():
    assert drag_xz(3.0, -2.0, 3.0, -2.0, RHO, 0.05, 0.1) == (0.0, 0.0)
    np.testing.assert_array_equal(drag_force(np.zeros((3, 2)), RHO, CDA), np.zeros((3, 2)))


def test_drag_opposes_air_relative_velocity_with_quadratic_magnitude():
    rng = np.random.default_rng(1)
    v_air = rng.normal(0, 20, size=(1000, 2))
    f = drag_force(v_air, RHO, CDA)
    assert np.all(np.sign(f) == -np.sign(v_air))
    np.testing.assert_allclose(np.abs(f), 0.5 * RHO * CDA * v_air**2, rtol=1e-14)
    rng = np.random.default_rng(0)
    for _ in range(20):
        v, wind = rng.normal(scale=10, size=2), rng.normal(scale=10, size=2)
        fx, fz = drag_xz(v[0], v[1], wind[0], wind[1], RHO, 0.05, 0.1)
        v_air = v - wind
        assert np.sign(fx) == -np.sign(v_air[0]) and np.sign(fz) == -np.sign(v_air[1])
        assert abs(fx) == pytest.approx(0.5 * RHO * 0.05 * v_air[0] ** 2)
        assert abs(fz) == pytest.approx(0.5 * RHO * 0.1 * v_air[1] ** 2)
    # 70 m/s head wind on a vehicle at rest: 1/2 * 1.225 * 0.05 * 70^2 = 150.06 N towards +x (downwind).
    fx, fz = drag_xz(0.0, 0.0, 70.0, 0.0, RHO, 0.05, 0.1)
    assert fx == pytest.approx(150.0625, rel=1e-12) and fz == 0.0


def test_downdraft_pushes_vehicle_down():
    # w_g > 0 is a downward gust; world z is up, so the drag on a vehicle at rest points to -z.
    wind_x, wind_z = gust_to_world_wind(np.array([0.0, 5.0]))
    _, fz = drag_xz(0.0, 0.0, wind_x, wind_z, RHO, 0.05, 0.1)
    assert fz < 0.0


def test_scalar_and_vector_drag_agree():
    rng = np.random.default_rng(2)
    v = rng.normal(0, 10, size=(200, 2))
    w = rng.normal(0, 10, size=(200, 2))
    f_vec = drag_force(v - w, RHO, CDA)
    f_sca = np.array([drag_xz(*vi, *wi, RHO, *CDA) for vi, wi in zip(v.tolist(), w.tolist())])
    np.testing.assert_array_equal(f_sca, f_vec)  # the same equation in the same float operations


def test_drag_xz_by_hand():
    # v_air = (1 - 0.5, 2 - (-1)) = (0.5, 3) m/s: F = -1/2 rho CdA |v_air| v_air per axis, against v_air.
    expected = (-0.5 * RHO * 0.05 * 0.25, -0.5 * RHO * 0.1 * 9.0)
    assert drag_xz(1.0, 2.0, 0.5, -1.0, RHO, 0.05, 0.1) == pytest.approx(expected, rel=1e-15)
    # the physics hook passes MuJoCo's qvel entries (numpy float64): same numbers
    args = [np.float64(v) for v in (1.0, 2.0, 0.5, -1.0)]
    assert drag_xz(*args, RHO, 0.05, 0.1) == pytest.approx(expected, rel=1e-15)


def test_wind_forced_mujoco_matches_analytic_model_plus_drag():
    """The drag, computed from the analytic state, added as an extra acceleration: MuJoCo agrees within 1e-6."""
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    config = dataclasses.replace(config, initial_state=InitialState(h=10.0, u=1.0, w=-0.5, theta=0.15, q=0.2),
                                 wind=dataclasses.replace(config.wind, cop_offset_m=0.05))
    world = TruthWorld(config.vehicle, config.timing)
    world.reset(config.initial_state.as_array())
    n_control = 200  # 2 s
    rng = np.random.default_rng(5)
    gust = gust_model(config.wind).generate(n_control * world.substeps, config.timing.physics_step_s, rng)
    wind_xz = gust_to_world_wind(gust)
    w = config.wind
    hook = WindForce(world, wind_xz, air_density_kgpm3=w.air_density_kgpm3, cda_x_m2=w.cda_x_m2,
                     cda_z_m2=w.cda_z_m2, cop_offset_m=w.cop_offset_m)
    params = model_params(config)
    command = np.array([params.mass_kg * params.gravity_mps2, 0.003])
    x = config.initial_state.as_array()
    dt = config.timing.physics_step_s
    m, J = params.mass_kg, params.pitch_inertia_kgm2
    for k in range(n_control):
        world.step(command, hook)
        for j in range(world.substeps):
            i = k * world.substeps + j
            # Drag from the analytic state's world velocity, held over the physics step like xfrc_applied.
            vx, vz = model.f(x, command, params)[:2]
            fx, fz = drag_xz(vx, vz, wind_xz[i, 0], wind_xz[i, 1], w.air_density_kgpm3, w.cda_x_m2, w.cda_z_m2)
            theta = x[4]
            # Nose-up moment (about -y) of drag at r = d (-sin theta, 0, cos theta): a push along +x above the
            # centre of mass pitches the nose down.
            moment = -w.cop_offset_m * (np.cos(theta) * fx + np.sin(theta) * fz)

            def f_wind(xs):
                s, c = np.sin(xs[4]), np.cos(xs[4])
                extra = np.array([0, 0, (fx * c + fz * s) / m, (fx * s - fz * c) / m, 0, moment / J])
                return model.f(xs, command, params) + extra

            k1 = f_wind(x)
            k2 = f_wind(x + 0.5 * dt * k1)
            k3 = f_wind(x + 0.5 * dt * k2)
            k4 = f_wind(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        np.testing.assert_allclose(world.state(), x, rtol=0, atol=1e-6)
    assert np.abs(hook.force_xz).max() > 1.0  # the wind did push


def test_paper_scenario_pushes_the_vehicle_off_its_hover_point():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    truth = simulate_truth(config, seed=5, duration_s=10.0)  # seed 5 stays airborne (seed 0 lands at 7.1 s)
    assert truth.status.value == "complete"
    displacement = np.abs(truth.state[:, :2] - truth.state[0, :2]).max(axis=0)
    assert displacement[0] > 1.0 and displacement[1] > 0.5  # metres, in 10 s of Category 5 gusts
    assert truth.gust.shape == (1001, 2) and truth.wind_force.shape == (1000, 2)


def test_same_seed_same_wind_other_seed_differs():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    a = simulate_truth(config, seed=4, duration_s=1.0)
    b = simulate_truth(config, seed=4, duration_s=1.0)
    c = simulate_truth(config, seed=5, duration_s=1.0)
    np.testing.assert_array_equal(a.state, b.state)
    assert not np.array_equal(a.gust, c.gust)


@pytest.mark.parametrize("wind, key", [
    ({"model": "von_karman", "w20_mps": 70.0, "airspeed_mps": 0.0}, "wind.airspeed_mps"),
    ({"model": "von_karman", "w20_mps": -1.0}, "wind.w20_mps"),
    ({"model": "von_karman", "w20_mps": 70.0, "altitude_m": 500.0}, "wind.altitude_m"),
    ({"model": "dryden", "sigma_u_mps": -1.0, "sigma_w_mps": 1.0, "length_u_m": 10.0, "length_w_m": 5.0,
      "airspeed_mps": 10.0}, "wind.sigma_u_mps"),
    ({"model": "paper", "w20_mps": 70.0, "paper_zeta": 0.0}, "wind.paper_zeta"),
    ({"model": "hurricane"}, "wind.model"),
])
def test_bad_wind_parameters_name_their_key(tmp_path, wind, key):
    import yaml

    from quadsim.config import ConfigError

    path = tmp_path / "wind.yaml"
    path.write_text(yaml.safe_dump({"wind": wind}))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


def test_recording_holds_wind_series(tmp_path):
    import subprocess
    import sys

    from quadsim.experiment.record import read_scalars

    out = tmp_path / "wind.rrd"
    result = subprocess.run([sys.executable, "-m", "quadsim.run", "--filter", "none", "--duration", "2",
                             "--out", str(out), "--no-progress"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    series = read_scalars(out)
    # the run's defaults: the paper's scenario, seed 0; the recording must hold exactly that trial's wind
    truth = simulate_truth(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"), seed=0, duration_s=2.0)
    steps = np.arange(201) * 0.01
    for entity, values, t in (("/wind/u_g", truth.gust[:, 0], steps), ("/wind/w_g", truth.gust[:, 1], steps),
                              ("/wind/force/x", truth.wind_force[:, 0], steps[:-1]),  # mean over each step,
                              ("/wind/force/z", truth.wind_force[:, 1], steps[:-1])):  # at the step's start
        np.testing.assert_allclose(series[entity][0], t, rtol=0, atol=1e-9, err_msg=entity)
        np.testing.assert_array_equal(series[entity][1], values, err_msg=entity)
    assert np.std(series["/wind/u_g"][1]) > 1.0  # hurricane gusts, m/s


class SteadyGust:
    """A test gust model: a constant head wind u_g along +p_n, no vertical gust."""

    def __init__(self, u_g_mps: float):
        self.u_g_mps = u_g_mps

    def generate(self, n_steps, dt_s, rng, *, n_records=None):
        shape = (n_steps, 2) if n_records is None else (n_records, n_steps, 2)
        gusts = np.zeros(shape)
        gusts[..., 0] = self.u_g_mps
        return gusts

    def stationary_std(self):
        return np.zeros(2)


@pytest.fixture
def steady_gust_model():
    """Registers "test_steady_gust" (u_g = W20 / 14) the way a plug-in module does, and removes it afterwards."""
    name = "test_steady_gust"

    @GUST_MODELS.register(name)
    def steady(wind_config):
        return SteadyGust(wind_config.w20_mps / 14.0)

    try:
        yield name
    finally:
        GUST_MODELS._entries.pop(name, None)
    assert name not in GUST_MODELS


def test_a_registered_gust_model_drives_the_truth(tmp_path, steady_gust_model):
    """One registration makes a new model usable from a scenario file; a steady u_g of 5 m/s must push the vehicle
    exactly as a 5 m/s mean wind in calm air does (the wind velocity is mean + u_g either way)."""
    import yaml

    path = tmp_path / "steady.yaml"
    path.write_text(yaml.safe_dump({"wind": {"model": steady_gust_model, "altitude_m": 10.0, "w20_mps": 70.0}}))
    config = load_scenario(path)
    steady = simulate_truth(config, seed=0, duration_s=1.0)
    calm = dataclasses.replace(config, wind=dataclasses.replace(config.wind, model="none", mean_wind_mps=5.0))
    mean_wind = simulate_truth(calm, seed=0, duration_s=1.0)
    np.testing.assert_array_equal(steady.gust, np.tile([5.0, 0.0], (101, 1)))
    np.testing.assert_array_equal(steady.state, mean_wind.state)
    np.testing.assert_array_equal(steady.wind_force, mean_wind.wind_force)
    assert steady.state[-1, 0] - steady.state[0, 0] > 0.1  # 5 m/s along +p_n blows the vehicle that way, m in 1 s
