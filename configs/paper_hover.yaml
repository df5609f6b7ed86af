# The paper's hover check (Sec. III-A, Fig. 1): F = m g, tau = 0, no wind, 10 m altitude.
# Every state must stay where it started.
name: paper_hover
vehicle:
  mass_kg: 1.5
  pitch_inertia_kgm2: 0.057
  gravity_mps2: 9.81
timing:
  physics_step_s: 0.001
  control_step_s: 0.01
  duration_s: 5000.0
initial_state:
  p_n: 0.0
  h: 10.0
