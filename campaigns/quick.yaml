# A quick charging campaign: the first three days of the representative week (14 routes, the
# days of Table 4.3's sample), a few charging frequencies, a coarse DP grid. About a minute on a
# 2-core laptop after the build: `phevlab run campaigns/quick.yaml --out out/quick`.
name: quick
description: >-
  Three days of the representative week, Algorithm 4.1 with 1-6 charges (4 variations each), the
  extended placement with 7-12 charges, both modes, on a coarse grid (SoC every 2.5 %, speed every
  2 m/s, ds = 20 m); the thesis's grid is in thesis.yaml.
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
week: {routes: representative, days: 3}
charging:
  seed: 2017
  realistic: {frequencies: [1, 6], variations_per_frequency: 4}
  extended: {frequencies: [7, 12], variations: 6}
modes: [route_by_route, grouped]
outputs: {figures: true, sample: true}
