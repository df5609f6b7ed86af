title: What the IMU buys
about: >
  Campaigns flown with the paper's position fix and with the px4_like sensors (IMU 250 Hz, barometer 50 Hz, GNSS
  10 Hz with 0.1 s latency), paired by seed (which fixes the gusts) by benchmarks/compare_sensors.py: open loop at
  Category 5 and the closed-loop hold at MIL severe; the strapdown filters against the model-based ones.
guide: README "Sensors".
size: >
  The README's figures were measured with 40 seeds x 30 s (open loop) and 20 seeds x 30 s (hold). Here 3 seeds x
  30 s each, so that the study runs in about 10 minutes on a 2-core machine; the intervals are wider.
parts:
  - name: paper
    campaign: {filter: [ekf, ukf, ukf_wind], seeds: 3, duration: 30}
  - name: px4
    campaign: {sensors: px4_like, filter: [ekf, ukf, ukf_wind, ekf_strapdown, ukf_strapdown], seeds: 3, duration: 30}
  - name: open_loop
    benchmark: {script: benchmarks/compare_sensors.py, args: ["{paper}", "{px4}"]}
  - name: hold_paper
    campaign: {config: [configs/hold_mil_severe.yaml], filter: [oracle, ekf], seeds: 3, duration: 30}
  - name: hold_px4
    campaign: {config: [configs/hold_mil_severe.yaml], sensors: px4_like, filter: [oracle, ekf, ekf_strapdown], seeds: 3, duration: 30}
  - name: hold
    benchmark: {script: benchmarks/compare_sensors.py, args: ["{hold_paper}", "{hold_px4}"]}
