# EKF tuned by the paper's GA with the truth-free smoothness cost J2 (b1 = 1, b2 = 60, a1 = 10, a2 = 5;
# paper Sec. IV-C).
# q, r: diagonals of Q (6 states [p_n, h, u, w, theta, q]) and R ([p_n, h]), per filter step.
filter: ekf
q: [9.9924e-05, 3.7216e-05, 7.5426e-05, 2.9733e-04, 9.3899e-05, 1.7283e-05]
r: [0.9999, 0.999]
