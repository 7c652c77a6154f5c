# The representative week of thesis Table 4.1, made by make_week.py with SUMO 1.15.
# Assumptions: README.md beside this file.
name: representative week (Table 4.1)
description: >-
  Nine round trips, 36 route occurrences; seeded SUMO corridors per trip, one SUMO run
  per occurrence at its own departure time; every standstill a stop sign.
days:
  - name: Monday
    weekend: false
    trips:
      - {label: H2W1, route: routes/01-H2W1.yaml, to: work, to_kind: work}
      - {label: W2H1, route: routes/02-W2H1.yaml, to: home, to_kind: home}
      - {label: H2Gym1, route: routes/03-H2Gym1.yaml, to: gym, to_kind: other}
      - {label: Gym2H1, route: routes/04-Gym2H1.yaml, to: home, to_kind: home}
  - name: Tuesday
    weekend: false
    trips:
      - {label: H2W2, route: routes/05-H2W2.yaml, to: work, to_kind: work}
      - {label: W2L1, route: routes/06-W2L1.yaml, to: lunch, to_kind: other}
      - {label: L2W1, route: routes/07-L2W1.yaml, to: work, to_kind: work}
      - {label: W2H2, route: routes/08-W2H2.yaml, to: home, to_kind: home}
      - {label: H2Gym2, route: routes/09-H2Gym2.yaml, to: gym, to_kind: other}
      - {label: Gym2H2, route: routes/10-Gym2H2.yaml, to: home, to_kind: home}
  - name: Wednesday
    weekend: false
    trips:
      - {label: H2W3, route: routes/11-H2W3.yaml, to: work, to_kind: work}
      - {label: W2PT1, route: routes/12-W2PT1.yaml, to: physical therapy, to_kind: other}
      - {label: PT2W1, route: routes/13-PT2W1.yaml, to: work, to_kind: work}
      - {label: W2H3, route: routes/14-W2H3.yaml, to: home, to_kind: home}
  - name: Thursday
    weekend: false
    trips:
      - {label: H2W4, route: routes/15-H2W4.yaml, to: work, to_kind: work}
      - {label: W2L2, route: routes/16-W2L2.yaml, to: lunch, to_kind: other}
      - {label: L2W2, route: routes/17-L2W2.yaml, to: work, to_kind: work}
      - {label: W2H4, route: routes/18-W2H4.yaml, to: home, to_kind: home}
      - {label: H2Ph1, route: routes/19-H2Ph1.yaml, to: pharmacy, to_kind: other}
      - {label: Ph2H1, route: routes/20-Ph2H1.yaml, to: home, to_kind: home}
  - name: Friday
    weekend: false
    trips:
      - {label: H2W5, route: routes/21-H2W5.yaml, to: work, to_kind: work}
      - {label: W2L3, route: routes/22-W2L3.yaml, to: lunch, to_kind: other}
      - {label: L2W3, route: routes/23-L2W3.yaml, to: work, to_kind: work}
      - {label: W2H5, route: routes/24-W2H5.yaml, to: home, to_kind: home}
      - {label: H2Gym3, route: routes/25-H2Gym3.yaml, to: gym, to_kind: other}
      - {label: Gym2H3, route: routes/26-Gym2H3.yaml, to: home, to_kind: home}
  - name: Saturday
    weekend: true
    trips:
      - {label: H2Park1, route: routes/27-H2Park1.yaml, to: park, to_kind: public}
      - {label: Park2H1, route: routes/28-Park2H1.yaml, to: home, to_kind: home}
      - {label: H2HW1, route: routes/29-H2HW1.yaml, to: hardware store, to_kind: public}
      - {label: HW2H1, route: routes/30-HW2H1.yaml, to: home, to_kind: home}
      - {label: H2Gym4, route: routes/31-H2Gym4.yaml, to: gym, to_kind: other}
      - {label: Gym2H4, route: routes/32-Gym2H4.yaml, to: home, to_kind: home}
  - name: Sunday
    weekend: true
    trips:
      - {label: H2Gr1, route: routes/33-H2Gr1.yaml, to: grocery store, to_kind: public}
      - {label: Gr2H1, route: routes/34-Gr2H1.yaml, to: home, to_kind: home}
      - {label: H2E1, route: routes/35-H2E1.yaml, to: event, to_kind: public}
      - {label: E2H1, route: routes/36-E2H1.yaml, to: home, to_kind: home}
