# R's search bounds (log10 of m^2) exclude the scenario's default R of 0.01 m^2 (log10 -2)
log10_r: [-1.0, 0.0]
holdout_seeds: 0
