# Variant of t_intersection.yaml (scripts/make_variants.py writes it; training never sees it): a 38 m sensor range (80 m), for validation.
# Occluded T-intersection: the ego drives straight through on the main road (eastbound, right-
# hand traffic); a side road joins from the right, hidden by buildings on both of its corners.
# A car from the side road turns left across the ego lane.
name: t_intersection_sensor_38
description: Ego drives through a T-junction; buildings hide the side road on the right.
timing: trigger                   # benchmark v2: hidden agents timed at a trigger (ArrivalSpec)
dt_s: 0.1
timeout_s: 25.0
sensor:
  range_m: 38.0
  mount_x_m: 1.0
lanes:
  - id: main_e          # ego lane, y = -1.75, x from -150 to 100
    centerline: [[-150.0, -1.75], [100.0, -1.75]]
    width_m: 3.5
    speed_limit_mps: 13.9
  - id: main_w
    centerline: [[100.0, 1.75], [-150.0, 1.75]]
    width_m: 3.5
    speed_limit_mps: 13.9
  - id: side_in         # northbound on the side road, up to the junction
    centerline: [[1.75, -120.0], [1.75, -3.5]]
    width_m: 3.5
    speed_limit_mps: 13.9
    successors: [side_left]
  - id: side_left       # left turn across the ego lane into the westbound lane
    centerline: [[1.75, -3.5], [1.75, 1.75], [-60.0, 1.75]]
    width_m: 3.5
    speed_limit_mps: 13.9
    fillet_m: 5.25
  - id: side_out
    centerline: [[-1.75, -3.5], [-1.75, -120.0]]
    width_m: 3.5
    speed_limit_mps: 13.9
junctions:
  - polygon: [[-3.5, -3.5], [3.5, -3.5], [3.5, 3.5], [-3.5, 3.5]]
buildings:
  - id: 1               # south-west corner: hides the side road from the approaching ego
    polygon: [[-60.0, -60.0], [-5.5, -60.0], [-5.5, -5.5], [-60.0, -5.5]]
  - id: 2               # south-east corner
    polygon: [[5.5, -60.0], [60.0, -60.0], [60.0, -5.5], [5.5, -5.5]]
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
    description: nobody on the side road
    agents: []
  early:
    description: a car emerges just before the ego arrives and does not yield
    agents:
      - &side
        name: side_car
        route: [side_in, side_left]
        desired_speed_mps: [8.0, 15.0]
        reactive: false                 # a scripted actor: never brakes for the ego
        arrival: {offset_s: [-1.0, 0.3], trigger_within_m: [25.0, 40.0]}
  late:
    description: a car emerges just after the ego would have passed and does not yield
    agents:
      - <<: *side
        arrival: {offset_s: [-0.5, 1.5], trigger_within_m: [25.0, 40.0]}
  yielding:
    description: a car emerges and waits at its stop line while the ego is close
    agents:
      - <<: *side
        arrival: {offset_s: [-1.0, 1.0], trigger_within_m: [25.0, 40.0]}
        reactive: true                  # it looks at the ego: it waits at its stop line
        yielding: true
        stop_line_s_m: 114.0
        gap_acceptance_s: 4.0
