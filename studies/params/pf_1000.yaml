filter: pf
n_particles: 1000
