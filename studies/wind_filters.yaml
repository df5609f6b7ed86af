title: The wind-aware filters
about: >
  The wind-aware EKF and UKF (gust states, the truth's drag in their model) against the 6-state filters, with the
  paper's position fix and with px4_like (whose accelerometer they fuse), open loop at Category 5 and MIL severe
  and in the closed-loop hold at MIL severe; the floor on the gust RMSE that any filter could reach with that IMU.
  `wind_rmse_u_g`, `wind_rmse_w_g` are the gust RMSEs in m/s: divide by the scenario's sigma_u, sigma_w (in the
  report's scenario line) for the fraction the README quotes.
guide: README "Filters" (wind-aware filters) and "Closed loop" (feed-forward).
size: >
  The README's figures were measured with 30 seeds x 30 s per scenario. Here 3 seeds x 30 s, so that the study
  runs in about 12 minutes on a 2-core machine; the intervals are wider. The gust floor over 3 seeds x 60 s
  (the script's default and the README's: 10 seeds).
parts:
  - name: paper_sensors
    campaign: {config: [configs/hurricane_cat5.yaml, configs/mil_severe.yaml], filter: [ukf, ukf_wind], seeds: 3, duration: 30}
    summary: [rmse_position, nees_mean, wind_rmse_u_g, wind_rmse_w_g, step_time_us_median]
  - name: px4_like
    campaign: {config: [configs/hurricane_cat5.yaml, configs/mil_severe.yaml], sensors: px4_like,
               filter: [ekf, ukf, ekf_wind, ukf_wind], seeds: 3, duration: 30}
    summary: [rmse_position, nees_mean, wind_rmse_u_g, wind_rmse_w_g, step_time_us_median]
  - name: hold_px4
    campaign: {config: [configs/hold_mil_severe.yaml], sensors: px4_like, filter: [oracle, ukf, ukf_wind], seeds: 3, duration: 30}
  - name: gust_floor
    benchmark: {script: benchmarks/gust_floor.py, args: [--seeds, 3, --scenarios, "hurricane_cat5,mil_severe"]}
