# MIL-F-8785C severe turbulence at low altitude: W20 = 45 kt = 23.15 m/s, Von Karman:
# the cascaded controller holds the vehicle at 10 m on each filter's estimate (--filter oracle: on the truth).
name: hold_mil_severe
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 23.1500
control:
  controller: cascade
  reference:
    kind: hold
    p_n_m: 0.0
    h_m: 10.0
