# The eyewall of configs/eyewall.yaml (W20 from Category 1 to Category 5 over 40 s, 40 s there, and back, with
# MIL-F-8785C discrete gusts at the wall) flown by a real multirotor: the vehicle's `realistic` preset (rotor drag,
# rotor inflow, a 30 ms motor lag) on the px4_like sensors. The schedule draws the gusts as the flight goes.
name: realistic_eyewall
timing:
  duration_s: 120.0
initial_state:
  h: 10.0
vehicle: realistic
sensors: px4_like
wind:
  model: von_karman
  altitude_m: 10.0
  w20_schedule:  # [t_s, w20_mps], linear between the points
    - [0.0, 33.0]
    - [40.0, 70.0]
    - [80.0, 70.0]
    - [120.0, 33.0]
  discrete_gusts:
    - {time_s: 50.0, amplitude_mps: 12.0, length_m: 67.0, axis: u}
    - {time_s: 58.0, amplitude_mps: -12.0, length_m: 67.0, axis: u}
    - {time_s: 62.0, amplitude_mps: 6.0, length_m: 10.0, axis: w}
    - {time_s: 64.0, amplitude_mps: -6.0, length_m: 10.0, axis: w}
control:
  controller: cascade
  gains:
    # PX4's mixer: with the collective at a rotor limit, keeping it would leave the rotors no differential,
    # so the pitch authority is kept first and thrust given up instead (ClosedLoop.saturate)
    torque_priority: 1.0
    # a softer pitch loop, as at Category 5 (hold_cat5.yaml): the eyewall reaches it
    pitch_p: 5.0
  reference:
    kind: hold
    p_n_m: 0.0
    h_m: 10.0
