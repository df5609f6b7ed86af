# The EKF tuned in closed loop for holding at MIL severe: every candidate flew its own vehicle on its own
# estimate and the cost was its tracking RMSE (quadsim.tune --cost tracking), made with
#   python -m quadsim.tune --filter ekf --config configs/hold_mil_severe.yaml --cost tracking --duration 20 \
#       --seeds 2 --generations 20 --population 16
# (seeds 0..1, 20 s each). How it tracks on the held-out seeds 20..39 against the oracle and the default EKF:
# docs/results/tuning.md (python -m quadsim.study studies/tuning.yaml).
# Use: python -m quadsim.run --config configs/hold_mil_severe.yaml --filter ekf --params configs/filters/hold_mil_severe_ekf.yaml
filter: ekf
q: [5.007879502011219e-07, 6.314921154790168e-07, 2.8296560326896665e-05, 0.021746381932003768,
  0.00043376151324937937, 2.0298774947298997e-10]
r: [0.010574260831982553, 0.0037165851972396882]
