title: The gusts seen through the rotors
about: >
  How well the wind-aware filters know the gusts when the truth has rotor drag and inflow (configs/realistic/,
  the px4_like IMU): the gust RMSE per axis of ekf_wind and ukf_wind in the hold at MIL severe and at Category 5
  (open loop, a real multirotor's hover falls within seconds at Category 5: results/realistic_consistency), against
  the floor that any filter reading that IMU has (benchmarks/gust_floor.py: the best linear
  estimate of the step-end gust from the last three readings, had they read the gust itself without noise, each
  the mean of the gusts of the physics steps whose forces it averaged). The
  wind-aware filters take the rotor drag and the inflow (linearised at hover) from the scenario. `wind_rmse_u_g`
  and `wind_rmse_w_g` are m/s: divide by the sigma of the floor's lines for the fraction of sigma. The targets:
  each axis within 1.3 times its floor, u_g at most 0.10 sigma at Category 5.
guide: README "The air a real multirotor flies in".
size: >
  5 seeds x 30 s per scenario and filter (each filter flies its own vehicle); the floor over the same 5 seeds x
  60 s.
parts:
  - name: hold
    campaign: {config: [configs/realistic/hold_mil_severe.yaml, configs/realistic/hold_cat5.yaml],
               filter: [oracle, ukf, ekf_wind, ukf_wind], seeds: 5, duration: 30}
    summary: [tracking_rmse_position, rmse_position, nees_mean, wind_rmse_u_g, wind_rmse_w_g]
  - name: hold_aware
    about: >
      ukf_wind with the truth's rotors in its model, model settings a user turns on
      (studies/params/ukf_wind_aware.yaml): the inflow by the blade-element and momentum closed form per rotor (not
      its linearisation at hover); the motor lag (the delivered thrust and torque as two states, heading for the
      rotors' clipped thrusts); the rotor drag per rotor at the rotors' height, with its moment. Against the floor
      below, every axis within 1.3x is the target.
    campaign: {config: [configs/realistic/hold_mil_severe.yaml, configs/realistic/hold_cat5.yaml],
               filter: [ukf_wind], params: [ukf_wind=studies/params/ukf_wind_aware.yaml], seeds: 5, duration: 30}
    summary: [tracking_rmse_position, rmse_position, nees_mean, wind_rmse_u_g, wind_rmse_w_g]
  - name: gust_floor
    benchmark: {script: benchmarks/gust_floor.py, args: [--seeds, 5, --scenarios,
                                                         "realistic/hold_mil_severe,realistic/hold_cat5"]}
