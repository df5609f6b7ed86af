# The figure-8 about 0.5 m dips 0.75 m: below the ground.
initial_state:
  h: 0.5
control:
  controller: cascade
  reference:
    kind: figure8
