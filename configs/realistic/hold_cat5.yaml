# Saffir-Simpson Category 5 at its lower bound, W20 = 70 m/s, Von Karman, at 10 m, flown by a real multirotor: the
# vehicle's `realistic` preset (rotor drag, rotor inflow, the rotors 3 cm above the centre of mass, a 30 ms motor
# lag; docs/reference.md, "Rotor aerodynamics and the motor") on the px4_like sensors (IMU 250 Hz, barometer 50 Hz,
# GNSS 10 Hz with 0.1 s latency), the gusts drawn as the flight goes. The cascaded controller holds the vehicle at
# 10 m on each filter's estimate (--filter oracle: on the truth).
name: realistic_hold_cat5
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
vehicle: realistic
sensors: px4_like
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 70.0
  generation: streamed
control:
  controller: cascade
  gains:
    # The gusts here ask for more than both rotors give: keeping the collective at its limit leaves the rotors no
    # differential, and the pitch then runs past the tilt limit with no torque against it. PX4's mixer keeps the
    # pitch authority first and gives up thrust instead.
    torque_priority: 1.0
    # A softer pitch loop: at the default gain a swing to the tilt limit reaches the rate limit, and in a downdraft
    # through the rotor discs faster than their pitch speed the rotors have too little thrust left to stop it.
    pitch_p: 5.0
  reference:
    kind: hold
    p_n_m: 0.0
    h_m: 10.0
