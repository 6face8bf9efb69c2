"""`colcon test` of padai_planner: the visibility node turns a sim step into a visible region,
and the planner node (constant speed) answers a full step with a trajectory of its stamp.

The project's full node tests are `tests/ros/` (`make test`)."""

import rclpy
from rclpy.executors import SingleThreadedExecutor

from padai.planners import make_planner
from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario
from padai_msgs import msg as pm
from padai_planner.planner_node import PlannerNode
from padai_planner.visibility_node import VisibilityNode
from padai_ros import convert, qos, topics
from padai_ros.testing import private_context, spin_until


def step_messages():
    """Step 0 of a crossroad episode as the sim node publishes it."""
    sim = Simulator(load_scenario('crossroad'))
    obs = sim.reset('none', 0)
    world, sc = sim.world(), sim.scenario
    status = pm.EpisodeStatus(scenario='crossroad', mode='none', seed=0, step=0, sim_time_s=0.0)
    status.header.stamp = convert.stamp(0.0)
    buildings = convert.occluders_msg(0.0, sim.buildings,
                                      [b.building_id for b in sc.buildings],
                                      pm.Occluder.STATIC_BUILDING)
    return obs, {
        topics.EGO_STATE: convert.ego_state_msg(obs.ego, sc.ego.length_m, sc.ego.width_m),
        topics.AGENTS: convert.agents_msg(0.0, world),
        topics.DYNAMIC_OCCLUDERS: convert.occluders_msg(0.0, world.footprints,
                                                        world.ids.tolist(),
                                                        pm.Occluder.DYNAMIC_VEHICLE),
        topics.EPISODE_STATUS: status}, buildings


def test_visibility_and_planner_nodes_answer_a_step():
    obs, msgs, buildings = step_messages()
    with private_context() as context:
        options = {'context': context, 'parameter_overrides': [
            rclpy.parameter.Parameter('planner', value='constant_speed')]}
        nodes = [VisibilityNode(context=context), PlannerNode(**options),
                 rclpy.create_node('colcon_test_probe', context=context)]
        probe = nodes[-1]
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        kinds = {topics.EGO_STATE: pm.EgoState, topics.AGENTS: pm.AgentArray,
                 topics.DYNAMIC_OCCLUDERS: pm.OccluderArray,
                 topics.EPISODE_STATUS: pm.EpisodeStatus}
        pubs = {t: probe.create_publisher(k, t, qos.STEP) for t, k in kinds.items()}
        latched = probe.create_publisher(pm.OccluderArray, topics.STATIC_OCCLUDERS, qos.LATCHED)
        latched.publish(buildings)
        regions, plans = [], []
        probe.create_subscription(pm.VisibleRegion, topics.VISIBLE_REGION, regions.append,
                                  qos.OBSERVER)
        probe.create_subscription(pm.Trajectory, topics.TRAJECTORY, plans.append, qos.OBSERVER)
        both = (topics.EGO_STATE, topics.EPISODE_STATUS)  # the visibility and planner nodes'
        spin_until(executor, lambda: all(p.get_subscription_count() >= (2 if t in both else 1)
                                         for t, p in pubs.items()), what='discovery')
        spin_until(executor, lambda: nodes[0].buildings is not None, what='the buildings')
        for topic, msg in msgs.items():
            pubs[topic].publish(msg)
        spin_until(executor, lambda: bool(regions) and bool(plans), what='region and plan')
        for node in nodes:
            node.destroy_node()
    assert convert.seconds(plans[0].header.stamp) == 0.0
    want = make_planner('constant_speed')
    want.reset(obs.scenario)
    assert len(plans[0].points) == len(want.plan(obs).t_s)
