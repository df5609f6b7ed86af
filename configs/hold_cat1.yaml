# Saffir-Simpson Category 1 at its lower bound, W20 = 33 m/s, Von Karman (MIL-F-8785C low altitude), at 10 m:
# the cascaded controller holds the vehicle at 10 m on each filter's estimate (--filter oracle: on the truth).
# Only the gusts push the vehicle (mean wind off), as in the paper's scenario.
name: hold_cat1
timing:
  duration_s: 60.0
initial_state:
  h: 10.0
wind:
  model: von_karman
  altitude_m: 10.0
  w20_mps: 33.0
control:
  controller: cascade
  reference:
    kind: hold
    p_n_m: 0.0
    h_m: 10.0
