# 1.5 control steps of 10 ms.
timing:
  control_step_s: 0.01
  duration_s: 0.015
