# A --params file whose UKF alpha estimators.FilterParams rejects (it must be > 0).
filter: ukf
alpha: -0.5
