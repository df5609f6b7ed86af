# UKF tuned by the paper's GA with the truth cost J1, sigma-point parameters included (docs/reference.md, "Filters").
# q, r: diagonals of Q (6 states [p_n, h, u, w, theta, q]) and R ([p_n, h]), per filter step.
# Note alpha = 0.4 with kappa = 0 gives a negative centre covariance weight (W_c0 = -2.41).
filter: ukf
q: [1.0e-18, 1.0e-11, 1.0e-19, 1.0e-10, 1.0e-17, 1.0e-12]
r: [0.9999999, 0.9999999]
alpha: 0.4
beta: 2.0
kappa: 0.0
