# 1e6 m/s is no wind a quadrotor flies in (MuJoCo overflows on it).
wind:
  model: von_karman
  w20_mps: 1.0e6
