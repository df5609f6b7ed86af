title: The closed-loop flight envelope
about: >
  The cascade controller holding position from MIL light to the Category 5 hurricane, flying on the oracle (the
  true state), the EKF and the UKF at their default tuning: survival with Wilson 95% intervals, time aloft, the
  survivors' tracking RMSE with bootstrap intervals, each filter paired per seed against the oracle.
guide: README "Closed loop".
size: >
  The README's figures were measured with 10 seeds x 60 s per level (240 trials). Here 3 seeds x 60 s (72
  trials), so that the study runs in about 15 minutes on a 2-core machine; the intervals are wider.
parts:
  - name: envelope
    campaign:
      config: [configs/hold_mil_light.yaml, configs/hold_mil_moderate.yaml, configs/hold_mil_severe.yaml,
               configs/hold_cat1.yaml, configs/hold_cat2.yaml, configs/hold_cat3.yaml, configs/hold_cat4.yaml,
               configs/hold_cat5.yaml]
      filter: [oracle, ekf, ukf]
      seeds: 3
      duration: 60
