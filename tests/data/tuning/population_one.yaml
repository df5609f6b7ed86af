# fewer than the two starting points (the defaults and the paper preset) of the EKF on J1
population: 1
