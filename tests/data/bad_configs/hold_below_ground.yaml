# A closed-loop hold below the ground.
control:
  controller: cascade
  reference:
    kind: hold
    h_m: -1.0
