# Parameters of padai_sim/sim_node (defaults; the descriptions are the node's own).
# Use: python -m padai_sim.sim_node --ros-args --params-file padai_sim/config/sim_node.param.yaml
/**:
  ros__parameters:
    # shipped scenario name or path to a YAML file
    scenario: 't_intersection'
    # mode of the autostarted episode ('': drawn from the seed)
    mode: ''
    # seed of the autostarted episode
    seed: 0
    # start an episode at start-up (else wait for reset_episode)
    autostart: false
    # advance only when the trajectory for the current step came
    lockstep: true
    # lockstep: wall time to wait for a trajectory before braking for the step [s]
    lockstep_timeout_s: 10.0
    # real time: steps per second of wall time
    rate_hz: 10.0
    # real time: a trajectory older than this (sim time) is not followed; the ego brakes in lane
    # [s]
    stale_after_s: 0.3
    # frame of every pose
    frame_id: 'map'
    # follow Autoware's autoware_planning_msgs/Trajectory on /padai/ego/autoware_trajectory too:
    # 'auto' (where that package is importable), 'required' (it must be), 'disabled'
    autoware: 'auto'
