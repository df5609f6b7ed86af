# The figure-8 of configs/figure8_mil_moderate.yaml (x = 1.25 sin(t), h = 10 + 0.75 sin(2t)) in MIL-F-8785C
# moderate turbulence (W20 = 30 kt, Von Karman), flown by a real multirotor: the vehicle's `realistic` preset
# (rotor drag, rotor inflow, a 30 ms motor lag) on the px4_like sensors, the gusts drawn as the flight goes.
name: realistic_figure8_mil_moderate
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
vehicle: realistic
sensors: px4_like
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 15.4333
  generation: streamed
control:
  controller: cascade
  gains:
    # PX4's mixer: with the collective at a rotor limit, keeping it would leave the rotors no differential,
    # so the pitch authority is kept first and thrust given up instead (ClosedLoop.saturate)
    torque_priority: 1.0
  reference:
    kind: figure8
    a_m: 1.25
    b_m: 0.75
    omega_rps: 1.0
