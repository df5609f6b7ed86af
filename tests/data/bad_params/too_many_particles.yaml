# a particle count no machine can hold: refused before any work, naming key and file
n_particles: 1000000000
