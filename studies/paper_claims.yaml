title: The paper's claims and the filters' consistency, open loop
about: >
  The open-loop campaign over four wind levels (MIL-F-8785C light, moderate, severe and the Category 5 hurricane)
  with the EKF, the UKF and the 5000-particle PF at their default tuning: how often the open-loop vehicle reaches
  the ground, position RMSE, mean NEES, step times, and the paper's four claims judged from paired ratios per seed.
guide: README "Running and comparing filters" and "Campaigns"; docs/reference.md section 4, "What the filters do in the paper's scenario".
size: >
  30 seeds x 30 s (360 trials), the size the README's figures were measured with.
parts:
  - name: wind_levels
    campaign:
      config: [configs/mil_light.yaml, configs/mil_moderate.yaml, configs/mil_severe.yaml, configs/hurricane_cat5.yaml]
      filter: [ekf, ukf, pf]
      seeds: 30
      duration: 30
