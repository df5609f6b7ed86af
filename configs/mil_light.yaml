# MIL-F-8785C light turbulence at low altitude: W20 = 15 kt = 7.7167 m/s, hovering at 10 m, Von Karman.
name: mil_light
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 7.7167
