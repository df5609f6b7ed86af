# Direct turbulence parameters with a gust spread of 1e6 m/s: bounded as W20 is.
wind:
  model: von_karman
  w20_mps: 70.0
  sigma_u_mps: 1.0e6
  sigma_w_mps: 7.0
  length_u_m: 67.4
  length_w_m: 10.0
