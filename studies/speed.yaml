title: Speed
about: >
  What the benchmarks in benchmarks/ print: the filters' step times, what the sensors cost them, the physics and
  turbulence throughput, the main job and its recording, tuning throughput open and closed loop. Times are
  wall-clock (and CPU where the script gives it) on the machine in the stamp: compare them
  within one page.
guide: README "Filters", "Sensors", "Tuning" and "Campaigns" (speed figures).
size: >
  Smaller than the scripts' defaults, so that the study runs in about 10 minutes on a 2-core
  machine: bench_filters 1000 steps x 2 repeats (default 2000 x 3), bench_sensors 5 s x 2 repeats (the README's
  5 s), bench_sim 5 s x 3 repeats (default 20 s x 5), bench_wind 10 records x 2 repeats (default 100 x 3: a 960 MB
  array), bench_run 30 s (default 60 s), bench_closed_loop_tuning population 10 over 10 s (default 20 over 60 s),
  bench_tuning population 10 over 10 s (default 50 over 30 s). bench_campaign is left out (its scaling test needs
  both cores to itself).
parts:
  - name: filters
    benchmark: {script: benchmarks/bench_filters.py, args: [--steps, 1000, --repeat, 2]}
  - name: sensors
    benchmark: {script: benchmarks/bench_sensors.py, args: [--duration, 5, --repeat, 2]}
  - name: sim
    benchmark: {script: benchmarks/bench_sim.py, args: [--seconds, 5, --repeats, 3]}
  - name: wind
    benchmark: {script: benchmarks/bench_wind.py, args: [--records, 10, --repeats, 2]}
  - name: main_job
    benchmark: {script: benchmarks/bench_run.py, args: [--duration, 30]}
  - name: closed_loop_tuning
    benchmark: {script: benchmarks/bench_closed_loop_tuning.py, args: [--population, 10, --duration, 10, --sample, 2]}
  - name: tuning
    benchmark: {script: benchmarks/bench_tuning.py, args: [--population, 10, --duration, 10, --sample, 2]}
