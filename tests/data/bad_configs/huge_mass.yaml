# A mass no small quadrotor has.
vehicle:
  mass_kg: 1.0e30
