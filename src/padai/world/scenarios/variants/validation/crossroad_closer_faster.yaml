# Variant of crossroad.yaml (scripts/make_variants.py writes it; training never sees it): buildings 1 m closer to both roads and crossing cars at 10-16 m/s (8-15), for validation.
# Occluded crossroad: buildings on all four corners; crossing cars from the left (southbound) and
# from the right (northbound) emerge from behind them.
name: crossroad_closer_faster
description: Four-way crossing with buildings on every corner; cars emerge from either side.
timing: trigger                   # benchmark v2: hidden agents timed at a trigger (ArrivalSpec)
dt_s: 0.1
timeout_s: 25.0
sensor:
  range_m: 80.0
  mount_x_m: 1.0
lanes:
  - id: main_e          # ego lane
    centerline: [[-150.0, -1.75], [100.0, -1.75]]
    width_m: 3.5
    speed_limit_mps: 13.9
  - id: main_w
    centerline: [[100.0, 1.75], [-150.0, 1.75]]
    width_m: 3.5
    speed_limit_mps: 13.9
  - id: north           # northbound, comes from the ego's right
    centerline: [[1.75, -120.0], [1.75, 120.0]]
    width_m: 3.5
    speed_limit_mps: 13.9
  - id: south           # southbound, comes from the ego's left
    centerline: [[-1.75, 120.0], [-1.75, -120.0]]
    width_m: 3.5
    speed_limit_mps: 13.9
buildings:
  - id: 1
    polygon: [[-60.0, -60.0], [-4.5, -60.0], [-4.5, -4.5], [-60.0, -4.5]]
  - id: 2
    polygon: [[4.5, -60.0], [60.0, -60.0], [60.0, -4.5], [4.5, -4.5]]
  - id: 3
    polygon: [[-60.0, 4.5], [-4.5, 4.5], [-4.5, 60.0], [-60.0, 60.0]]
  - id: 4
    polygon: [[4.5, 4.5], [60.0, 4.5], [60.0, 60.0], [4.5, 60.0]]
ego:
  route: [main_e]
  start_s_m: 80.0                 # x = -70
  start_speed_mps: [9.0, 11.0]
  goal_s_m: 190.0                 # x = 40
  limits:
    accel_max_mps2: 3.5
    brake_max_mps2: 8.0
    curvature_max_1pm: 0.2
    fallback_decel_mps2: 4.0
agents: []
modes:
  none:
    description: no crossing traffic
    agents: []
  left:
    description: one car from the left
    agents:
      - &from_left
        name: from_left
        route: [south]
        desired_speed_mps: [10.0, 16.0]
        reactive: false                 # a scripted actor: never brakes for the ego
        arrival: {offset_s: [-1.0, 1.0], trigger_within_m: [25.0, 40.0]}
  right:
    description: one car from the right
    agents:
      - &from_right
        name: from_right
        route: [north]
        desired_speed_mps: [10.0, 16.0]
        reactive: false
        arrival: {offset_s: [-1.0, 1.0], trigger_within_m: [25.0, 40.0]}
  both:
    description: a car from the left, then one from the right
    agents:
      - <<: *from_left
        arrival: {offset_s: [-1.5, 0.5], trigger_within_m: [25.0, 40.0]}
      - <<: *from_right
        arrival: {offset_s: [0.0, 2.0], trigger_within_m: [25.0, 40.0]}
