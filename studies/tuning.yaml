title: Tuning in closed loop
about: >
  The EKF tuned in closed loop for the hold at MIL severe (configs/filters/hold_mil_severe_ekf.yaml) on held-out
  seeds against the oracle and the default EKF, and a short closed-loop tuning of the UKF.
guide: README "Tuning" and "Closed loop".
size: >
  The README's held-out comparison used seeds 20-39 x 30 s; here seeds 20-25 x 30 s. The UKF tuning as in the README (5 generations of
  12, seed 0, 20 s, held out on seeds 1-2).
parts:
  - name: tuned_ekf
    campaign:
      config: [configs/hold_mil_severe.yaml]
      filter: [oracle, ekf]
      params: [ekf=configs/filters/hold_mil_severe_ekf.yaml]
      seeds: 6
      seed: 20
      duration: 30
  - name: default_ekf
    campaign:
      config: [configs/hold_mil_severe.yaml]
      filter: [ekf]
      seeds: 6
      seed: 20
      duration: 30
  - name: tune_ukf
    tune: {filter: ukf, config: configs/hold_mil_severe.yaml, duration: 20, generations: 5, population: 12, seeds: 1}
