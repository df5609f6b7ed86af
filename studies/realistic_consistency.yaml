title: Consistency on the realistic scenarios
about: >
  Every filter's mean NEES (the normalised estimation error squared of the vehicle's six states, averaged over
  the flight) on the realistic scenarios with the px4_like sensors, against its 95% chi-square band: over a
  20 s flight of 2000 steps the mean of a consistent filter's NEES lies in 5.85 to 6.15 (six states; the band of
  a flight that ends early is wider, and successive errors are correlated, so the band is a guide). Far above it
  the filter is over-confident, and its covariance should not be read as its error. The particle filters refuse the
  IMU on the realistic vehicle, whose motor lag, rotor inflow and rotor drag off the centre of mass the analytic
  model's pitch equation lacks (docs/reference.md, the particle filters): their trials are stored with status error
  and the refusal's line, not as results. Open loop at Category 5 (every filter estimates the same
  flight) and the closed-loop hold at MIL severe and at Category 5 (each filter flies its own vehicle).
guide: README "Filters".
size: >
  4 seeds x 20 s per scenario and filter: enough to tell a filter inside its band from one tens of times above
  it, not to place a median within the band.
parts:
  - name: open_loop_cat5
    campaign:
      config: [configs/realistic/hurricane_cat5.yaml]
      filter: [ekf, ukf, ekf_wind, ukf_wind, ekf_strapdown, ukf_strapdown, pf, rpf, rbpf]
      seeds: 4
      duration: 20
    summary: [nees_mean, nis_mean, rmse_position]
  - name: hold
    campaign:
      config: [configs/realistic/hold_mil_severe.yaml, configs/realistic/hold_cat5.yaml]
      filter: [ekf, ukf, ekf_wind, ukf_wind, ekf_strapdown, ukf_strapdown, pf, rpf, rbpf]
      seeds: 4
      duration: 20
    summary: [nees_mean, nis_mean, rmse_position, tracking_rmse_position]
