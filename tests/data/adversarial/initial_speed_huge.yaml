# A vehicle starting at 1e6 m/s (MuJoCo overflows on it): bounded as the wind is.
initial_state:
  h: 10.0
  u: 1.0e6
