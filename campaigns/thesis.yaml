# The whole study of thesis ch. 5: the representative week of Table 4.1 (36 routes, 393 km),
# 1,102 charging variations, both modes, γ = 0.3, full = 70 %, SoC_T = 26 %, the §3.2 grid.
#   550 realistic weeks: Algorithm 4.1 with Table 4.2's probabilities, 50 for each of 1-11
#       charges a week (§5.2);
#   552 extended weeks: 12-36 charges placed uniformly among the 36 route ends, 552 spread
#       evenly over the 25 frequencies: 23 each for 12-13 charges, 22 each for 14-36.
# `phevlab run campaigns/thesis.yaml --out out/thesis`. Measured (commit e982417, `phevlab bench
# campaign` on a quiet 2-core machine): 37 jobs, 530,685 backward stages solved against 86,650,810
# for a plain per-variation solve (163x fewer), 3,017,858 forward stages; 343.5 s wall and 658.3 s
# CPU through the embedded service, 319.9 s and 635.9 s in process. `--dry-run` prints the plan
# and what `max_job_percent` (absent here: the least work) would buy on more machines.
#
# thesis-coarse.yaml is the same study on quick.yaml's coarse grid (SoC every 2.5 %, speed every
# 2 m/s, a every 0.6 m/s², 10 engine powers, ds = 20 m): about 30 times less work, for machines
# where the thesis grid takes too long.
name: thesis
description: >-
  Thesis ch. 4-5: 1,102 weekly charging variations on the representative week, route by route
  and grouped, on the thesis's DP grid.
vehicle: builtin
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
