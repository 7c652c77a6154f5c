# The DP grid of thesis §3.2 (the default of `phevlab solve`).
ds_m: 10
soc: {min_percent: 20, max_percent: 90, step_percent: 1.25}
speed: {min_mps: 0, max_mps: 30, step_mps: 1}
accel: {min_mps2: -3, max_mps2: 2.4, step_mps2: 0.2}
engine_power: {max_kw: 133, points: 20}
