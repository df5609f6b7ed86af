# W20 of 1e-30 m/s is also V (airspeed_mps defaults to it): a frozen field that never passes.
wind:
  model: von_karman
  w20_mps: 1.0e-30
