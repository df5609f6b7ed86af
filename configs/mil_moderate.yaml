# MIL-F-8785C moderate turbulence at low altitude: W20 = 30 kt = 15.4333 m/s, hovering at 10 m, Von Karman.
name: mil_moderate
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 15.4333
