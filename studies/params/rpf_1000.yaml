filter: rpf
n_particles: 1000
