"""The sensors of the truth world: their noise, their clocks, their delays and their dropouts.

Statistical checks use fixed seeds and say their confidence: a noise variance must fall in the two-sided 99.9 %
chi-square interval of its sample, a dropout count in the 99.9 % binomial interval; the Allan deviation slopes have
a tolerance of 0.1, over three times the spread of the slope estimate at these lengths (its standard deviation over
seeds 0-19: 0.0005 on the white side, 0.028 on the random-walk side), and the levels 5 % (white, seen within 0.3 %)
and 15 % (random walk, seen within 7.5 %).
"""

import contextlib
import dataclasses
import math
import types

import numpy as np
import pytest
from scipy import stats

from estimators.measurement import LinearMeasurement
from quadsim.config import (CONFIG_DIR, SENSOR_BOUNDS, SENSOR_PRESETS, ConfigError, PositionConfig, ScenarioConfig,
                            SensorConfig, build, with_sensor_preset)
from quadsim.loading import load_scenario
from quadsim.control.open_loop import Schedule
from quadsim.experiment.loop import fly_one
from quadsim.registry import CONTROLLERS, SENSORS
from quadsim.seeding import stream
from quadsim.wind import gust_model
from quadsim.world.aero import WindForce, gust_to_world_wind
from quadsim.world.sensors import (BarometerSensor, GnssSensor, ImuSensor, NoiseSource, PositionSensor,
                                   sample_steps)
from quadsim.world.truth import TruthWorld

HOVER = load_scenario(CONFIG_DIR / "paper_hover.yaml")
HURRICANE = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
SEVERE = load_scenario(CONFIG_DIR / "mil_severe.yaml")
CONFIDENCE = 0.999


def with_sensors(config, **sensors):
    return dataclasses.replace(config, sensors=SensorConfig(**sensors))


@contextlib.contextmanager
def carrying(config, *sensors):
    """``config`` carrying the paper's position fix and ``sensors`` (instances, registered for the test)."""
    for s in sensors:
        SENSORS.register(s.name, types.SimpleNamespace(from_config=lambda config, s=s: s))
    try:
        yield dataclasses.replace(config, sensors=SensorConfig(names=("position", *(s.name for s in sensors))))
    finally:
        for s in sensors:
            del SENSORS._entries[s.name]


def hover(config, duration_s, *, seed=0):
    return fly_one(config, CONTROLLERS["open_loop"](config), seed=seed, duration_s=duration_s)


def chi2_interval(dof):
    return stats.chi2.ppf((1 - CONFIDENCE) / 2, dof), stats.chi2.ppf((1 + CONFIDENCE) / 2, dof)


def assert_std(noise, std):
    """Zero-mean noise (n, m) with standard deviation ``std`` (m,): sum z^2 / std^2 ~ chi2(n) per axis."""
    low, high = chi2_interval(len(noise))
    for axis, s in enumerate(std):
        statistic = float(np.sum(noise[:, axis] ** 2) / s**2)
        assert low < statistic < high, (axis, statistic / len(noise), low / len(noise), high / len(noise))


# --- noise ------------------------------------------------------------------------------------------------------


NO_WALK = {"barometer": BarometerSensor(std_m=0.3, bias_walk_m_per_rts=0.0),
           "imu": ImuSensor(accel_bias_walk_mps3_per_rthz=0.0, gyro_bias_walk_rps2_per_rthz=0.0)}


@pytest.mark.parametrize("sensor, std", [
    (PositionSensor(std_m=0.3, std_h_m=0.7), (0.3, 0.7)),
    (GnssSensor(), (0.5, 1.0)),
    (NO_WALK["barometer"], (0.3,)),
    # density times sqrt(rate): 6.87e-4 * sqrt(250) = 1.086e-2 m/s^2, 4.89e-5 * sqrt(250) = 7.73e-4 rad/s
    (NO_WALK["imu"], (6.87e-4 * math.sqrt(250), 6.87e-4 * math.sqrt(250), 4.89e-5 * math.sqrt(250))),
])
def test_white_noise_has_the_configured_std(sensor, std):
    noise = sensor.noise_source(np.random.default_rng(3)).take(5000)
    assert_std(noise, std)
    np.testing.assert_allclose(np.diag(sensor.R), np.square(std), rtol=1e-12)


def test_position_fix_errors_in_flight_have_the_configured_std():
    # px4_like's GNSS in calm air over 40 s: 399 fixes, 0.5 m and 1 m, against the truth at their sample times
    truth, records = hover(with_sensors(HOVER, preset="px4_like"), 40.0, seed=4)
    gnss = records["gnss"]
    at = np.rint(gnss.time_s / HOVER.timing.control_step_s).astype(int)
    assert len(gnss.z) == 399
    assert_std(gnss.z - truth.state[at, :2], (0.5, 1.0))


def allan_deviation(rate, tau0_s, clusters):
    """Overlapping Allan deviation of the rate samples ``rate`` (R, n) at cluster sizes ``clusters``, averaged over
    the R records."""
    theta = np.concatenate([np.zeros((len(rate), 1)), np.cumsum(rate, axis=1) * tau0_s], axis=1)
    out = []
    for m in clusters:
        d = theta[:, 2 * m:] - 2 * theta[:, m:-m] + theta[:, : -2 * m]
        out.append(math.sqrt(np.mean(d**2) / (2 * (m * tau0_s) ** 2)))
    return np.array(out)


def allan_slopes(seed):
    # a gyro axis at 100 Hz with white noise N = 1e-3 rad/s/sqrt(Hz) and a bias random walk K = 1e-3 rad/s^2/sqrt(Hz):
    # sigma(tau)^2 = N^2 / tau + K^2 tau / 3, the two meet at tau = sqrt(3) N / K = 1.7 s
    N, K, tau0 = 1e-3, 1e-3, 0.01
    source = NoiseSource(np.random.default_rng(seed), [N / math.sqrt(tau0)] * 48, dt_s=tau0, bias_walk=[K] * 48)
    rate = source.take(2**16).T  # 48 records of 655 s
    short, long = np.array([1, 2, 4, 10]), np.array([2000, 3000, 5000, 8000])
    adev_short, adev_long = allan_deviation(rate, tau0, short), allan_deviation(rate, tau0, long)
    slope_short = np.polyfit(np.log(short * tau0), np.log(adev_short), 1)[0]
    slope_long = np.polyfit(np.log(long * tau0), np.log(adev_long), 1)[0]
    return (slope_short, slope_long, adev_short * np.sqrt(short * tau0) / N,
            adev_long * np.sqrt(3 / (long * tau0)) / K)


def test_allan_deviation_slopes_are_white_noise_then_the_bias_random_walk():
    slope_short, slope_long, white_level, walk_level = allan_slopes(seed=7)
    assert abs(slope_short + 0.5) < 0.1, slope_short
    assert abs(slope_long - 0.5) < 0.1, slope_long
    # and the levels: N / sqrt(tau) and K sqrt(tau / 3), the densities as configured
    np.testing.assert_allclose(white_level, 1.0, rtol=0.05)
    np.testing.assert_allclose(walk_level, 1.0, rtol=0.15)


def test_gauss_markov_bias_settles_at_its_stationary_std():
    # b' = -b / tau + K w: stationary std K sqrt(tau / 2) = 0.01 * sqrt(0.5) for tau = 1 s; 4000 records started at 0,
    # read after 20 tau (exp(-40) of the start left): their variance in the 99.9 % chi-square interval of 4000 samples
    K, tau = 0.01, 1.0
    source = NoiseSource(np.random.default_rng(11), np.zeros(4000), dt_s=0.05, bias_walk=np.full(4000, K),
                         bias_tau_s=tau)
    b = source.take(400)[-1]
    assert_std(b[:, None], [K * math.sqrt(tau / 2)])


def test_a_chunked_noise_stream_is_the_whole_stream():
    a = NoiseSource(np.random.default_rng(2), [0.1, 0.2], dt_s=0.01, bias_walk=[0.3, 0.4], bias_std=[1.0, 2.0])
    b = NoiseSource(np.random.default_rng(2), [0.1, 0.2], dt_s=0.01, bias_walk=[0.3, 0.4], bias_std=[1.0, 2.0])
    np.testing.assert_allclose(np.concatenate([a.take(300), a.take(1), a.take(99)]), b.take(400), rtol=0, atol=1e-12)


def test_the_paper_position_fix_draws_its_stream_as_it_always_did():
    truth, records = hover(HURRICANE, 2.0, seed=5)
    fix = records["position"]
    n = truth.n_steps
    expected = truth.state[1:, :2] + 0.1 * stream(5, "sensor").standard_normal((n, 2))
    np.testing.assert_array_equal(fix.z, expected)
    np.testing.assert_array_equal(fix.step, np.arange(n))
    np.testing.assert_array_equal(fix.time_s, truth.time_s[1:])


# --- the IMU ------------------------------------------------------------------------------------------------------


def specific_force(state, thrust_n, drag_xz, mass_kg):
    """``[f_x, f_z]`` from the truth: (thrust along body -z plus the drag) / m, in the body frame (z down)."""
    theta = state[4]
    s, c = math.sin(theta), math.cos(theta)
    fx_w = (-thrust_n * s + drag_xz[0]) / mass_kg  # thrust points along MuJoCo's body z: (-sin, cos) in world x-z
    fz_w = (thrust_n * c + drag_xz[1]) / mass_kg
    return np.array([fx_w * c + fz_w * s, fx_w * s - fz_w * c])  # onto body x (cos, sin) and body z (sin, -cos)


@pytest.mark.parametrize("windy", [False, True])
def test_noise_free_accelerometer_is_the_specific_force_and_the_gyro_the_pitch_rate(windy):
    config = SEVERE if windy else HOVER
    world = TruthWorld(config.vehicle, config.timing)
    world.reset(np.array([0.0, 10.0, 1.0, -0.5, 0.1, 0.2]))
    n, substeps = 100, world.substeps
    hook = None
    if windy:
        gust = gust_model(config.wind).generate(n * substeps + 1, config.timing.physics_step_s, stream(1, "wind"))
        # a centre of pressure above the centre of mass: the drag pitches the vehicle as well
        hook = WindForce(world, gust_to_world_wind(gust), air_density_kgpm3=1.225, cda_x_m2=0.05, cda_z_m2=0.1,
                         cop_offset_m=0.05)
    rng = np.random.default_rng(0)
    got = []
    for k in range(n):
        command = np.array([rng.uniform(10.0, 20.0), rng.uniform(-0.1, 0.1)])
        thrust = float(sum(np.clip(world.rotor_thrusts(*command), 0.0, config.vehicle.max_rotor_thrust_n)))

        def at(j, thrust=thrust):
            got.append((j, world.state(), thrust, world.imu()))

        world.step(command, hook, stops=[k * substeps + 4, k * substeps + 8], at=at)
    assert len(got) == 2 * n
    for j, state, thrust, imu in got:
        drag = hook.force_xz[j - 1] if windy else (0.0, 0.0)  # the drag held over the physics step ending at j
        np.testing.assert_allclose(imu[:2], specific_force(state, thrust, drag, config.vehicle.mass_kg),
                                   rtol=0, atol=1e-6)
        assert abs(imu[2] - state[5]) < 1e-12
    if windy:
        assert np.ptp([g[1][4] for g in got]) > 1e-3  # the pitch moved: the rotation into the body frame is tested


def test_averaging_imu_reads_the_mean_specific_force_over_its_interval():
    # An averaging IMU (the default) reads the mean of MuJoCo's accelerometer and gyro over the physics steps since
    # its last reading, each as the step computed it at its start under its own drag: here one reading per control
    # step of 10 physics steps, in severe gusts, against the truth's specific force at each of those steps.
    config = SEVERE
    world = TruthWorld(config.vehicle, config.timing)
    world.averaging_imu = True
    world.reset(np.array([0.0, 10.0, 1.0, -0.5, 0.1, 0.2]))
    n, substeps = 30, world.substeps
    gust = gust_model(config.wind).generate(n * substeps + 1, config.timing.physics_step_s, stream(2, "wind"))
    hook = WindForce(world, gust_to_world_wind(gust), air_density_kgpm3=1.225, cda_x_m2=0.05, cda_z_m2=0.1,
                     cop_offset_m=0.05)
    rng = np.random.default_rng(1)
    for k in range(n):
        command = np.array([rng.uniform(10.0, 20.0), rng.uniform(-0.1, 0.1)])
        thrust = float(sum(np.clip(world.rotor_thrusts(*command), 0.0, config.vehicle.max_rotor_thrust_n)))
        states = [world.state()]  # at the start of each physics step of this control step
        world.step(command, hook, stops=range(k * substeps + 1, (k + 1) * substeps),
                   at=lambda j: states.append(world.state()))
        mean = world.imu_mean()
        steps = range(k * substeps, (k + 1) * substeps)
        expected = np.mean([specific_force(x, thrust, hook.force_xz[j], config.vehicle.mass_kg)
                            for x, j in zip(states, steps)], axis=0)
        np.testing.assert_allclose(mean[:2], expected, rtol=0, atol=1e-6)
        assert abs(mean[2] - np.mean([x[5] for x in states])) < 1e-12


def test_imu_in_flight_reads_the_command_of_the_step_that_ends_at_its_sample():
    # F alternates between two values each control step: a sample at a step's end must see that step's thrust (the
    # left limit), not the next one's, and the gyro the truth's q
    exact = dataclasses.replace(ImuSensor(accel_noise_mps2_per_rthz=0.0, gyro_noise_rps_per_rthz=0.0,
                                          accel_bias_walk_mps3_per_rthz=0.0, gyro_bias_walk_rps2_per_rthz=0.0,
                                          averaging=False),
                                name="exact_imu")
    with carrying(HOVER, exact) as config:
        m = config.vehicle.mass_kg
        schedule = Schedule(lambda t, k: np.array([12.0 if k % 2 else 17.0, 0.0]), config.timing.control_step_s)
        truth, records = fly_one(config, schedule, duration_s=1.0)
    imu = records["exact_imu"]
    np.testing.assert_allclose(imu.time_s, np.arange(1, 251) * 0.004, rtol=0, atol=1e-12)
    ends = np.flatnonzero(np.isclose(imu.time_s / 0.01, np.rint(imu.time_s / 0.01), rtol=0, atol=1e-9))
    assert len(ends) == 50  # every 20 ms
    k = np.rint(imu.time_s[ends] / 0.01).astype(int) - 1  # the control step ending at the sample
    np.testing.assert_allclose(imu.z[ends, 1], -truth.command[k, 0] / m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(imu.z[ends, 2], truth.state[k + 1, 5], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(imu.step, (np.rint(imu.time_s / 1e-3).astype(int) - 1) // 10)


def test_imu_readings_are_clipped_to_the_range():
    imu = ImuSensor(accel_range_mps2=5.0, gyro_range_rps=0.1)
    sample = types.SimpleNamespace(imu=np.array([7.0, -9.81, -0.3]))
    np.testing.assert_array_equal(imu.read(sample, np.zeros(3)), [5.0, -5.0, -0.1])


# --- clocks, latency, dropouts ---------------------------------------------------------------------------------


def test_every_sensor_samples_at_its_own_times():
    slow_baro = dataclasses.replace(BarometerSensor(rate_hz=40.0, std_m=0.0, bias_walk_m_per_rts=0.0),
                                    name="exact_barometer")  # every 25 ms: inside control steps
    with carrying(with_sensors(HOVER, preset="px4_like"), slow_baro) as config:
        config = dataclasses.replace(config, sensors=dataclasses.replace(
            config.sensors, names=("imu", "barometer", "gnss", "exact_barometer"), imu=SENSOR_PRESETS["px4_like"]["imu"],
            barometer=SENSOR_PRESETS["px4_like"]["barometer"], gnss=SENSOR_PRESETS["px4_like"]["gnss"]))
        schedule = Schedule(lambda t, k: np.array([14.0 + math.sin(3 * t), 0.02 * math.cos(5 * t)]), 0.01)
        truth, records = fly_one(config, schedule, duration_s=2.0)
        # the same flight on a 1 ms control grid (a zero-order hold of the same commands, so the same physics):
        # the truth at every physics step
        fine = dataclasses.replace(config, timing=dataclasses.replace(config.timing, control_step_s=0.001))
        fine_schedule = Schedule(lambda t, k: schedule.command((k // 10) * 0.01), 0.001)
        fine_truth, _ = fly_one(fine, fine_schedule, duration_s=2.0)
    np.testing.assert_array_equal(fine_truth.state[::10], truth.state)
    for name, rate, count in (("imu", 250, 500), ("barometer", 50, 100), ("exact_barometer", 40, 80)):
        rec = records[name]
        np.testing.assert_allclose(rec.time_s, np.arange(1, count + 1) / rate, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(rec.step, np.ceil(np.round(rec.time_s / 0.01, 9)).astype(int) - 1)
    gnss = records["gnss"]  # 10 Hz, 0.1 s late: the fix of 2.0 s would arrive after the flight
    np.testing.assert_allclose(gnss.time_s, np.arange(1, 20) / 10, rtol=0, atol=1e-12)
    # the 40 Hz barometer, noise-free, reads the altitude at its own instants, between control steps too
    at = np.rint(records["exact_barometer"].time_s / 0.001).astype(int)
    np.testing.assert_array_equal(records["exact_barometer"].z[:, 0], fine_truth.state[at, 1])
    assert (at % 10 != 0).any()


def test_sample_steps_round_an_odd_rate_to_the_physics_grid():
    steps = sample_steps(30.0, 1000, 0.001)  # 33.3 physics steps apart
    np.testing.assert_array_equal(steps[:4], [33, 67, 100, 133])
    assert len(steps) == 30 and steps[-1] == 1000


class Listener:
    """An estimator that keeps what reaches it."""

    estimate = None

    def __init__(self):
        self.seen = []

    def step(self, k, t_s, command, readings, truth=None):
        self.seen += [(k, t_s, *r) for r in readings]


def test_latency_delivers_at_the_first_control_step_ending_at_or_after_it():
    config = with_sensors(HOVER, gnss=dataclasses.replace(SENSOR_PRESETS["px4_like"]["gnss"], latency_s=0.035))
    listener = Listener()
    _, records = fly_one(config, CONTROLLERS["open_loop"](config), duration_s=3.0, estimator=listener)
    gnss = records["gnss"]
    # sampled at 0.1 s: 0.135 s, so after the step that ends at 0.14 s, step 13
    assert gnss.step[0] == 13 and abs(gnss.time_s[0] - 0.1) < 1e-12
    np.testing.assert_array_equal(gnss.step, np.arange(1, 30) * 10 + 3)
    seen = [(k, t_s, z, sample) for k, t_s, name, z, sample in listener.seen if name == "gnss"]
    assert [k for k, *_ in seen] == gnss.step.tolist()
    for (k, t_s, z, sample), zr, tr in zip(seen, gnss.z, gnss.time_s):
        assert t_s == pytest.approx((k + 1) * 0.01) and t_s >= sample + 0.035 - 1e-12 and t_s - 0.01 < sample + 0.035
        assert sample == tr and np.array_equal(z, zr)


def test_readings_of_one_step_arrive_oldest_first():
    listener = Listener()
    config = with_sensors(HOVER, preset="px4_like")
    fly_one(config, CONTROLLERS["open_loop"](config), duration_s=1.0, estimator=listener)
    by_step = {}
    for k, _, name, _, sample in listener.seen:
        by_step.setdefault(k, []).append((sample, name))
    for k, arrivals in by_step.items():
        assert [s for s, _ in arrivals] == sorted(s for s, _ in arrivals), k
    # the fix of 0.1 s, then the IMU's of 0.192, 0.196 and 0.2 s, and at 0.2 s the barometer after the IMU
    assert [n for _, n in by_step[19]] == ["gnss", "imu", "imu", "imu", "barometer"]


def test_dropouts_drop_about_the_configured_fraction():
    sensor = GnssSensor(dropout_probability=0.3)
    lost = sensor.dropped(np.arange(20000) * 0.1, np.random.default_rng(8))
    low, high = stats.binom.interval(CONFIDENCE, 20000, 0.3)
    assert low <= lost.sum() <= high
    # an outage loses everything sampled in [start, end)
    gap = GnssSensor(outages_s=((1.0, 2.5),)).dropped(np.arange(1, 40) * 0.1, np.random.default_rng(0))
    np.testing.assert_array_equal(np.flatnonzero(gap), np.arange(9, 24))


def test_a_dropped_reading_is_absent_and_the_others_keep_their_noise():
    gnss = SENSOR_PRESETS["px4_like"]["gnss"]
    every = hover(with_sensors(HOVER, gnss=gnss), 30.0)[1]["gnss"]
    some = hover(with_sensors(HOVER, gnss=dataclasses.replace(gnss, dropout_probability=0.5,
                                                              outages_s=((10.0, 12.0),))), 30.0)[1]["gnss"]
    kept = np.isin(np.round(every.time_s, 9), np.round(some.time_s, 9))
    assert not ((some.time_s >= 10.0 - 1e-9) & (some.time_s < 12.0 - 1e-9)).any()
    low, high = stats.binom.interval(CONFIDENCE, 299 - 20, 0.5)
    assert low <= len(some.z) <= high
    np.testing.assert_array_equal(some.z, every.z[kept])  # the dropout draws come from a stream of their own
    np.testing.assert_array_equal(some.step, every.step[kept])


# --- how filters see them ---------------------------------------------------------------------------------------


def test_measurement_models():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert np.array_equal(PositionSensor().measurement_model().h(x), [1.0, 2.0])
    baro = BarometerSensor(std_m=0.2).measurement_model()
    assert isinstance(baro, LinearMeasurement) and np.array_equal(baro.h(x), [2.0])
    np.testing.assert_allclose(baro.R, [[0.04]])
    gyro = ImuSensor().measurement_model()
    assert np.array_equal(gyro.h(x), [6.0]) and ImuSensor.model_rows == (2,)
    np.testing.assert_allclose(gyro.R, [[4.89e-5**2 * 250]])


def test_barometer_dynamic_pressure_error_grows_with_the_air_speed_squared():
    baro = BarometerSensor(dynamic_pressure_m_per_mps2=0.01)
    sample = types.SimpleNamespace(state=np.array([0.0, 10.0, 0, 0, 0, 0]), air_velocity=(3.0, -4.0))
    assert baro.clean(sample)[0] == pytest.approx(10.25)
    assert baro.needs_air and not BarometerSensor().needs_air


def test_barometer_in_flight_reads_the_dynamic_pressure_of_the_gusts():
    exact = dataclasses.replace(BarometerSensor(std_m=0.0, bias_walk_m_per_rts=0.0, dynamic_pressure_m_per_mps2=0.01),
                                name="exact_barometer")
    with carrying(SEVERE, exact) as config:
        truth, records = hover(config, 1.0, seed=3)
    baro = records["exact_barometer"]
    n_physics = truth.n_steps * 10
    wind = gust_to_world_wind(gust_model(SEVERE.wind).generate(n_physics + 1, 0.001, stream(3, "wind")))
    k = np.rint(baro.time_s / 0.01).astype(int)  # 50 Hz: every sample at the end of a control step
    p_n, h, u, w, theta, q = truth.state[k].T
    vx, vz = u * np.cos(theta) + w * np.sin(theta), u * np.sin(theta) - w * np.cos(theta)
    air2 = (vx - wind[k * 10, 0]) ** 2 + (vz - wind[k * 10, 1]) ** 2
    np.testing.assert_allclose(baro.z[:, 0] - h, 0.01 * air2, rtol=1e-9, atol=1e-12)
    assert air2.mean() > 1.0  # the gusts are felt


# --- configuration ----------------------------------------------------------------------------------------------


def write(tmp_path, text):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def test_a_preset_by_name_and_a_preset_with_changes(tmp_path):
    assert load_scenario(write(tmp_path, "sensors: px4_like\n")).sensors.names == ("imu", "barometer", "gnss")
    config = load_scenario(write(tmp_path, "sensors:\n  preset: px4_like\n  gnss:\n    latency_s: 0.2\n"))
    assert config.sensors.gnss.latency_s == 0.2 and config.sensors.gnss.rate_hz == 10.0
    assert config.sensors.imu == SENSOR_PRESETS["px4_like"]["imu"]
    mocap = load_scenario(write(tmp_path, "sensors: mocap\n"))
    assert mocap.sensors.position_std_m == 0.001 and mocap.sensors.position_fix == "position"
    assert load_scenario(write(tmp_path, "sensors: paper\n")).sensors == SensorConfig()
    # a section alone adds that sensor to the paper's fix; a fix of its own replaces it
    assert load_scenario(write(tmp_path, "sensors:\n  barometer: {}\n")).sensors.names == ("barometer", "position")
    assert load_scenario(write(tmp_path, "sensors:\n  gnss: {}\n")).sensors.names == ("gnss",)
    hash(config)  # still hashable


def test_sensor_presets_build_their_sensors():
    from quadsim.filters import sensors_of

    built = {s.name: s for s in sensors_of(with_sensors(HOVER, preset="px4_like"))}
    assert (built["imu"].rate_hz, built["barometer"].rate_hz, built["gnss"].rate_hz) == (250.0, 50.0, 10.0)
    assert built["gnss"].latency_s == 0.1 and built["gnss"].std.tolist() == [0.5, 1.0]
    (mocap,) = sensors_of(with_sensors(HOVER, preset="mocap"))
    assert (mocap.rate_hz, mocap.std_m, mocap.std_h_m) == (100.0, 0.001, 0.001)
    (paper,) = sensors_of(HOVER)
    assert (paper.rate_hz, paper.std_m, paper.latency_s) == (100.0, 0.1, 0.0)


@pytest.mark.parametrize("text, key, value, line", [
    ("sensors: px5\n", "sensors", "px5", 1),
    ("sensors:\n  preset: px5\n", "sensors.preset", "px5", 2),
    ("sensors:\n  imu:\n    rate_hz: 2000.0\n", "sensors.imu.rate_hz", 2000.0, 3),  # above the physics rate
    ("sensors:\n  gnss:\n    latency_s: -0.1\n", "sensors.gnss.latency_s", -0.1, 3),
    ("sensors:\n  gnss:\n    dropout_probability: 1.01\n", "sensors.gnss.dropout_probability", 1.01, 3),
    ("sensors:\n  gnss:\n    outages_s: [[5.0, 2.0]]\n", "sensors.gnss.outages_s[0]", [5.0, 2.0], 3),
    ("sensors:\n  barometer:\n    std_m: 0.0\n", "sensors.barometer.std_m", 0.0, 3),
    ("sensors:\n  imu:\n    accel_noise_mps2_per_rthz: 70.0e-6g\n", "sensors.imu.accel_noise_mps2_per_rthz",
     "70.0e-6g", 3),
    ("sensors:\n  imu:\n    gyro_range_rps: 2000\n", "sensors.imu.gyro_range_rps", 2000, 3),  # deg/s for rad/s
    ("sensors:\n  imu:\n    sample_rate: 1\n", "sensors.imu.sample_rate", 1, 3),
    ("sensors:\n  names: [imu]\n", "sensors.names", ["imu"], 2),
    ("sensors:\n  names: [position]\n  imu: {}\n", "sensors.imu", None, 3),
])
def test_bad_sensor_values_name_key_value_and_file(tmp_path, text, key, value, line):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert (err.value.key, err.value.source, err.value.line) == (key, str(path), line)
    if value is not None:
        assert err.value.value == value and repr(value) in str(err.value)


@pytest.mark.parametrize("key", list(SENSOR_BOUNDS))
def test_sensor_bounds_accept_their_ends_and_refuse_beyond(key):
    _, section, name = key.split(".")
    bound = SENSOR_BOUNDS[key]
    timing = {"physics_step_s": 1e-6, "control_step_s": 0.01}  # a physics rate above every sensor rate in range

    def scenario(value):
        return build(ScenarioConfig, {"timing": timing, "sensors": {section: {name: value}}})

    if not bound.low_open:
        scenario(bound.low)
    scenario(bound.high)
    below = bound.low if bound.low_open else bound.low - max(abs(bound.low) * 1e-3, 1e-9)
    for bad in (below, bound.high * 1.001 + 1e-9):
        with pytest.raises(ConfigError) as err:
            scenario(bad)
        assert err.value.key == key and "at most" in err.value.reason


def test_the_commands_take_a_preset_and_refuse_a_bad_sensor_file(tmp_path, capsys):
    from quadsim import run

    args = ["--filter", "none", "--duration", "0.5", "--no-progress", "--out", str(tmp_path / "r.rrd")]
    assert run.main(args + ["--sensors", "px4_like"]) == 0
    assert "hurricane_cat5+px4_like" in capsys.readouterr().out
    bad = write(tmp_path, "sensors:\n  gnss:\n    rate_hz: -10.0\n")
    with pytest.raises(SystemExit) as exit_:
        run.main(args + ["--config", str(bad)])
    assert exit_.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert str(bad) in line and "line 3" in line and "sensors.gnss.rate_hz = -10.0" in line
    with pytest.raises(SystemExit) as exit_:
        run.parse_args(["--sensors", "px5"])
    assert exit_.value.code == 2


# --- recording --------------------------------------------------------------------------------------------------


def test_every_sensor_is_recorded_at_its_own_times_and_its_tab_shows_it(tmp_path):
    import rerun as rr

    from quadsim.experiment import record, views
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import sensors_of
    from quadsim.run import write_recording

    config = with_sensors(HOVER, preset="px4_like")
    result = run_trial(config, seed=2, duration_s=1.0)
    path = write_recording(tmp_path / "r.rrd", result)
    series = record.read_scalars(path)
    for name, fields in (("imu", ("f_x", "f_z", "q")), ("barometer", ("h",)), ("gnss", ("p_n", "h"))):
        for i, field in enumerate(fields):
            t, v = series[f"/sensor/{name}/{field}"]
            np.testing.assert_allclose(t, result.sensors[name].time_s, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(v, result.sensors[name].z[:, i])
    fields = {s.name: s.fields for s in sensors_of(config)}
    tab = views.sensors_tab(fields, 1.0)
    entities = set(series)
    shown = [c for view in tab.contents for c in ([view.contents] if isinstance(view.contents, str)
                                                  else list(view.contents))]
    # 6 sensor series, and the truth beside each that measures a state (q, h, p_n, h)
    assert len(shown) == 10 and all(c in entities for c in shown), sorted(set(shown) - entities)
    tabs = views.blueprint(wind=False, duration_s=1.0, sensors=fields).root_container
    assert isinstance(tabs, rr.blueprint.Tabs) and [c.name for c in tabs.contents] == ["estimation", "sensors"]


# --- sensors that never deliver ------------------------------------------------------------------------------

SILENT = CONFIG_DIR.parent / "tests" / "data" / "silent_sensors"


@pytest.mark.parametrize("name, sensor, why", [
    ("latency_past_flight.yaml", "position", "latency_s = 5: no reading arrives within the 1 s flight"),
    ("outage_over_flight.yaml", "gnss", "its outages_s cover every reading of the 1 s flight"),
    ("barometer_drops_all.yaml", "barometer", "dropout_probability = 1: every reading is lost"),
])
def test_a_sensor_that_never_delivers_runs_with_one_warning_and_null_metrics(tmp_path, name, sensor, why):
    import json

    from tests.conftest import run_command

    result = run_command("quadsim.run", "--config", SILENT / name, "--filter", "ekf", "--metrics", tmp_path / "m.json",
                         "--out", tmp_path / "r.rrd", "--no-progress")
    assert result.returncode == 0, result.stderr
    (line,) = result.stderr.strip().splitlines()  # no numpy "Mean of empty slice", no RuntimeWarning
    scenario = name.removesuffix(".yaml")
    assert line == (f"python -m quadsim.run: warning: sensor {sensor} of {scenario} delivers no reading ({why}); "
                    "its metrics are null")

    def refuse(constant):
        raise ValueError(f"non-standard JSON constant {constant}")

    metrics = json.loads((tmp_path / "m.json").read_text(), parse_constant=refuse)
    seen = metrics["filters"]["ekf"]["nis_by_sensor"][sensor]
    assert seen == {"mean": None, "dof": seen["dof"], "updates": 0, "bounds_95": [None, None]}
    if sensor in ("position", "gnss"):  # the position fix: nothing to score the raw measurements or J2 on
        assert metrics["measurement_rmse"] == {"p_n": None, "h": None}
        assert metrics["filters"]["ekf"]["cost_j2"] is None and metrics["filters"]["ekf"]["nis_mean"] is None
    assert metrics["filters"]["ekf"]["rmse_position"] is not None  # the estimate is still scored on the truth


@pytest.mark.parametrize("latency_s, delivered", [(0.99, True), (1.0, False)])
def test_the_warning_and_the_trial_agree_on_the_last_reading_that_can_arrive(latency_s, delivered):
    """At 100 Hz the first fix is sampled at 0.01 s: with 0.99 s of latency it arrives as the 1 s flight ends,
    with 1 s it would arrive after."""
    from quadsim.experiment.metrics import metrics_dict
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_params_for
    from quadsim.world.sensors import silent_sensors

    config = with_sensors(HOVER, position=PositionConfig(latency_s=latency_s))
    assert silent_sensors(config, 1.0) == ({} if delivered else {
        "position": f"latency_s = {latency_s:g}: no reading arrives within the 1 s flight"})
    result = run_trial(config, seed=0, duration_s=1.0, filters={"ekf": default_params_for("ekf", config)})
    updates = metrics_dict(result, 1.0)["filters"]["ekf"]["nis_by_sensor"]["position"]["updates"]
    assert (updates > 0) == delivered


def test_the_shipped_sensor_presets_always_deliver():
    from quadsim.world.sensors import silent_sensors

    for preset in SENSOR_PRESETS:
        config = with_sensor_preset(HOVER, preset)
        assert silent_sensors(config, config.timing.duration_s) == {}, preset
