# Two timing: blocks: a YAML loader keeps the last one and drops the first without a word.
name: duplicate_timing
timing:
  physics_step_s: 0.001
  control_step_s: 0.01
wind:
  model: none
timing:
  duration_s: 5.0
