# The paper's scenario (Sec. III-B): hovering at 10 m in Category 5 hurricane turbulence, W20 = 70 m/s,
# Von Karman (MIL-F-8785C low altitude): sigma_w 7.00, sigma_u 13.22 m/s, L_w 10.0 m, L_u 67.4 m.
# Only the gusts push the vehicle (mean wind off), as in the paper; V = W20.
name: hurricane_cat5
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
