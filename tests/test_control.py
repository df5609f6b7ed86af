"""The closed-loop controllers, their references and the oracle: stable linearised loops at the default gains, an
exact hold and a step response as promised in calm air, saturation to the rotors' limits."""

import dataclasses

import numpy as np
import pytest

from estimators.model import QuadrotorModel
from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.control.cascade import Cascade, CascadeGains
from quadsim.control.lqr import Lqr, hover_linearisation, zoh
from quadsim.control.references import Figure8, Hold, Step
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_filter_params, model_params
from quadsim.registry import CONTROLLERS
from quadsim.control.build import build_controller

SEVERE = load_scenario(CONFIG_DIR / "mil_severe.yaml")
CALM = dataclasses.replace(SEVERE, wind=dataclasses.replace(SEVERE.wind, model="none", w20_mps=0.0))
HOVER = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
CONTROLLER_CLASSES = [Cascade, Lqr]


def closed_loop_step(controller, model, z):
    """One control step of the closed loop as flown (the controller on the true state, the analytic model as the
    plant): ``z = [x (6), controller.internal]`` -> the same one step later."""
    controller.internal = z[6:].copy()
    u = controller.command(0.0, z[:6])
    return np.concatenate([model.propagate(z[:6], u), controller.internal])


def linearised_loop(controller, config, eps=1e-6):
    """Jacobian of ``closed_loop_step`` at hover by central differences: the discrete closed loop's matrix."""
    model = QuadrotorModel(params=model_params(config), dt_s=config.timing.control_step_s)
    z0 = np.concatenate([HOVER, np.zeros_like(controller.internal)])
    J = np.empty((len(z0), len(z0)))
    for i in range(len(z0)):
        dz = np.zeros_like(z0)
        dz[i] = eps
        J[:, i] = (closed_loop_step(controller, model, z0 + dz) - closed_loop_step(controller, model, z0 - dz)) / (2 * eps)
    controller.internal = np.zeros_like(controller.internal)
    return J, z0


def promised_settling_s(controller, config, offset, band=0.02):
    """The time the linearised loop takes to bring a position offset within ``band`` of it for good."""
    J, z0 = linearised_loop(controller, config)
    z = np.zeros_like(z0)
    z[:2] = offset
    dt, last = config.timing.control_step_s, 0
    for k in range(1, 3000):
        z = J @ z
        if np.any(np.abs(z[:2]) > band * np.abs(offset).max()):
            last = k
    return (last + 1) * dt


@pytest.mark.parametrize("cls", CONTROLLER_CLASSES)
def test_linearised_closed_loop_is_stable_at_the_default_gains(cls):
    controller = cls(SEVERE, reference=Hold(0.0, 10.0))
    J, z0 = linearised_loop(controller, SEVERE)
    assert J.shape == (6 + controller.internal.size,) * 2
    radius = np.abs(np.linalg.eigvals(J)).max()
    assert radius < 0.999, radius  # every mode decays, the slowest within a few seconds at 100 Hz
    assert controller.n_saturated == 0


def test_lqr_gain_stabilises_the_discrete_hover_model():
    controller = Lqr(SEVERE)
    Ad, Bd = zoh(*hover_linearisation(1.5, 9.81, 0.057), SEVERE.timing.control_step_s)
    assert np.abs(np.linalg.eigvals(Ad - Bd @ controller.K)).max() < 1.0
    # and the implemented command is that gain: its linearisation about hover is Ad - Bd K
    J, _ = linearised_loop(controller, SEVERE)
    np.testing.assert_allclose(J, Ad - Bd @ controller.K, atol=1e-6)


@pytest.mark.parametrize("name", ["cascade", "lqr"])
def test_hold_with_the_oracle_in_calm_air_stays_at_the_setpoint(name):
    controller = CONTROLLERS[name](CALM)
    result = run_trial(CALM, seed=0, duration_s=10.0, filters={"oracle": default_filter_params(CALM)},
                       controller=controller)
    truth = result.flights["oracle"].truth
    assert truth.status.value == "complete"
    assert np.abs(truth.state - HOVER).max() < 1e-6
    assert result.scores["oracle"].rmse_position == 0.0  # the oracle's estimate is the truth
    flight = result.flights["oracle"].score  # its flight, scored against the reference
    assert flight["tracking_rmse_position"] < 1e-6 and flight["tracking_max"] < 1e-6
    assert flight["saturation_fraction"] == 0.0 and abs(flight["pitch_max_rad"]) < 1e-6


def test_the_flight_score_measures_the_truth_against_the_reference():
    from quadsim.experiment.records import TruthRecord
    from quadsim.experiment.trial import flight_score

    t = np.arange(5) * 0.01
    state = np.zeros((5, 6))
    state[:, 0], state[:, 1], state[:, 4] = 3.0, 10.0 + np.array([0, 0.3, -0.4, 0.0, 0.0]), [0, 0.1, -0.2, 0, 0]
    truth = TruthRecord(time_s=t, state=state, command=np.tile([16.715, 0.5], (4, 1)), status=None,
                        gust=np.zeros((5, 2)), wind_force=np.zeros((4, 2)))
    controller = type("C", (), {"saturation_fraction": 0.25})()
    path = np.array([Hold(3.0, 10.0).at(float(ti)).position for ti in t])
    score = flight_score(truth, controller, CALM, path)
    assert score["tracking_rmse"]["p_n"] == 0.0
    assert score["tracking_rmse"]["h"] == pytest.approx(np.sqrt((0.09 + 0.16) / 4))
    assert score["tracking_max"] == pytest.approx(0.4) and score["saturation_fraction"] == 0.25
    assert (score["pitch_min_rad"], score["pitch_max_rad"]) == (-0.2, 0.1)
    assert score["effort_thrust_rms_n"] == pytest.approx(16.715 - 1.5 * 9.81)
    assert score["effort_torque_rms_nm"] == pytest.approx(0.5)


@pytest.mark.parametrize("cls", CONTROLLER_CLASSES)
def test_a_step_settles_within_the_time_the_gains_promise(cls):
    # small enough that no loop limit is reached and the loop stays linear (pitch < 0.03 rad): the promise applies
    offset = np.array([0.05, 0.05])
    promise = promised_settling_s(cls(CALM), CALM, -offset)
    assert promise < 2.0, promise  # what the default gains promise: a 2% settling time under 2 s
    t_step = 1.0
    controller = cls(CALM, reference=Step(0.0, 10.0, *offset, t_step_s=t_step))
    result = run_trial(CALM, seed=0, duration_s=t_step + promise + 3.0,
                       filters={"oracle": default_filter_params(CALM)}, controller=controller)
    truth = result.flights["oracle"].truth
    assert controller.n_saturated == 0 and np.abs(truth.state[:, 4]).max() < 0.03
    after = truth.time_s >= t_step + promise  # MuJoCo truth within the band from the promised time on
    error = truth.state[after, :2] - (HOVER[:2] + offset)
    assert np.abs(error).max() <= 0.02 * offset.max(), np.abs(error).max()
    # and still outside it shortly before (the promise is not loose)
    before = (truth.time_s >= t_step + 0.9 * promise) & (truth.time_s < t_step + promise)
    assert np.abs(truth.state[before, :2] - (HOVER[:2] + offset)).max() > 0.02 * offset.max()


@pytest.mark.parametrize("cls", CONTROLLER_CLASSES)
def test_saturation_is_counted_when_the_rotors_cannot_hover(cls):
    weak = dataclasses.replace(CALM, vehicle=dataclasses.replace(CALM.vehicle, max_rotor_thrust_n=6.0))
    controller = cls(weak)
    result = run_trial(weak, seed=0, duration_s=1.0, filters={"oracle": default_filter_params(weak)},
                       controller=controller)
    assert controller.n_saturated == controller.n_steps == result.flights["oracle"].truth.n_steps
    np.testing.assert_allclose(result.flights["oracle"].truth.command[1:, 0], 12.0)  # both rotors at their 6 N


def test_saturation_keeps_the_collective_and_scales_the_differential():
    c = Cascade(CALM)  # 15 N rotors at 0.2 m
    np.testing.assert_allclose(c.saturate(20.0, 0.4), [20.0, 0.4])  # rotors 11 and 9 N: within
    assert c.n_saturated == 0
    np.testing.assert_allclose(c.saturate(20.0, 4.0), [20.0, 2.0])  # 20 N and 0 N asked: rear at 5, front at 15
    np.testing.assert_allclose(c.saturate(4.0, -4.0), [4.0, -0.8])  # 2 N each: down to 0 and up to 4
    np.testing.assert_allclose(c.saturate(40.0, 0.0), [30.0, 0.0])  # more than both rotors: collective clipped
    np.testing.assert_allclose(c.saturate(-1.0, 1.0), [0.0, 0.0])
    assert (c.n_saturated, c.n_steps) == (4, 5)


def test_torque_priority_moves_the_collective_to_keep_the_torque():
    c = Cascade(CALM, gains=CascadeGains(torque_priority=1.0))  # 15 N rotors at 0.2 m
    np.testing.assert_allclose(c.saturate(20.0, 0.4), [20.0, 0.4])  # within: as asked
    np.testing.assert_allclose(c.saturate(30.0, 2.0), [20.0, 2.0])  # both at max asked: 15 and 5 N instead
    np.testing.assert_allclose(c.saturate(20.0, 4.0), [15.0, 3.0])  # more than fits at all: one at 0, one at max
    np.testing.assert_allclose(c.saturate(2.0, -2.0), [10.0, -2.0])  # the collective raised to give it
    assert (c.n_saturated, c.n_steps) == (3, 4)
    half = Cascade(CALM, gains=CascadeGains(torque_priority=0.5))
    np.testing.assert_allclose(half.saturate(30.0, 2.0), [25.0, 1.0])  # half of the torque that did not fit
    np.testing.assert_allclose(Cascade(CALM).saturate(30.0, 2.0), [30.0, 0.0])  # the default keeps the collective


def test_references_give_consistent_velocity_and_acceleration():
    f8 = Figure8()
    assert (f8.a_m, f8.b_m, f8.omega_rps) == (1.25, 0.75, 1.0)
    t, h = np.linspace(0, 7, 50), 1e-5
    for ti in t:  # velocity and acceleration are the position's derivatives
        s, lo, hi = f8.at(ti), f8.at(ti - h), f8.at(ti + h)
        np.testing.assert_allclose(s.velocity, (hi.position - lo.position) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(s.acceleration, (hi.velocity - lo.velocity) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(f8.at(np.pi / 2).position, [1.25, 10.0], atol=1e-12)
    step = Step(0.0, 10.0, 1.0, -2.0, t_step_s=3.0)
    np.testing.assert_array_equal(step.at(2.99).position, [0.0, 10.0])
    np.testing.assert_array_equal(step.at(3.0).position, [1.0, 8.0])
    np.testing.assert_array_equal(Hold(3.0, 4.0).at(100.0).position, [3.0, 4.0])


def test_each_flight_starts_the_controller_afresh():
    # a closed-loop trial flies the filters one after another with one controller: its integral and its counts
    # start from zero each time, so a filter's flight does not depend on the filters flown before it
    params = default_filter_params(SEVERE)
    together = run_trial(SEVERE, seed=1, duration_s=3.0, filters={"oracle": params, "ekf": params},
                         controller=Cascade(SEVERE))
    alone = run_trial(SEVERE, seed=1, duration_s=3.0, filters={"ekf": params}, controller=Cascade(SEVERE))
    np.testing.assert_array_equal(together.flights["ekf"].truth.state, alone.flights["ekf"].truth.state)
    assert not np.array_equal(together.flights["oracle"].truth.state, together.flights["ekf"].truth.state)


def test_oracle_replayed_open_loop_is_the_truth():
    params = default_filter_params(SEVERE)
    result = run_trial(SEVERE, seed=0, duration_s=2.0, filters={"oracle": params})
    assert result.flights["oracle"].flown_by is None and len(result.vehicles) == 1  # one flight, flown by none
    np.testing.assert_array_equal(result.filters["oracle"].x, result.truth.state[1:])


@pytest.mark.parametrize("text, fragment", [
    ("control: {controller: pid}", "control.controller = 'pid': must be one of open_loop, cascade, lqr"),
    ("control: {controller: cascade, gains: {position_q: 1}}", "control.gains.position_q = 1.0: is not a gain"),
    ("control: {controller: lqr, gains: {torque_nm: 0}}", "control.gains.torque_nm = 0.0: must be a positive"),
    ("control: {gains: {rate_p: 2}}", "control.gains.rate_p = 2.0: the open_loop controller has no gains"),
    ("control: {reference: {kind: spiral}}", "control.reference.kind = 'spiral': must be one of hold, step"),
    ("control: {reference: {kind: figure8, dh_m: 1}}", "control.reference.dh_m = 1.0: is not a parameter of the "
                                                        "figure8 reference"),
])
def test_bad_control_section_exits_2_naming_the_key(tmp_path, capsys, text, fragment):
    from quadsim.run import main

    path = tmp_path / "bad.yaml"
    path.write_text(text + "\n")
    with pytest.raises(SystemExit) as exit_:
        main(["--config", str(path), "--filter", "oracle", "--out", str(tmp_path / "r.rrd"), "--no-progress"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{path}, line 1: {fragment}" in err and "Traceback" not in err


def test_shipped_scenarios_and_the_command_line_choose_the_controller(tmp_path):
    from quadsim.config import ControlConfig

    cats = [load_scenario(CONFIG_DIR / f"hold_cat{i}.yaml") for i in range(1, 6)]
    assert [c.wind.w20_mps for c in cats] == [33.0, 43.0, 50.0, 58.0, 70.0]
    for c in cats + [load_scenario(CONFIG_DIR / f"hold_mil_{lvl}.yaml") for lvl in ("light", "moderate", "severe")]:
        assert c.control.controller == "cascade" and c.initial_state.h == 10.0
        assert build_controller(c).reference == Hold(0.0, 10.0)
    f8 = load_scenario(CONFIG_DIR / "figure8_mil_moderate.yaml")
    assert build_controller(f8).reference == Figure8(0.0, 10.0, 1.25, 0.75, 1.0)
    # the command line's choice over the scenario's; another controller takes its default gains
    built = build_controller(f8, "lqr", "step")
    assert isinstance(built, Lqr) and built.reference == Step(0.0, 10.0) and built.gains == Lqr.Gains()
    assert SEVERE.control == ControlConfig() and CONTROLLERS["open_loop"] is type(build_controller(SEVERE))


def test_run_flies_the_oracle_with_a_closed_loop_controller(tmp_path, capsys):
    from quadsim.run import main

    out = tmp_path / "r.rrd"
    code = main(["--config", str(CONFIG_DIR / "hold_mil_severe.yaml"), "--controller", "lqr", "--filter", "oracle",
                 "--duration", "2", "--out", str(out), "--no-progress"])
    assert code == 0 and out.exists()
    with pytest.raises(SystemExit) as exit_:
        main(["--config", str(CONFIG_DIR / "mil_severe.yaml"), "--reference", "hold", "--filter", "oracle",
              "--out", str(out), "--no-progress"])
    assert exit_.value.code == 2 and "needs a closed-loop controller" in capsys.readouterr().err


def test_the_oracle_has_nothing_to_tune(capsys):
    from quadsim.tune import main

    with pytest.raises(SystemExit) as exit_:
        main(["--filter", "oracle"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "--filter: oracle has nothing to tune" in err and "Traceback" not in err


def test_a_scenario_with_gains_stays_hashable_picklable_and_frozen():
    import pickle

    from quadsim.config import ControlConfig

    config = dataclasses.replace(SEVERE, control=ControlConfig("cascade", {"rate_p": 10.0}))
    assert hash(config) == hash(dataclasses.replace(config))  # campaigns send scenarios to worker processes
    assert pickle.loads(pickle.dumps(config)) == config
    with pytest.raises(TypeError):
        config.control.gains["rate_p"] = 1.0
    assert build_controller(config).gains.rate_p == 10.0


def test_a_closed_loop_recording_holds_each_flight_its_reference_commands_and_rotors(tmp_path):
    from quadsim import run as run_command
    from quadsim.experiment.record import read_scalars

    out = tmp_path / "cl.rrd"
    assert run_command.main(["--config", str(CONFIG_DIR / "hold_mil_severe.yaml"), "--filter", "ekf",
                             "--duration", "1", "--out", str(out), "--no-progress"]) == 0
    series = read_scalars(out)
    t, h = series["/flight/ekf/h"]
    assert len(t) == 101 and h[0] == 10.0  # the vehicle the EKF flew, from the start
    np.testing.assert_array_equal(series["/flight/ekf/reference/h"][1], 10.0)  # hold at 10 m
    F, tau = series["/flight/ekf/command/F"][1], series["/flight/ekf/command/tau"][1]
    front, rear = series["/flight/ekf/rotor/front"][1], series["/flight/ekf/rotor/rear"][1]
    arm = SEVERE.vehicle.arm_length_m
    unclipped = (front > 0) & (rear > 0) & (front < SEVERE.vehicle.max_rotor_thrust_n) & (
        rear < SEVERE.vehicle.max_rotor_thrust_n)
    np.testing.assert_allclose((front + rear)[unclipped], F[unclipped], rtol=1e-12)  # F = T_f + T_r
    np.testing.assert_allclose((arm * (front - rear))[unclipped], tau[unclipped], atol=1e-12)  # tau = l (T_f - T_r)


@pytest.mark.skipif(Cascade.together([Cascade(CALM)]) is None, reason="no compiled commands without numba")
@pytest.mark.parametrize("torque_priority", [0.0, 1.0])
def test_cascades_commanding_together_give_each_its_own_commands_bit_for_bit(torque_priority):
    # compiled, all at once, against each controller's own Python command: hovering before an estimate, states a
    # filter does not estimate (NaN), the drag fed forward or not, inside and beyond the rotors' limits
    rng = np.random.default_rng(7)
    reference = Figure8()
    gains = CascadeGains(torque_priority=torque_priority)
    alone = [Cascade(CALM, gains=gains, reference=reference) for _ in range(6)]
    grouped = [Cascade(CALM, gains=gains, reference=reference) for _ in range(6)]
    together = Cascade.together(grouped)
    flying = [0, 1, 2, 3, 5]  # vehicle 4 no longer flies
    for k in range(40):
        estimates = [HOVER + rng.normal(0.0, [2.0, 2.0, 3.0, 3.0, 0.4, 2.0]) for _ in alone]
        estimates[1] = None if k < 5 else estimates[1]
        estimates[2][[2, 3, 4, 5]] = np.nan  # a position-only filter
        for c, d in zip(alone + grouped, 2 * [rng.normal(0.0, 3.0, 2), None, None, rng.normal(0.0, 3.0, 2), None,
                                              rng.normal(0.0, 3.0, 2)]):
            c.disturbance_accel = d
        given = together.commands(0.01 * k, estimates, flying).copy()
        for i in flying:
            np.testing.assert_array_equal(given[i], alone[i].command(0.01 * k, estimates[i]))
    together.finish()
    for a, g in zip(alone, grouped):
        np.testing.assert_array_equal(g.internal, a.internal)
        assert (g.n_saturated, g.n_steps) == (a.n_saturated, a.n_steps)
    assert 0 < alone[0].n_saturated < alone[0].n_steps  # both sides of the limits were flown
