title: The closed-loop flight envelope
about: >
  The cascade controller holding position from MIL light to the Category 5 hurricane, flying on the oracle (the
  true state), the EKF and the UKF at their default tuning: survival with Wilson 95% intervals, time aloft, the
  survivors' tracking RMSE with bootstrap intervals, each filter paired per seed against the oracle.
guide: README "Closed loop".
size: >
  10 seeds x 60 s per level (240 trials), the size the README's figures were measured with.
parts:
  - name: envelope
    campaign:
      config: [configs/hold_mil_light.yaml, configs/hold_mil_moderate.yaml, configs/hold_mil_severe.yaml,
               configs/hold_cat1.yaml, configs/hold_cat2.yaml, configs/hold_cat3.yaml, configs/hold_cat4.yaml,
               configs/hold_cat5.yaml]
      filter: [oracle, ekf, ukf]
      seeds: 10
      duration: 60
