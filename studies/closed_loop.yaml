title: Closed loop, controllers and references
about: >
  The cascade and the LQR holding at MIL severe and flying the figure-8 at MIL moderate, on the oracle and the
  filters; the figure-8 over more seeds; the wind UKF's disturbance feed-forward.
guide: README "Closed loop".
size: >
  The sizes the README's figures were measured with: single runs at seeds 0-2 (Category 5 seed 0 alone), 60 s;
  the figure-8 campaign 20 seeds x 60 s; the feed-forward benchmark 10 seeds x 30 s.
parts:
  - name: hold_cascade
    run: {config: configs/hold_mil_severe.yaml, filter: [oracle, ekf, ukf], seed: [0, 1, 2], duration: 60}
  - name: hold_lqr
    run: {config: configs/hold_mil_severe.yaml, controller: lqr, filter: [oracle, ekf, ukf], seed: [0, 1, 2], duration: 60}
  - name: figure8_cascade
    run: {config: configs/figure8_mil_moderate.yaml, filter: ekf, seed: [0, 1, 2], duration: 60}
  - name: figure8_lqr
    run: {config: configs/figure8_mil_moderate.yaml, controller: lqr, filter: ekf, seed: [0, 1, 2], duration: 60}
  - name: hold_cat5
    run: {config: configs/hold_cat5.yaml, filter: [oracle, ekf], seed: 0, duration: 60}
  - name: figure8_campaign
    campaign:
      config: [configs/figure8_mil_moderate.yaml]
      filter: [oracle, ekf, ukf, ukf_wind]
      seeds: 20
      duration: 60
  - name: feed_forward
    benchmark: {script: benchmarks/bench_feed_forward.py, args: [--seeds, 10, --duration, 30]}
