# the smallest tuning that writes a result
generations: 1
population: 4
holdout_seeds: 0
