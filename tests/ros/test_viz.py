"""viz_node: stack messages from a test publisher end up in the .rrd; bad ones are dropped."""

import time

import pytest

pytestmark = [
    # lark, which the ROS message packages pull in, still uses the sre_* modules 3.11 deprecates.
    pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning"),
]

# Benchmark v1's crossroad: its two cars are on the road, hidden, from the first step.
SCENARIO, MODE, SEED, STEPS = 'v1/crossroad', 'both', 1, 5


@pytest.fixture
def viz(ros_interfaces, tmp_path):
    """(VizNode saving to an .rrd, a publisher node, rclpy executor, .rrd path)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from padai_bringup.viz_node import VizNode

    path = tmp_path / 'viz.rrd'
    rclpy.init(args=['--ros-args', '-p', 'mode:=save', '-p', f'path:={path}'])
    node = VizNode()
    feeder = rclpy.create_node('viz_test_feeder')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(feeder)
    yield node, feeder, executor, path
    executor.shutdown()
    feeder.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown()


def spin_until(executor, done, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


def step_messages(sim, obs, planner, predictor):
    """(topic, message) of every stack stream for the simulator's current step."""
    from padai_msgs import msg as pm
    from padai_ros import convert, topics

    t, world, spec = obs.t_s, sim.world(), sim.scenario.ego
    traj = planner.plan(obs)
    decision = pm.Decision(planner='constant_speed', target_speed_mps=float(traj.v_mps[-1]),
                           num_candidates=1, rss_verdict=pm.Decision.SAFE,
                           compute_time_s=1e-3)
    decision.header.stamp = convert.stamp(t)
    return [
        (topics.EGO_STATE, convert.ego_state_msg(obs.ego, spec.length_m, spec.width_m)),
        (topics.AGENTS, convert.agents_msg(t, world)),
        (topics.DYNAMIC_OCCLUDERS, convert.occluders_msg(
            t, world.footprints, world.ids, pm.Occluder.DYNAMIC_VEHICLE)),
        (topics.VISIBLE_REGION, convert.visible_region_msg(
            t, obs.sensor_xy, sim.scenario.sensor.range_m, obs.visible_region)),
        (topics.OBSERVED_AGENTS, convert.observed_agents_msg(t, obs.agents)),
        (topics.PREDICTIONS, convert.predictions_msg(t, predictor.predict(
            obs.agents, t, 3.0, 0.1))),
        (topics.TRAJECTORY, convert.trajectory_msg(traj, t)),
        (topics.DECISION, decision),
    ], traj


def test_viz_node_logs_the_stack_and_drops_a_malformed_message(viz, capfd):
    from padai.planners import make_planner
    from padai.prediction.predictor import ConstantVelocityPredictor
    from padai.sim.simulator import Simulator
    from padai.tools import rerun_log as rl
    from padai.world.scenario import load_scenario
    from padai_msgs import msg as pm
    from padai_ros import convert, qos, topics

    node, feeder, executor, path = viz
    sim = Simulator(load_scenario(SCENARIO))
    planner, predictor = make_planner('constant_speed'), ConstantVelocityPredictor()
    planner.reset(sim.scenario)
    obs = sim.reset(MODE, SEED)
    kinds = {topics.EGO_STATE: pm.EgoState, topics.AGENTS: pm.AgentArray,
             topics.DYNAMIC_OCCLUDERS: pm.OccluderArray, topics.VISIBLE_REGION: pm.VisibleRegion,
             topics.OBSERVED_AGENTS: pm.ObservedAgentArray, topics.PREDICTIONS: pm.PredictionArray,
             topics.TRAJECTORY: pm.Trajectory, topics.DECISION: pm.Decision}
    pubs = {topic: feeder.create_publisher(kind, topic, qos.STEP) for topic, kind in kinds.items()}
    pubs[topics.MAP] = feeder.create_publisher(pm.LaneMap, topics.MAP, qos.LATCHED)
    pubs[topics.STATIC_OCCLUDERS] = feeder.create_publisher(pm.OccluderArray,
                                                            topics.STATIC_OCCLUDERS, qos.LATCHED)
    assert spin_until(executor, lambda: all(p.get_subscription_count() > 0
                                            for p in pubs.values())), 'no discovery'
    pubs[topics.MAP].publish(convert.lane_map_msg(sim.road))
    pubs[topics.STATIC_OCCLUDERS].publish(convert.occluders_msg(
        0.0, sim.buildings, range(len(sim.buildings)), pm.Occluder.STATIC_BUILDING))
    truth = []
    for k in range(STEPS):
        if k == 2:  # a malformed ego state between two good steps
            bad = convert.ego_state_msg(obs.ego, 4.5, 1.8)
            bad.pose.orientation.z = bad.pose.orientation.w = 0.0
            pubs[topics.EGO_STATE].publish(bad)
        msgs, traj = step_messages(sim, obs, planner, predictor)
        for topic, msg in msgs:
            pubs[topic].publish(msg)
        truth.append(sim.record.steps[-1])
        obs = sim.step(traj).observation
        spin_until(executor, lambda: False, timeout_s=0.2)
    spin_until(executor, lambda: False, timeout_s=1.0)
    node.destroy_node()  # flushes the recording
    assert 'pose.orientation' in capfd.readouterr().err  # the warning names the field

    entities = rl.read_rrd(path)
    for entity in ['/world/map/centerlines', '/world/map/edges', '/world/buildings',
                   '/world/ego', '/world/agents/observed', '/world/agents/hidden',
                   '/world/visibility/area', '/world/predictions', '/world/plan/chosen',
                   '/decision/rss', '/series/speed/ego', '/series/plan_time/ms']:
        assert entity in entities, entity
    # Every good ego state is logged, the bad one is not, and the node went on after it.
    ego_times = sorted(t.total_seconds() for t in rl.column(entities['/world/ego'], 'sim_time'))
    assert ego_times == pytest.approx([st.t_s for st in truth])
    hidden = rl.column(entities['/world/agents/hidden'], 'Boxes3D:labels')
    assert len(hidden) == STEPS
    assert [sorted(h or []) for h in hidden] == [
        sorted(f'{i} hidden' for i in st.agent_ids[~st.observed]) for st in truth]
    assert any(hidden)  # crossroad 'both' starts with its two cars hidden


def test_viz_node_exits_saying_so_when_its_viewer_dies(viz):
    """A spawned viewer that exits (here a stand-in process that exits with code 3): the node
    stops with that reason, for padai stack up to report."""
    import subprocess
    node, _, _, _ = viz
    node.viewer = subprocess.Popen(['sh', '-c', 'exit 3'])
    node.viewer.wait()
    with pytest.raises(SystemExit, match='viewer exited with code 3'):
        node.check_viewer()


def test_episodes_follow_each_other_on_the_timeline(ros_interfaces):
    """Sim time starts again at 0 each episode; the viz node's timeline puts episode 2 one
    second after episode 1's last step, and drops a late message of episode 1."""
    from padai_bringup.viz_node import EPISODE_GAP_S, RunTime
    run = RunTime()
    first = [run(0.1 * k) for k in range(151)]  # 0 .. 15 s
    assert first == [0.1 * k for k in range(151)]
    assert run(0.0) == pytest.approx(15.0 + EPISODE_GAP_S)  # episode 2 starts
    assert run(15.0) is None  # episode 1's tail, late
    assert run(0.1) == pytest.approx(16.1) and run(2.0) == pytest.approx(18.0)
    assert run(0.0) == pytest.approx(18.0 + EPISODE_GAP_S)  # episode 3: after 16 + 2 s
