# Direct turbulence parameters with a 1 mm length scale: below what the physics step resolves.
wind:
  model: von_karman
  w20_mps: 70.0
  sigma_u_mps: 13.2
  sigma_w_mps: 7.0
  length_u_m: 0.001
  length_w_m: 10.0
