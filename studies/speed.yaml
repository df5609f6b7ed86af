title: Speed
about: >
  What the benchmarks in benchmarks/ print: the filters' step times, what the sensors cost them, the physics and
  turbulence throughput, the main job and its recording, tuning throughput open and closed loop. Times are
  wall-clock (and CPU where the script gives it) on the machine in the stamp, shared with other work: compare them
  within one page.
guide: README "Filters", "Sensors", "Tuning" and "Campaigns" (speed figures).
size: >
  Smaller than the scripts' defaults where those take minutes: bench_sim 10 s x 3 repeats (default 20 s x 5),
  bench_wind 20 records (default 100: a 960 MB array), bench_closed_loop_tuning 20 s flights (default 60 s),
  bench_tuning population 20 over 10 s (default 50 over 30 s). bench_campaign is left out (its scaling test needs
  both cores to itself).
parts:
  - name: filters
    benchmark: {script: benchmarks/bench_filters.py}
  - name: sensors
    benchmark: {script: benchmarks/bench_sensors.py, args: [--duration, 5]}
  - name: sim
    benchmark: {script: benchmarks/bench_sim.py, args: [--seconds, 10, --repeats, 3]}
  - name: wind
    benchmark: {script: benchmarks/bench_wind.py, args: [--records, 20]}
  - name: main_job
    benchmark: {script: benchmarks/bench_run.py}
  - name: closed_loop_tuning
    benchmark: {script: benchmarks/bench_closed_loop_tuning.py, args: [--duration, 20]}
  - name: tuning
    benchmark: {script: benchmarks/bench_tuning.py, args: [--population, 20, --duration, 10, --sample, 3]}
