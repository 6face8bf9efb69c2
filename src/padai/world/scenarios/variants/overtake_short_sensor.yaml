# Variant of overtake.yaml (scripts/make_variants.py writes it; training never sees it): a 35 m sensor range (50 m); the oncoming cars triggered within 25-35 m.
# Two-lane overtake: an undivided road, one lane each way. A slow truck ahead in the ego lane
# hides both the ego's lane and the opposing lane ahead of it; oncoming cars may be behind it.
name: overtake_short_sensor
description: Undivided two-lane road; a slow truck hides oncoming traffic.
timing: trigger                   # benchmark v2: hidden agents timed at a trigger (ArrivalSpec)
dt_s: 0.1
timeout_s: 60.0
sensor:
  # 50 m (benchmark v1: 100 m). Once the ego edges ~1 m out it sees the opposing lane to the
  # sensor's range; at 100 m an oncoming car is seen ~3.7 s (closing at ~27 m/s) before it
  # arrives, enough for any planner to abort, so the hidden car never met EMP (3 % collisions
  # on seeds 1000-1099). At 50 m the ego alongside the truck cannot get back in time.
  range_m: 35.0
  mount_x_m: 1.0
lanes:
  - id: east            # the ego lane, x from -50 to 500 at y = 0
    centerline: [[-50.0, 0.0], [500.0, 0.0]]
    width_m: 3.5
    speed_limit_mps: 15.0
  - id: west            # the opposing lane
    centerline: [[500.0, 3.5], [-50.0, 3.5]]
    width_m: 3.5
    speed_limit_mps: 15.0
ego:
  route: [east]
  start_s_m: 50.0                 # x = 0
  start_speed_mps: [10.0, 12.0]
  goal_s_m: 250.0                 # x = 200
  lateral_offset_range_m: [0.0, 3.5]
  limits: &limits
    accel_max_mps2: 3.5
    brake_max_mps2: 8.0
    curvature_max_1pm: 0.2
    fallback_decel_mps2: 4.0
agents:
  - name: truck
    class: truck
    route: [east]
    length_m: 12.0
    width_m: 2.5
    start_s_m: [72.0, 80.0]       # centre 22-30 m ahead of the ego
    desired_speed_mps: [4.0, 6.0]
modes:
  none:
    description: no oncoming vehicle
    agents: []
  early:
    description: an oncoming car hidden behind the truck meets the overtaking ego
    agents:
      - &oncoming
        name: oncoming
        route: [west]
        desired_speed_mps: [8.0, 15.0]
        reactive: false                 # a scripted actor: never brakes for the ego
        arrival: {at_s_m: 440.0, offset_s: [-3.0, 3.0], trigger_within_m: [25.0, 35.0]}
  late:
    description: an oncoming car hidden behind the truck arrives as the overtake ends
    agents:
      - <<: *oncoming
        arrival: {at_s_m: 440.0, offset_s: [3.0, 9.0], trigger_within_m: [25.0, 35.0]}
  several:
    description: two oncoming cars, one after the other
    agents:
      - <<: *oncoming
        arrival: {at_s_m: 440.0, offset_s: [-3.0, 0.0], trigger_within_m: [25.0, 35.0]}
      - <<: *oncoming
        name: oncoming_2
        arrival: {at_s_m: 440.0, offset_s: [2.0, 8.0], trigger_within_m: [25.0, 35.0]}
