# The step takes the vehicle from 10 m down to -2 m.
control:
  controller: lqr
  reference:
    kind: step
    dh_m: -12.0
