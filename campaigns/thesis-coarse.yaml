# The whole study of thesis ch. 5 on quick.yaml's coarse grid: the representative week of
# Table 4.1 (36 routes, 393 km), 1,102 charging variations, both modes, γ = 0.3, full = 70 %,
# SoC_T = 26 %.
#   550 realistic weeks: Algorithm 4.1 with Table 4.2's probabilities, 50 for each of 1-11
#       charges a week (§5.2);
#   552 extended weeks: 12-36 charges placed uniformly among the 36 route ends, 552 spread
#       evenly over the 25 frequencies: 23 each for 12-13 charges, 22 each for 14-36.
# `phevlab run campaigns/thesis-coarse.yaml --out out/thesis-coarse`; thesis.yaml runs it on
# the thesis's grid (about 30 times the work).
name: thesis-coarse
description: >-
  Thesis ch. 4-5: 1,102 weekly charging variations on the representative week, route by route
  and grouped, on quick.yaml's coarse grid.
vehicle: builtin
grid:
  ds_m: 20
  soc: {min_percent: 20, max_percent: 90, step_percent: 2.5}
  speed: {min_mps: 0, max_mps: 30, step_mps: 2}
  accel: {min_mps2: -3, max_mps2: 2.4, step_mps2: 0.6}
  engine_power: {max_kw: 133, points: 10}
gamma: 0.3
soc_full_percent: 70
soc_terminal_percent: 26
week: {routes: representative}
charging:
  seed: 2017
  realistic:
    frequencies: [1, 11]
    variations_per_frequency: 50
    probabilities: {weekday_home: 0.53, weekday_work: 0.47, weekend_home: 0.83, weekend_public: 0.17}
  extended: {frequencies: [12, 36], variations: 552}
modes: [route_by_route, grouped]
outputs: {figures: true, sample: true}
