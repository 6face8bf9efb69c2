"""padai_ros.convert: messages carry the core's data exactly, and malformed ones are named."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message

from padai.planners import make_planner
from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario
from padai_msgs import msg as pm
from padai_ros import convert
from padai_ros.convert import BadMessage


@settings(max_examples=2000, deadline=None)
@given(st.floats(-math.pi, math.pi).filter(lambda y: y == 0.0 or abs(y) > 1e-300))
def test_heading_survives_the_quaternion_exactly(yaw):
    # (Subnormal headings, below 1e-300 rad, come back as 0.)
    assert convert.quaternion_yaw(convert.yaw_quaternion(yaw)) == yaw


@given(st.integers(0, 10_000))
def test_simulation_time_survives_the_stamp_exactly(k):
    t = round(k * 0.1, 9)  # the simulator's clock
    assert convert.seconds(convert.stamp(t)) == t


def crossroad_episode(steps=65):
    """(sim, observations) of a crossroad episode where agents are seen."""
    sim = Simulator(load_scenario('crossroad'))
    planner = make_planner('constant_speed')
    planner.reset(sim.scenario)
    obs = [sim.reset('both', 3)]
    for _ in range(steps):
        obs.append(sim.step(planner.plan(obs[-1])).observation)
    return sim, planner, obs


def wire(msg):
    """A message through rclpy's serialisation (CDR) and back, as a subscriber takes it."""
    return deserialize_message(serialize_message(msg), type(msg))


def test_world_and_perception_round_trip_exactly():
    sim, _, observations = crossroad_episode()
    obs = observations[-1]
    assert obs.agents, 'the scene should have observed agents'
    ego = convert.ego_state_from_msg(convert.ego_state_msg(obs.ego, 4.5, 1.8))
    assert ego == obs.ego
    world = sim.world()
    feet = convert.occluders_from_msg(convert.occluders_msg(
        obs.t_s, world.footprints, world.ids.tolist(), pm.Occluder.DYNAMIC_VEHICLE))
    back = convert.agents_from_msg(convert.agents_msg(obs.t_s, world), feet)
    for a, b in ((back.ids, world.ids), (back.states, world.states), (back.accel, world.accel),
                 (back.footprints, world.footprints)):
        np.testing.assert_array_equal(a, b)
    assert back.classes == world.classes
    origin, range_m, poly = convert.visible_region_from_msg(wire(convert.visible_region_msg(
        obs.t_s, obs.sensor_xy, 100.0, obs.visible_region)))
    np.testing.assert_array_equal(poly, obs.visible_region)
    np.testing.assert_array_equal(origin, obs.sensor_xy)
    agents = convert.observed_agents_from_msg(wire(convert.observed_agents_msg(obs.t_s,
                                                                               obs.agents)))
    assert len(agents) == len(obs.agents)
    for a, b in zip(agents, obs.agents):
        np.testing.assert_array_equal(a.history, b.history)
        assert (a.agent_id, a.agent_class, a.x_m, a.y_m, a.yaw_rad, a.v_mps, a.a_mps2,
                a.length_m, a.width_m, a.time_since_seen_s) == (
                    b.agent_id, b.agent_class, b.x_m, b.y_m, b.yaw_rad, b.v_mps, b.a_mps2,
                    b.length_m, b.width_m, b.time_since_seen_s)


def test_trajectory_and_predictions_round_trip():
    _, planner, observations = crossroad_episode(10)
    obs = observations[-1]
    traj = planner.plan(obs)
    back = convert.trajectory_from_msg(wire(convert.trajectory_msg(traj, obs.t_s)))
    for name in ('x_m', 'y_m', 'yaw_rad', 'v_mps', 'a_mps2'):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    np.testing.assert_allclose(back.t_s, traj.t_s, atol=1e-9)  # integer nanoseconds

    from padai.prediction.predictor import ConstantVelocityPredictor
    preds = ConstantVelocityPredictor().predict(obs.agents, obs.t_s, 1.0, 0.1)
    sizes = {a.agent_id: (a.length_m, a.width_m) for a in obs.agents}
    got = convert.predictions_from_msg(wire(convert.predictions_msg(obs.t_s, preds)), sizes)
    assert len(got) == len(preds)
    for p, q in zip(got, preds):  # flat float64 arrays: the predictor's numbers, times too
        for name in ('t_s', 'x_m', 'y_m', 'yaw_rad', 'v_mps'):
            np.testing.assert_array_equal(getattr(p, name), getattr(q, name))
        assert (p.agent_id, p.probability, p.length_m, p.width_m) == (
            q.agent_id, q.probability, q.length_m, q.width_m)


def test_path_with_stamped_poses_becomes_a_trajectory():
    _, planner, observations = crossroad_episode(5)
    obs = observations[-1]
    traj = planner.plan(obs)
    back = convert.trajectory_from_path(convert.path_msg(traj, obs.t_s))
    np.testing.assert_array_equal(back.x_m, traj.x_m)
    np.testing.assert_allclose(back.t_s, traj.t_s, atol=1e-9)
    # Speeds come from the poses: a constant-speed plan gives its speed back.
    np.testing.assert_allclose(back.v_mps, traj.v_mps, rtol=1e-6)


def test_malformed_messages_name_the_field():
    ego = pm.EgoState()
    ego.pose.position.x = float('nan')
    with pytest.raises(BadMessage, match='pose'):
        convert.ego_state_from_msg(ego)
    with pytest.raises(BadMessage, match='polygon: expected at least 3 points'):
        convert.visible_region_from_msg(pm.VisibleRegion())
    with pytest.raises(BadMessage, match='polygon_x_m/polygon_y_m: expected arrays of one'):
        convert.visible_region_from_msg(pm.VisibleRegion(polygon_x_m=[0.0, 1.0, 1.0],
                                                         polygon_y_m=[0.0, 1.0]))
    o = pm.ObservedAgent(**{name: [1.0, 0.9] for name in convert.HISTORY_FIELDS})
    o.state.length_m, o.state.width_m = 4.0, 2.0
    with pytest.raises(BadMessage, match=r'agents\[0\].history_time_s: expected strictly'):
        convert.observed_agents_from_msg(pm.ObservedAgentArray(agents=[o]))
    o.history_time_s, o.history_yaw_rad = [0.9, 1.0], [0.0]
    with pytest.raises(BadMessage, match=r'agents\[0\].history_time_s/.*\[2, 2, 2, 2, 1\]'):
        convert.observed_agents_from_msg(pm.ObservedAgentArray(agents=[o]))
    o.history_yaw_rad = [0.0, float('nan')]
    with pytest.raises(BadMessage, match=r'agents\[0\].history_time_s/.*finite'):
        convert.observed_agents_from_msg(pm.ObservedAgentArray(agents=[o]))
    p = pm.PredictedTrajectory(agent_id=3, probability=1.0,
                               **{name: [0.0] for name in convert.PREDICTION_FIELDS})
    with pytest.raises(BadMessage, match=r'predictions\[0\].t_s/.*at least 2'):
        convert.predictions_from_msg(pm.PredictionArray(predictions=[p]), {3: (4.0, 2.0)})
    traj = pm.Trajectory(points=[pm.TrajectoryPoint(), pm.TrajectoryPoint()])
    with pytest.raises(BadMessage, match='strictly increasing time_from_start'):
        convert.trajectory_from_msg(traj)
    with pytest.raises(BadMessage, match='at least 2 stamped poses'):
        convert.trajectory_from_path(Path())
    q = pm.EgoState()
    q.pose.orientation.w = 0.0
    with pytest.raises(BadMessage, match='zero quaternion'):
        convert.ego_state_from_msg(q)


def test_stop_trajectory_brakes_to_a_standstill():
    _, _, observations = crossroad_episode(3)
    ego = observations[-1].ego
    traj = convert.stop_trajectory(ego, 4.0)
    assert traj.v_mps[0] == pytest.approx(ego.v_mps) and traj.v_mps[-1] == 0.0
    assert (np.diff(traj.v_mps) <= 1e-12).all()
    assert traj.t_s[0] == ego.t_s
