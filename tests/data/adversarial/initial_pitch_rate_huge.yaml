# A vehicle starting to pitch at 1e6 rad/s.
initial_state:
  h: 10.0
  q: 1.0e6
