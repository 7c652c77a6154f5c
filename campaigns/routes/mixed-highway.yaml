# A highway-containing route of about 15 km, for building benchmark routes: a suburban start
# (35/45 mph), an interstate section at 65 mph with an on- and off-ramp (55 mph), and an arterial
# finish. Synthetic (not from the thesis), in the spirit of its Mixed Routes; few stops, flat
# except a gentle overpass grade on the interstate (±2 %), so the grade path is exercised too.
name: mixed highway
description: Synthetic 15 km suburban-interstate-arterial route, 35-65 mph, four stops.
length_m: 15000
speed_limits:
  - {from_m: 0, limit_mph: 35}
  - {from_m: 900, limit_mph: 45}
  - {from_m: 2600, limit_mph: 55}    # on-ramp
  - {from_m: 3200, limit_mph: 65}    # interstate
  - {from_m: 11400, limit_mph: 55}   # off-ramp
  - {from_m: 12000, limit_mph: 45}
  - {from_m: 14100, limit_mph: 35}
stops:
  - {at_m: 900, kind: stop_sign}
  - {at_m: 2600, kind: traffic_light, dwell_s: 15}
  - {at_m: 12000, kind: traffic_light, dwell_s: 15}
  - {at_m: 14100, kind: stop_sign}
grade:
  - {at_m: 6000, percent: 0}
  - {at_m: 6300, percent: 2}
  - {at_m: 6600, percent: 0}
  - {at_m: 6900, percent: -2}
  - {at_m: 7200, percent: 0}
