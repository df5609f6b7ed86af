title: The particle filters at Category 5
about: >
  The bootstrap PF, the regularised PF and the Rao-Blackwellised PF on the paper's Category 5 case, open loop,
  at 1000 particles (RBPF also 200), beside the UKF: position RMSE and consistency (mean NEES).
guide: README "Filters" (RPF, RBPF).
size: >
  The README's RPF figures were measured with 10 seeds x 30 s, its RBPF figures with 30 seeds x 30 s. Here 4
  seeds x 30 s for all, so that the study runs in about 10 minutes on a 2-core machine.
parts:
  - name: pf_rpf
    campaign:
      filter: [ukf, pf, rpf]
      params: [pf=studies/params/pf_1000.yaml, rpf=studies/params/rpf_1000.yaml]
      seeds: 4
      duration: 30
  - name: rbpf_200
    campaign: {filter: [rbpf], params: [rbpf=studies/params/rbpf_200.yaml], seeds: 4, duration: 30}
  - name: rbpf_1000
    campaign: {filter: [rbpf], params: [rbpf=studies/params/rbpf_1000.yaml], seeds: 4, duration: 30}
