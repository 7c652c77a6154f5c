# A short urban route for fast tests: about 1.5 km, 25 and 35 mph, two stops inside the route.
# Synthetic (not from the thesis); flat. Driving it at the limits with 1.5 m/s² takes about 2 minutes.
name: short urban
description: Synthetic 1.5 km urban test route, 25/35 mph, one stop sign and one traffic light.
length_m: 1500
speed_limits:
  - {from_m: 0, limit_mph: 25}
  - {from_m: 300, limit_mph: 35}
  - {from_m: 1150, limit_mph: 25}
stops:
  - {at_m: 300, kind: stop_sign}
  - {at_m: 900, kind: traffic_light, dwell_s: 10}
