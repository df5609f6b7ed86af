# Particle filter hand-tuned in the paper (it could not run the GA on the PF).
# q, r: diagonals of Q (6 states [p_n, h, u, w, theta, q]) and R ([p_n, h]), per filter step.
# The paper states neither resampling scheme nor threshold: this preset resamples at every step (the
# classic bootstrap / SIR filter) with the systematic scheme.
filter: pf
q: [4.8254e-05, 2.2522e-03, 1.2468e-03, 1.8631e-03, 2.2304e-05, 2.1894e-05]
r: [0.9999, 0.999]
n_particles: 5000
resampling: systematic
resample_threshold: 1.0
