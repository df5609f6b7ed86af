# Air a million times denser than at sea level.
wind:
  model: von_karman
  w20_mps: 15.0
  air_density_kgpm3: 1.0e6
