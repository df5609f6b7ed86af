# A figure-8 in the north-up plane at 10 m, x = 1.25 sin(t), h = 10 + 0.75 sin(2t) (the Neural-Fly wind-tunnel
# trajectory), in MIL-F-8785C moderate turbulence (W20 = 30 kt = 15.4333 m/s, Von Karman), flown by the cascaded
# controller on each filter's estimate.
name: figure8_mil_moderate
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 15.4333
control:
  controller: cascade
  reference:
    kind: figure8
    a_m: 1.25
    b_m: 0.75
    omega_rps: 1.0
