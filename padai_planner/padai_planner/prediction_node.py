"""`prediction_node`: short-term predictions of the observed agents.

For each step whose observed agents, visible region, ego state and episode status have arrived,
predicts every observed agent over `horizon_s` at `dt_s` (the safety interaction mechanism's
horizon and period) with the learned predictor or constant velocity (`predictor`), and
publishes them stamped with the step's time. The planner node's Pad-AI planner checks its
primitives against these.
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.node import Node

from padai.decision.safety import SafetyConfig
from padai.planners.padai_planner import make_predictor
from padai.types import Observation
from padai_msgs import msg as pm
from padai_ros import qos, topics
from padai_ros.convert import (ego_state_from_msg, observed_agents_from_msg, predictions_msg,
                               seconds, visible_region_from_msg)
from padai_ros.node import (declare_parameters, param, scenario_and_road, spin_node, StepInputs,
                            subscribe_steps)

_SAFETY = SafetyConfig()


@dataclass(frozen=True)
class PredictionParams:
    predictor: str = param('constant_velocity', "'constant_velocity', 'learned' "
                           '(models/predictor.pt) or a learned-predictor checkpoint path')
    horizon_s: float = param(_SAFETY.horizon_s, 'prediction horizon [s]')
    dt_s: float = param(_SAFETY.dt_s, 'prediction period [s]')
    frame_id: str = param('map', 'frame of the outputs')


class PredictionNode(Node):
    INPUTS = ('agents', 'region', 'ego', 'status')

    def __init__(self, **node_options):
        super().__init__('prediction', **node_options)
        self.p = declare_parameters(self, PredictionParams)
        self.predictor = make_predictor(self.p.predictor)
        self.inputs = StepInputs(self.INPUTS)
        self.pub = self.create_publisher(pm.PredictionArray, topics.PREDICTIONS, qos.STEP)
        subscribe_steps(self, self.inputs, (
            ('agents', pm.ObservedAgentArray, topics.OBSERVED_AGENTS),
            ('region', pm.VisibleRegion, topics.VISIBLE_REGION),
            ('ego', pm.EgoState, topics.EGO_STATE),
            ('status', pm.EpisodeStatus, topics.EPISODE_STATUS)), self.predict, qos.STEP)
        self.get_logger().info(f'predictor: {self.predictor.name}')

    def predict(self, got: dict) -> None:
        t = seconds(got['status'].header.stamp)
        scenario, road = scenario_and_road(got['status'].scenario)
        agents = observed_agents_from_msg(got['agents'])
        origin, _, polygon = visible_region_from_msg(got['region'])
        obs = Observation(t, ego_state_from_msg(got['ego']), origin, polygon, agents, road,
                          scenario)
        preds = self.predictor.predict(agents, t, self.p.horizon_s, self.p.dt_s, obs)
        self.pub.publish(predictions_msg(t, preds, self.p.frame_id))


def main(args: list[str] | None = None) -> int:
    return spin_node(PredictionNode, args, errors=(ValueError,))  # ConfigError too


if __name__ == '__main__':
    raise SystemExit(main())
