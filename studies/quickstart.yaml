title: The main command, the paper's case
about: >
  `python -m quadsim.run` on the paper's Category 5 hurricane case (configs/hurricane_cat5.yaml), open loop as the
  paper flies it: at seed 0 the vehicle reaches the ground (status crashed), at seed 5 it stays airborne for 60 s;
  the gust record is drawn for the whole duration, so a 10 s run at seed 0 is not the first part of the 60 s one.
guide: README "Quick start" and "Running and comparing filters".
parts:
  - name: quick_start
    about: The quick-start command at seed 0 and at seed 5.
    run: {filter: ukf, seed: [0, 5], duration: 60}
  - name: short_run
    about: Seed 0 over 10 s.
    run: {filter: ukf, seed: 0, duration: 10}
  - name: all_filters
    about: "`--filter all`: every registered estimator on the same data, seed 5."
    run: {filter: all, seed: 5, duration: 60}
  - name: paper_presets
    about: The paper's tuned presets (configs/filters/) against the defaults, seed 5, 30 s.
    run: {filter: ekf, params: configs/filters/paper_ekf_j1.yaml, seed: 5, duration: 30}
  - name: paper_pf_preset
    run: {filter: pf, params: configs/filters/paper_pf.yaml, seed: 0, duration: 30}
