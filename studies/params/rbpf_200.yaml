filter: rbpf
n_particles: 200
