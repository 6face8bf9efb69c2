"""The stack's nodes in one test process: own rclpy context, one executor, a probe node.

    with NodeStack(planner='emp') as stack:
        stack.reset('crossroad', 'both', 1000)
        statuses = stack.run_episode()

Everything spins in the calling thread (`spin_until`), so a test is deterministic in what it
waits for and never sleeps blindly.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from padai_msgs import msg as pm
from padai_msgs.srv import ResetEpisode
from padai_ros import qos, topics


def params(**values) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


class NodeStack:
    """sim, visibility, prediction, planner and gate nodes (any subset) plus a probe that
    records the episode status, decision and gate verdict streams. With the gate, the sim
    follows the gate's output only (remapped as `padai stack up --gate` does)."""

    ALL = ('sim', 'visibility', 'prediction', 'planner')

    def __init__(self, planner: str = 'constant_speed', sim: dict | None = None,
                 planner_params: dict | None = None, nodes: tuple[str, ...] = ALL,
                 gate: dict | None = None):
        from padai_planner.gate_node import GateNode
        from padai_planner.planner_node import PlannerNode
        from padai_planner.prediction_node import PredictionNode
        from padai_planner.visibility_node import VisibilityNode
        from padai_sim.sim_node import SimNode

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        gated = 'gate' in nodes
        remap = ['--ros-args', '-r', f'{topics.TRAJECTORY}:={topics.GATED_TRAJECTORY}',
                 '-r', f'{topics.EXTERNAL_PATH}:={topics.GATE_CLOSED_PATH}',
                 '-r', f'{topics.AUTOWARE_TRAJECTORY}:={topics.GATE_CLOSED_AUTOWARE}'
                 ] if gated else []
        make = {'sim': lambda: SimNode(context=self.context, cli_args=remap,
                                       parameter_overrides=params(**(sim or {}))),
                'gate': lambda: GateNode(context=self.context,
                                         parameter_overrides=params(**(gate or {}))),
                'visibility': lambda: VisibilityNode(context=self.context),
                'prediction': lambda: PredictionNode(context=self.context),
                'planner': lambda: PlannerNode(context=self.context, parameter_overrides=params(
                    planner=planner, **(planner_params or {})))}
        self.nodes = {name: make[name]() for name in nodes}
        self.probe = rclpy.create_node('probe', context=self.context)
        self.statuses: list = []
        self.decisions: list = []
        self.trajectories: list = []
        self.verdicts: list = []
        self.probe.create_subscription(pm.GateVerdict, topics.GATE_VERDICT, self.verdicts.append,
                                       qos.OBSERVER)
        self.probe.create_subscription(pm.EpisodeStatus, topics.EPISODE_STATUS,
                                       self.statuses.append, qos.OBSERVER)
        self.probe.create_subscription(pm.Decision, topics.DECISION, self.decisions.append,
                                       qos.OBSERVER)
        self.probe.create_subscription(pm.Trajectory, topics.TRAJECTORY,
                                       self.trajectories.append, qos.OBSERVER)
        for node in [*self.nodes.values(), self.probe]:
            self.executor.add_node(node)
        self.reset_client = self.probe.create_client(ResetEpisode, topics.RESET_EPISODE)

    def __enter__(self) -> 'NodeStack':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.executor.shutdown()
        for node in [*self.nodes.values(), self.probe]:
            node.destroy_node()
        rclpy.shutdown(context=self.context)

    def spin_until(self, done: Callable[[], bool], timeout_s: float = 30.0,
                   what: str = 'condition') -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what} not reached within {timeout_s} s')
            self.executor.spin_once(timeout_sec=0.05)

    def wait_connected(self, subscribers: int) -> None:
        """Until the status topic has `subscribers` readers (one per node that needs it and
        the probe)."""
        pub = self.nodes['sim'].pub_status
        self.spin_until(lambda: pub.get_subscription_count() >= subscribers, 10.0,
                        'discovery')

    def reset(self, scenario: str, mode: str, seed: int) -> None:
        self.spin_until(lambda: self.reset_client.service_is_ready(), 10.0, 'reset service')
        self.statuses.clear()
        self.decisions.clear()
        self.trajectories.clear()
        self.verdicts.clear()
        future = self.reset_client.call_async(
            ResetEpisode.Request(scenario=scenario, mode=mode, seed=seed))
        self.spin_until(future.done, 10.0, 'reset response')
        assert future.result().success, future.result().message

    def run_episode(self, timeout_s: float = 120.0) -> list:
        """The episode's statuses, one per step (the sim publishes a step again when its
        trajectory is late, e.g. while the planner loads its model)."""
        self.spin_until(lambda: bool(self.statuses) and self.statuses[-1].outcome != 0,
                        timeout_s, 'end of episode')
        return list({s.step: s for s in reversed(self.statuses)}.values())[::-1]
