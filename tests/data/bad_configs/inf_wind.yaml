# .inf is a float to YAML, not a wind speed.
wind:
  model: von_karman
  w20_mps: .inf
