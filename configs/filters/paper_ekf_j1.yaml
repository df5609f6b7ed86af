# EKF tuned by the paper's GA with the truth cost J1 (paper Sec. IV-C).
# q, r: diagonals of Q (6 states [p_n, h, u, w, theta, q]) and R ([p_n, h]), per filter step.
filter: ekf
q: [4.83e-05, 2.25e-03, 1.25e-03, 1.86e-03, 2.23e-05, 2.19e-05]
r: [0.9999, 0.9999]
