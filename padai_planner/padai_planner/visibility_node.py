"""`visibility_node`: what the ego's sensor sees, from the world the sim publishes.

For each simulation step whose ego state, agents, dynamic occluders and episode status have all
arrived (matched by stamp), casts the visible region against the buildings (latched static
occluders) and the vehicles, and publishes it with the observed agents and their histories
(`padai.perception.sensor.Perception`, the simulator's own code). The sensor's range and
mounting come from the scenario named in the episode status. A new episode (status step 0)
clears the memory.
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.node import Node

from padai.perception.sensor import Perception, PerceptionConfig, sensor_origin
from padai_msgs import msg as pm
from padai_ros import qos, topics
from padai_ros.convert import (agents_from_msg, ego_state_from_msg, observed_agents_msg,
                               occluders_from_msg, seconds, visible_region_msg)
from padai_ros.node import (declare_parameters, guarded, param, scenario_and_road, spin_node,
                            StepInputs, subscribe_steps)

_DEFAULT = PerceptionConfig()


@dataclass(frozen=True)
class VisibilityParams:
    history_steps: int = param(_DEFAULT.history_steps, 'observed history kept per agent [steps]')
    memory_s: float = param(_DEFAULT.memory_s, 'an agent stays observed this long after it was '
                            'last seen [s]')
    arc_tolerance_m: float = param(_DEFAULT.arc_tolerance_m, 'largest gap between the range '
                                   'circle and the polygon [m]')
    frame_id: str = param('map', 'frame of the outputs')


class VisibilityNode(Node):
    INPUTS = ('ego', 'agents', 'footprints', 'status')

    def __init__(self, **node_options):
        super().__init__('visibility', **node_options)
        self.p = declare_parameters(self, VisibilityParams)
        self.config = PerceptionConfig(self.p.history_steps, self.p.memory_s,
                                       self.p.arc_tolerance_m)
        self.buildings: dict[int, object] | None = None
        self.perception: Perception | None = None
        self.scenario_name = ''
        self.inputs = StepInputs(self.INPUTS)
        self.pub_region = self.create_publisher(pm.VisibleRegion, topics.VISIBLE_REGION,
                                                qos.STEP)
        self.pub_agents = self.create_publisher(pm.ObservedAgentArray, topics.OBSERVED_AGENTS,
                                                qos.STEP)
        self.create_subscription(pm.OccluderArray, topics.STATIC_OCCLUDERS, guarded(
            self, topics.STATIC_OCCLUDERS, self.on_buildings), qos.LATCHED)
        subscribe_steps(self, self.inputs, (
            ('ego', pm.EgoState, topics.EGO_STATE),
            ('agents', pm.AgentArray, topics.AGENTS),
            ('footprints', pm.OccluderArray, topics.DYNAMIC_OCCLUDERS),
            ('status', pm.EpisodeStatus, topics.EPISODE_STATUS)), self.perceive, qos.STEP)

    def on_buildings(self, msg: pm.OccluderArray) -> None:
        self.buildings = occluders_from_msg(msg)
        self.perception = None  # rebuilt for the next step

    def perceive(self, got: dict) -> None:
        status = got['status']
        if self.buildings is None:
            self.get_logger().warning(f'{topics.STATIC_OCCLUDERS}: no buildings yet; step '
                                      f'{status.step} not perceived')
            return
        scenario, _ = scenario_and_road(status.scenario)
        if self.perception is None or status.scenario != self.scenario_name:
            self.perception = Perception(list(self.buildings.values()),
                                         scenario.sensor.range_m, self.config)
            self.scenario_name = status.scenario
        if status.step == 0:
            self.perception.reset()
        ego = ego_state_from_msg(got['ego'])
        world = agents_from_msg(got['agents'], occluders_from_msg(got['footprints']))
        origin = sensor_origin(ego.x_m, ego.y_m, ego.yaw_rad, scenario.sensor.mount_x_m)
        t = seconds(status.header.stamp)
        percept = self.perception.update(t, origin, world)
        # The agents first: the prediction node, the longer way to the planner, needs only them.
        self.pub_agents.publish(observed_agents_msg(t, percept.agents, self.p.frame_id))
        self.pub_region.publish(visible_region_msg(t, origin, self.perception.range_m,
                                                   percept.region, self.p.frame_id))


def main(args: list[str] | None = None) -> int:
    return spin_node(VisibilityNode, args, errors=(ValueError,))  # ConfigError too


if __name__ == '__main__':
    raise SystemExit(main())
