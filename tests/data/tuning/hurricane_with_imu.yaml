# The paper's scenario with an IMU beside its position fix (every control step): what a filter that predicts
# with the IMU needs, and what tuning's replay of the fix accepts.
name: hurricane_with_imu
timing:
  physics_step_s: 0.001
  control_step_s: 0.01
  duration_s: 60.0
initial_state:
  h: 10.0
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 70.0
  air_density_kgpm3: 1.225
  cda_x_m2: 0.05
  cda_z_m2: 0.1
  mean_wind_mps: 0.0
sensors:
  position_std_m: 0.1
  imu: {}
