# a search that runs until it is interrupted: no stall window, no tolerance, no hold-out
generations: 1000000
stall_generations: 1000000
tolerance: 0.0
population: 4
holdout_seeds: 0
