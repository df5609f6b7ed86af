# Saffir-Simpson Category 3 at its lower bound, W20 = 50 m/s, Von Karman, at 10 m, flown by a real multirotor: the
# vehicle's `realistic` preset (rotor drag, rotor inflow, the rotors 3 cm above the centre of mass, a 30 ms motor
# lag; docs/reference.md, "Rotor aerodynamics and the motor") on the px4_like sensors (IMU 250 Hz, barometer 50 Hz,
# GNSS 10 Hz with 0.1 s latency), the gusts drawn as the flight goes. The cascaded controller holds the vehicle at
# 10 m on each filter's estimate (--filter oracle: on the truth).
name: realistic_hold_cat3
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
vehicle: realistic
sensors: px4_like
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 50.0
  generation: streamed
control:
  controller: cascade
  gains:
    # PX4's mixer: with the collective at a rotor limit, keeping it would leave the rotors no differential,
    # so the pitch authority is kept first and thrust given up instead (ClosedLoop.saturate)
    torque_priority: 1.0
  reference:
    kind: hold
    p_n_m: 0.0
    h_m: 10.0
