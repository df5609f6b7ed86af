# Gravity slipped by a factor of ten.
vehicle:
  gravity_mps2: 98.1
