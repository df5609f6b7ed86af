# ukf_wind with the realistic vehicle's rotors as the truth has them: the inflow by blade elements and momentum
# theory per rotor (the disc area, pitch speed and arm come from the scenario's vehicle) and the 30 ms motor lag
# (states F_act, tau_act), heading for the rotors' clipped thrusts, and the rotor drag per rotor at the rotors' height
# (each rotor's own thrust and air velocity, and the drag's moment). Everything else is the filter's default on the
# scenario.
# Use: python -m quadsim.run --config configs/realistic/hold_mil_severe.yaml --filter ukf_wind \
#        --params studies/params/ukf_wind_aware.yaml
filter: ukf_wind
model:
  inflow_model: momentum
  motor_time_constant_s: 0.03
  rotor_drag_model: per_rotor
