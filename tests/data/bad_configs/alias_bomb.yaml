# Nested anchors and aliases (a 'billion laughs' file): expanded, `name` would hold 10^9 strings.
# The loader must refuse it at parse time, without expanding it (even to report the error).
wind:
  model: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]
  altitude_m: &l1 [*l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0]
  w20_mps: &l2 [*l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1]
  airspeed_mps: &l3 [*l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2]
  sigma_u_mps: &l4 [*l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3]
  sigma_w_mps: &l5 [*l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4]
  length_u_m: &l6 [*l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5]
  length_w_m: &l7 [*l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6]
  paper_zeta: &l8 [*l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7]
name: *l8
