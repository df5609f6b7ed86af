# V of the frozen field far beyond any wind (MuJoCo overflows on it): bounded as W20 is.
wind:
  model: von_karman
  w20_mps: 70.0
  airspeed_mps: 1.0e10
