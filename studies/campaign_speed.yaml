title: Campaigns at the speed of the physics
about: >
  How fast a campaign runs against the code before campaigns were batched (commit bcf5c77: one process per trial,
  the truth flown again for every filter), side by side in one run on this machine, and what bounds it. (a) The
  paper's scenario, open loop, EKF, UKF and the 5000-particle PF: one truth per seed, replayed by every filter, the
  Kalman filters batched across seeds. (b) The closed-loop hold at MIL severe, oracle, EKF, UKF and ukf_wind: every
  filter flies its own vehicle, ten seeds side by side per task. The targets were 5x on both. What bounds (a): the
  particle filter's own normals and tangents, which its numbers need (the floor the benchmark prints), and MuJoCo
  stepping each seed's truth (the population part's bare figure per control step). The population
  part measures a batched closed-loop EKF flight per member and control step against MuJoCo stepping the same
  physics steps alone (target 1.5x), the EKF's own numpy arithmetic over that flight (MuJoCo plus that alone is
  what the flight costs before its sensors, controller and bookkeeping), and where the rest of its time goes.
guide: README "Monte Carlo campaigns"; guide "Monte Carlo campaigns".
size: >
  The issue's size: 100 seeds x 60 s per campaign, 2 workers, one pair (old then new) each; the population
  benchmark 10 members x 20 s, best of 3. Both cores must be otherwise idle: the whole study takes about 40 minutes
  on a 2-core machine.
parts:
  - name: campaigns
    benchmark: {script: benchmarks/bench_campaign_speed.py, args: [--seeds, 100, --duration, 60]}
  - name: population
    benchmark: {script: benchmarks/bench_population.py, args: [--members, 10, --duration, 20, --repeats, 3]}
