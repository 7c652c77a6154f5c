# Route 19 — a mixed-urban loop, phevlab's RECONSTRUCTION of thesis Fig. 2.13a.
#
# The thesis (../shared/seed/thesis.txt §2.3.3) drives "Route 19", a real-world mixed-urban route in
# central Ohio whose speed limits (Fig. 2.13a) were collected with the TOMTOM mapping API. The
# figure itself is not in the text we have, so this file is OUR RECONSTRUCTION, not the route: a
# suburban Columbus, Ohio loop that leaves a subdivision (25 mph), follows a collector (35 mph) and
# an arterial (45 mph) to a divided state route (55 mph), and comes back the same way down to a
# residential street. What it is built to match:
#   * distance ≈ 8.7 km (Tables 2.3/2.4 give 8.6-8.9 km for the recorded drives);
#   * speed limits of 25, 35, 45 and 55 mph, the spread of Fig. 2.13a;
#   * 9 stops inside the route (3 stop signs, 6 traffic lights) plus rest at both ends; the thesis's
#     driver model treats traffic lights as stop signs and assumes free flow, so no dwell is set;
#   * travel time: driving at the limits with 1.5 m/s² acceleration and 1.5 m/s² braking takes
#     about 617 s (checked by the route tests), inside the 582-643 s of the thesis's DP solutions
#     (Table 3.1); its human drivers, who do not drive at the limits, took 725-775 s.
#   * flat: the thesis's drives and DP runs assume a flat road.
name: Route 19 (reconstruction)
description: >-
  Mixed-urban loop in suburban Columbus, Ohio, reconstructed to match the distance, speed-limit
  spread, stop count and travel times the thesis reports for its Route 19 (Fig. 2.13a, Tables 2.3,
  2.4 and 3.1). Not the surveyed route.
length_m: 8700
speed_limits:
  - {from_m: 0, limit_mph: 25}       # subdivision street
  - {from_m: 450, limit_mph: 35}     # collector
  - {from_m: 1650, limit_mph: 45}    # arterial
  - {from_m: 3300, limit_mph: 55}    # divided state route
  - {from_m: 5400, limit_mph: 45}    # arterial, back towards home
  - {from_m: 6500, limit_mph: 35}    # collector
  - {from_m: 7700, limit_mph: 25}    # residential street
stops:
  - {at_m: 450, kind: stop_sign}       # subdivision exit
  - {at_m: 1650, kind: traffic_light}  # collector / arterial
  - {at_m: 2600, kind: traffic_light}
  - {at_m: 3300, kind: traffic_light}  # onto the state route
  - {at_m: 5400, kind: traffic_light}  # off the state route
  - {at_m: 6200, kind: traffic_light}
  - {at_m: 7000, kind: traffic_light}
  - {at_m: 7700, kind: stop_sign}      # into the residential street
  - {at_m: 8200, kind: stop_sign}
  - {at_m: 8700, kind: stop_sign}      # destination (the route ends at rest anyway)
