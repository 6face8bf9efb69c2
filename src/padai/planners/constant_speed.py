"""The simplest honest ego: constant speed along the route, blind to occlusion.

It keeps the speed it entered with and stays in lane; when a slower vehicle it can see blocks
its lane within `overtake_gap_m`, it swings out to the far end of the scenario's lateral offset
range (the opposing lane on a two-lane road) and returns once it has passed. It never slows
down, never reasons about what it cannot see: the reference for how dangerous each mode is.
When something else slowed the ego (a safety gate's replacement, a refused plan), it plans back
up to its speed at `resume_accel_mps2` from the speed the ego has.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from padai.decision.trajectory import Trajectory
from padai.planners.lateral import LateralMove
from padai.types import Observation
from padai.world.scenario import Scenario


@dataclass(frozen=True)
class ConstantSpeedParams:
    horizon_s: float = 3.0  # length of each plan [s]
    dt_s: float = 0.1  # plan sampling [s]
    overtake_gap_m: float = 30.0  # start passing a slower leader this close ahead (centres) [m]
    return_gap_m: float = 10.0  # move back once the gap behind us to the leader is this [m]
    lane_change_s: float = 3.0  # duration of the lateral move [s]
    slower_by_mps: float = 0.5  # a leader counts as slower below our speed minus this
    resume_accel_mps2: float = 1.5  # back to its speed after being slowed [m/s^2]


class ConstantSpeedPlanner:
    name = 'constant_speed'

    def __init__(self, params: ConstantSpeedParams = ConstantSpeedParams()):
        self.p = params
        self.speed: float | None = None
        self.offsets = (0.0, 0.0)
        self._move = LateralMove(params.lane_change_s)

    def reset(self, scenario: Scenario) -> None:
        self.speed = None
        self.offsets = scenario.ego.lateral_offset_range_m
        self._move.reset()

    def _target_offset(self, obs: Observation) -> float:
        ego, path = obs.ego, obs.road.route_path
        if not obs.agents:
            return 0.0
        xy = np.array([[a.x_m, a.y_m] for a in obs.agents])
        s, d = path.project(xy)
        for agent, sa, da in zip(obs.agents, s, d):
            in_lane = abs(da) < 1.5
            rel = sa - ego.s_m
            # Until the ego's rear has cleared the leader's front by return_gap_m.
            behind_limit = -(0.5 * agent.length_m + 0.5 * obs.scenario.ego.length_m
                             + self.p.return_gap_m)
            slower = agent.v_mps < self.speed - self.p.slower_by_mps
            if in_lane and slower and behind_limit < rel < self.p.overtake_gap_m:
                return self.offsets[1]
        return 0.0

    def plan(self, obs: Observation) -> Trajectory:
        if self.speed is None:
            self.speed = obs.ego.v_mps
        ego, path, p = obs.ego, obs.road.route_path, self.p
        tau = np.arange(0.0, p.horizon_s + 0.5 * p.dt_s, p.dt_s)
        d, d_rate = self._move.sample(obs, self._target_offset(obs), tau)
        if ego.v_mps < self.speed:  # slowed by something else: accelerate back to the speed
            a = p.resume_accel_mps2
            t_up = (self.speed - ego.v_mps) / a
            tc = np.minimum(tau, t_up)
            s = ego.s_m + ego.v_mps * tc + 0.5 * a * tc ** 2 + self.speed * (tau - tc)
            v = np.minimum(ego.v_mps + a * tau, self.speed)
            accel = np.where(tau < t_up, a, 0.0)
        else:
            s = ego.s_m + self.speed * tau
            v = np.full_like(tau, self.speed)
            accel = np.zeros_like(tau)
        xy = path.position(s, d)
        yaw = path.heading(s) + np.arctan2(d_rate, np.maximum(v, 0.1))
        return Trajectory(obs.t_s + tau, xy[:, 0], xy[:, 1], yaw, v, accel)
