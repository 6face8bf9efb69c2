# The Pad-AI stack as `padai stack up` starts it (format: padai_ros/stack.py's docstring).
# ${...} are the run's variables, from the command line: scenario, mode, seed, planner,
# checkpoint, lockstep, rerun, rerun_path, record, external_planner, gate, gated_trajectory,
# gate_closed_path, gate_closed_autoware, python. A parameter that is exactly an unset variable (no --mode, no
# --checkpoint) is not passed, so the node's own default holds; nor is a remapping to one.

orchestrator:
  ready_timeout_s: 60.0       # nodes started -> graph connected [s]
  episode_timeout_s: 600.0    # reset -> terminal status, wall clock [s]
  # Each needs a publisher and a subscriber before the first episode (the orchestrator
  # subscribes to the status, ego state and decision topics itself). Not the predictions:
  # only planner:=padai subscribes to them. With --external-planner the planner node's outputs
  # are not waited for, but a publisher on /padai/planning/trajectory or
  # /padai/ego/path_command is (padai_ros/stack.py: PLANNER_OUTPUTS, PLAN_TOPICS). With --gate
  # /padai/gate/trajectory is waited for too (GATE_TOPICS).
  connected_topics:
    - /padai/episode/status
    - /padai/ego/state
    - /padai/agents
    - /padai/perception/visible_region
    - /padai/perception/observed_agents
    - /padai/planning/trajectory
    - /padai/planning/decision

nodes:
  - name: sim
    module: padai_sim.sim_node
    parameters:
      scenario: ${scenario}
      mode: ${mode}
      seed: ${seed}
      lockstep: ${lockstep}
    # With --gate the sim follows the gate's output only (the path command and the Autoware
    # input go to topics nobody publishes); without, these variables are unset and nothing is
    # remapped.
    remappings:
      /padai/planning/trajectory: ${gated_trajectory}
      /padai/ego/path_command: ${gate_closed_path}
      /padai/ego/autoware_trajectory: ${gate_closed_autoware}
  - name: visibility
    module: padai_planner.visibility_node
    parameters:
      use_sim_time: true
  - name: prediction
    module: padai_planner.prediction_node
    parameters:
      use_sim_time: true
  - name: planner
    module: padai_planner.planner_node
    disabled_if: external_planner   # an outside node plans instead
    parameters:
      planner: ${planner}
      checkpoint: ${checkpoint}
      scenario: ${scenario}     # load the model before the first episode
      use_sim_time: true
  - name: gate
    module: padai_planner.gate_node
    enabled_if: gate          # the safety gate between the planner and the sim
    parameters:
      lockstep: ${lockstep}
      use_sim_time: true
  - name: viz
    module: padai_bringup.viz_node
    enabled_if: rerun
    restart: on-failure       # a viewer that went away must not end the run
    parameters:
      mode: ${rerun}
      path: ${rerun_path}
      use_sim_time: true
  - name: record
    module: padai_bringup.record_node
    enabled_if: record
    parameters:
      output: ${record}
      # Bag time is wall time: sim time starts again at 0 every episode, which would mix the
      # episodes of a run in the bag's time order (and break reading a killed bag, which needs
      # messages in order). Each message keeps its step's sim time in its header.
      use_sim_time: false
      # Subscribed at start (with their types), so nothing is missed while topics are
      # discovered.
      topics: [/clock, /padai/map, /padai/occluders/static, /padai/occluders/dynamic,
               /padai/agents, /padai/ego/state, /padai/episode/status,
               /padai/perception/visible_region, /padai/perception/observed_agents,
               /padai/perception/predictions, /padai/planning/trajectory, /padai/planning/path,
               /padai/planning/decision, /padai/gate/trajectory, /padai/gate/verdict]
      types: [rosgraph_msgs/msg/Clock, padai_msgs/msg/LaneMap, padai_msgs/msg/OccluderArray,
              padai_msgs/msg/OccluderArray, padai_msgs/msg/AgentArray, padai_msgs/msg/EgoState,
              padai_msgs/msg/EpisodeStatus, padai_msgs/msg/VisibleRegion,
              padai_msgs/msg/ObservedAgentArray, padai_msgs/msg/PredictionArray,
              padai_msgs/msg/Trajectory, nav_msgs/msg/Path, padai_msgs/msg/Decision,
              padai_msgs/msg/Trajectory, padai_msgs/msg/GateVerdict]
