filter: rbpf
n_particles: 1000
