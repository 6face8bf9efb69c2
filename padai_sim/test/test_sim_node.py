"""`colcon test` of padai_sim: the sim node answers a reset and follows a plan in lockstep.

The project's full node tests are `tests/ros/` (`make test`); these are the package's own, so
that `colcon test` and `colcon test-result --verbose` show real tests of each package.
"""

import rclpy
from rclpy.executors import SingleThreadedExecutor

from padai_msgs import msg as pm
from padai_msgs.srv import ResetEpisode
from padai_ros import convert, qos, topics
from padai_ros.testing import private_context, spin_until
from padai_sim.sim_node import SimNode


def test_sim_node_resets_and_steps_on_a_plan():
    with private_context() as context:
        sim = SimNode(context=context)
        probe = rclpy.create_node('colcon_test_probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        for node in (sim, probe):
            executor.add_node(node)
        statuses, egos = [], []
        probe.create_subscription(pm.EpisodeStatus, topics.EPISODE_STATUS, statuses.append,
                                  qos.OBSERVER)
        probe.create_subscription(pm.EgoState, topics.EGO_STATE, egos.append, qos.OBSERVER)
        plans = probe.create_publisher(pm.Trajectory, topics.TRAJECTORY, qos.COMMAND)
        reset = probe.create_client(ResetEpisode, topics.RESET_EPISODE)
        spin_until(executor, lambda: reset.service_is_ready() and plans.get_subscription_count(),
                   what='discovery')
        future = reset.call_async(ResetEpisode.Request(scenario='t_intersection', mode='none',
                                                       seed=0))
        spin_until(executor, future.done, what='the reset answer')
        assert future.result().success, future.result().message
        spin_until(executor, lambda: bool(egos) and bool(statuses), what='step 0')
        ego = convert.ego_state_from_msg(egos[-1])
        plans.publish(convert.trajectory_msg(convert.stop_trajectory(ego, 1.0), ego.t_s))
        spin_until(executor, lambda: len(statuses) >= 2, what='step 1')
        assert (statuses[1].step, statuses[1].refused) == (1, '')
        for node in (sim, probe):
            node.destroy_node()
