# h of the low-altitude formulas at a micrometre: L_w = h, far below what the physics step resolves.
wind:
  model: von_karman
  w20_mps: 70.0
  altitude_m: 1.0e-6
