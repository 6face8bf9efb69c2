"""The full-information reference: EM planner fed the simulator's ground truth.

`oracle_emp` sees every agent on the road, hidden ones included, through their true states; it
measures what the benchmark allows (is every episode solvable, how fast can it be driven) and is
never a competitor. It is the one planner allowed hidden information, and it is so by
construction: it implements `GroundTruthPlanner`, whose input is a `padai.types.GroundTruth`
that only the simulator makes (`Simulator.ground_truth`), and the harness
(`padai.evaluation.rollout.run_episode`) hands ground truth to planners of that class alone. Its
`plan(observation)` refuses, so no path that feeds planners what the ego perceives (the ROS
planner node, the bench) can run it by mistake.
"""

from __future__ import annotations

import abc

import numpy as np

from padai.decision.trajectory import Trajectory
from padai.planners.emp import EmParams, EmPlanner
from padai.prediction.predictor import Prediction
from padai.types import GroundTruth, Observation, ObservedAgent
from padai.world.scenario import Scenario
from padai.world.traffic import profile_at


class GroundTruthPlanner(abc.ABC):
    """A planner that decides on the ground truth; see the module docstring."""

    name: str

    @abc.abstractmethod
    def reset(self, scenario: Scenario) -> None:
        """Forget the previous episode."""

    @abc.abstractmethod
    def plan_from_truth(self, truth: GroundTruth) -> Trajectory:
        """A trajectory starting at the ego, stamped in simulation time."""

    def plan(self, observation: Observation) -> Trajectory:
        raise TypeError(f'{self.name} plans from the ground truth, which only the simulator '
                        f'gives (padai.evaluation.rollout.run_episode), not from an '
                        f'observation')


class RoutePredictor:
    """Every agent along its true route at its current speed, slowing where its speed profile
    says (the curves of its route), from the ground truth of the step (`truth`)."""

    name = 'route'

    def __init__(self):
        self.truth: GroundTruth | None = None

    def predict(self, agents: tuple[ObservedAgent, ...], now_s: float, horizon_s: float,
                dt_s: float, observation: Observation | None = None) -> list[Prediction]:
        tau = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)  # [T]
        out = []
        for a in agents:
            route, s, profile = self.truth.routes[a.agent_id]
            ss, vs = np.empty(len(tau)), np.empty(len(tau))
            v = a.v_mps
            for k in range(len(tau)):
                v = min(v, profile_at(profile, route.step, s))
                ss[k], vs[k] = s, v
                s += v * dt_s
            xy = route.position(ss)
            out.append(Prediction(a.agent_id, now_s + tau, xy[:, 0], xy[:, 1], route.heading(ss),
                                  vs, a.length_m, a.width_m))
        return out


# The oracle keeps wider margins than EMP (1 m and 3 m): with every agent known it can afford
# them, and a scripted actor that does not brake punishes a thin pass-first (measured on the
# validation seeds 2000-2099 of benchmark v2's T-intersection: 7 collisions with EMP's margins,
# none with these).
ORACLE_PARAMS = EmParams(st_long_buffer_m=4.0, overtake_gap_m=10.0)


class OracleEmPlanner(GroundTruthPlanner):
    """EMP on every agent's true state, predicted along its true route, with wider margins
    (`ORACLE_PARAMS`; a reference, not a competitor)."""

    name = 'oracle_emp'

    def __init__(self, params: EmParams = ORACLE_PARAMS):
        self.predictor = RoutePredictor()
        self.emp = EmPlanner(params, predictor=self.predictor)

    def reset(self, scenario: Scenario) -> None:
        self.emp.reset(scenario)

    def plan_from_truth(self, truth: GroundTruth) -> Trajectory:
        self.predictor.truth = truth
        return self.emp.plan(truth.world)
