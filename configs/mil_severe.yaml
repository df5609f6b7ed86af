# MIL-F-8785C severe turbulence at low altitude: W20 = 45 kt = 23.15 m/s, hovering at 10 m, Von Karman.
name: mil_severe
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 23.1500
