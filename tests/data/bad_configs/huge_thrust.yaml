# A rotor thrust limit of a million newtons.
vehicle:
  max_rotor_thrust_n: 1.0e6
