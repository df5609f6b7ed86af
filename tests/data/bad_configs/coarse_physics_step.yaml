# A one-second physics step (and control step) cannot resolve a quadrotor's attitude.
timing:
  physics_step_s: 1.0
  control_step_s: 1.0
