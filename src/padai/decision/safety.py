"""The safety interaction mechanism (paper Sec. III.C): RSS on short-term predictions.

Before a chosen primitive runs, and at every 0.1 s step while it runs, its remaining part is
checked against fresh short-term predictions of the observed agents with RSS (loose parameters
by default). When it stops satisfying RSS it is terminated: the ego executes the RSS proper
response until the next decision and the decision is marked risky. The verdict says which
agent and which rule triggered.

Geometry: every body is placed in the Frenet frame of the ego route. Same- and opposite-
direction pairs use RSS's longitudinal and lateral safe distances (`rss.check_pair`); crossing
pairs (relative heading between 45 and 135 degrees) use the conflict-zone rule
(`rss.check_crossing`), the zone being where the other's predicted straight path crosses the
ego's lane offset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from padai.decision.polynomial import evaluate, quintic
from padai.decision.primitives import Primitive
from padai.decision.rss import Body, check_crossing, check_pair, rss_preset, RssParams
from padai.decision.trajectory import stopping_trajectory, Trajectory
from padai.prediction.predictor import Prediction, Predictor
from padai.types import EgoState, Observation
from padai.world.road import Polyline
from padai.world.scenario import EgoSpec


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of the mechanism."""

    rss_preset: str = 'loose'  # RSS parameter preset (see padai.decision.rss)
    horizon_s: float = 1.0  # short-term prediction and check horizon [s]
    dt_s: float = 0.1  # check resolution [s]
    crossing_look_m: float = 60.0  # how far along its heading a crossing agent is followed [m]


@dataclass(frozen=True)
class SafetyVerdict:
    safe: bool
    agent_id: int | None = None  # the agent that triggered, if any
    rule: str = ''  # the RSS rule that triggered, '' when safe
    t_s: float | None = None  # predicted time of the violation [s]
    margin_m: float = math.inf  # tightest margin found (negative when unsafe) [m]


def _crossing_zone(path: Polyline, d_ego: float, pred: Prediction, look_m: float
                   ) -> float | None:
    """Arc length on the ego route where the agent's straight predicted path crosses the ego's
    lateral offset d_ego, or None when it does not within look_m."""
    c, s = math.cos(pred.yaw_rad[0]), math.sin(pred.yaw_rad[0])
    ray = np.arange(0.0, look_m, 0.5)  # [M]
    pts = np.stack([pred.x_m[0] + c * ray, pred.y_m[0] + s * ray], axis=1)
    # Projected a chunk at a time (each point's projection is its own), stopping at the first
    # crossing: most agents cross within the first chunks.
    for lo in range(0, len(pts) - 1, _ZONE_CHUNK):
        s_r, d_r = path.project(pts[lo:lo + _ZONE_CHUNK + 1])  # one point of overlap
        side = np.sign(d_r - d_ego)
        change = np.flatnonzero(side[:-1] * side[1:] <= 0)
        if len(change):
            k = int(change[0])
            w = (d_ego - d_r[k]) / (d_r[k + 1] - d_r[k]) if d_r[k + 1] != d_r[k] else 0.0
            return float(s_r[k] + w * (s_r[k + 1] - s_r[k]))
    return None


_ZONE_CHUNK = 24  # ray points per projection in _crossing_zone (12 m)


class SafetyMechanism:
    """Checks ego trajectories against RSS on predicted futures of observed agents."""

    def __init__(self, predictor: Predictor, config: SafetyConfig = SafetyConfig()):
        self.predictor = predictor
        self.config = config
        self.params: RssParams = rss_preset(config.rss_preset)

    def check(self, traj: Trajectory, obs: Observation, ego_length_m: float,
              ego_width_m: float) -> SafetyVerdict:
        """Is following `traj` from now RSS-safe over the check horizon?"""
        cfg = self.config
        if not obs.agents:
            return SafetyVerdict(True)
        path = obs.road.route_path
        preds = self.predictor.predict(obs.agents, obs.t_s, cfg.horizon_s, cfg.dt_s,
                                       observation=obs)
        taus = preds[0].t_s
        taus = taus[taus <= traj.t_s[-1] + 1e-9]
        ego = []
        s_guess = obs.ego.s_m
        for t in taus:
            x, y, yaw, v = traj.sample(float(t))
            s, d, heading = path.project_point(x, y, s_guess)
            s_guess = s
            rel = yaw - heading
            ego.append(Body(s, d, v * math.cos(rel), v * math.sin(rel), ego_length_m,
                            ego_width_m, 0.0))
        # The ego is in its correct lane while within its own lane's half width.
        half_lane = 0.5 * obs.road.lanes[obs.road.ego_route[0]].width_m
        best = SafetyVerdict(True)
        for pred in preds:
            verdict = self._check_agent(ego, taus, pred, path, obs.ego, half_lane)
            if not verdict.safe:
                return verdict
            if verdict.margin_m < best.margin_m:
                best = verdict
        return best

    def _check_agent(self, ego: list[Body], taus: np.ndarray, pred: Prediction, path: Polyline,
                     ego_now: EgoState, half_lane_m: float) -> SafetyVerdict:
        p = self.params
        s0, d0, heading0 = path.project_point(float(pred.x_m[0]), float(pred.y_m[0]),
                                              ego_now.s_m)
        rel0 = math.remainder(float(pred.yaw_rad[0]) - heading0, 2.0 * math.pi)
        crossing = math.radians(45.0) < abs(rel0) < math.radians(135.0)
        zone_s = _crossing_zone(path, ego_now.d_m, pred, self.config.crossing_look_m
                                ) if crossing else None
        tightest = math.inf
        if crossing:
            if zone_s is None:
                return SafetyVerdict(True, pred.agent_id)
            zone_xy = path.position(zone_s, ego_now.d_m)
            to_zone = float(np.hypot(zone_xy[0] - pred.x_m[0], zone_xy[1] - pred.y_m[0]))
        for k, (t, e) in enumerate(zip(taus, ego)):
            if crossing:
                # Distances along each one's path to entering and leaving the zone.
                half_e = 0.5 * e.length_m + 0.5 * pred.width_m
                half_o = 0.5 * pred.length_m + 0.5 * e.width_m
                other_along = float(np.hypot(*(np.array([pred.x_m[k], pred.y_m[k]])
                                               - [pred.x_m[0], pred.y_m[0]])))
                o_dist = to_zone - other_along
                v = check_crossing(zone_s - e.s_m - half_e, zone_s - e.s_m + half_e,
                                   math.hypot(e.vs_mps, e.vd_mps), o_dist - half_o,
                                   o_dist + half_o, float(pred.v_mps[k]), p)
            else:
                s, d, heading = path.project_point(float(pred.x_m[k]), float(pred.y_m[k]), s0)
                rel = float(pred.yaw_rad[k]) - heading
                other = Body(s, d, float(pred.v_mps[k]) * math.cos(rel),
                             float(pred.v_mps[k]) * math.sin(rel), pred.length_m,
                             pred.width_m, math.remainder(rel, 2.0 * math.pi))
                v = check_pair(e, other, p, ego_in_correct_lane=abs(e.d_m) < half_lane_m)
            if not v.safe:
                return SafetyVerdict(False, pred.agent_id, v.rule, float(t), v.margin_m)
            tightest = min(tightest, v.margin_m)
        return SafetyVerdict(True, pred.agent_id, '', None, tightest)


def proper_response(obs: Observation, decel_mps2: float, horizon_s: float = 3.0,
                    dt_s: float = 0.1) -> Trajectory:
    """RSS proper response: brake at `decel_mps2` along the route and stop lateral motion
    (the lateral offset settles smoothly within 1.5 s)."""
    ego, path = obs.ego, obs.road.route_path
    heading = float(path.heading(ego.s_m))
    d_dot = ego.v_mps * math.sin(ego.yaw_rad - heading)
    settle = 1.5
    lat = quintic(ego.d_m, d_dot, 0.0, ego.d_m + 0.5 * d_dot * settle, 0.0, 0.0, settle)

    def on_route(tau: np.ndarray, s: np.ndarray, v: np.ndarray):
        tl = np.minimum(tau, settle)
        d = evaluate(lat, tl)
        d_rate = np.where(tau < settle, evaluate(lat, tl, 1), 0.0)
        xy = path.position(s, d)
        return xy[:, 0], xy[:, 1], path.heading(s) + np.arctan2(d_rate, np.maximum(v, 0.5))

    return stopping_trajectory(obs.t_s, ego.v_mps, decel_mps2, on_route, ego.s_m, horizon_s,
                               dt_s)


class PrimitiveRunner:
    """One primitive under the mechanism, one simulation step at a time.

    Checked when it starts (an infeasible primitive is never run), re-checked with `update` on
    every fresh observation while it runs, and replaced by the proper response, until the next
    decision, as soon as it stops satisfying RSS. `trajectory` is what the ego follows now.
    `execute` drives it against the simulator and the Pad-AI planner from its plan calls, so
    training and deployment run the same mechanism.
    """

    def __init__(self, obs: Observation, primitive: Primitive,
                 mechanism: SafetyMechanism | None, ego: EgoSpec):
        self.mechanism, self.ego = mechanism, ego
        self.decel_mps2 = (mechanism.params.brake_min_mps2 if mechanism
                           else ego.limits.fallback_decel_mps2)
        self.trajectory: Trajectory = primitive.trajectory()
        self.proposed = self.trajectory  # the primitive, kept after a termination
        self.risky = False  # refused or terminated by the mechanism
        self.reason = ''  # '' or why it is not (any longer) executed (infeasible, RSS)
        self.verdict = SafetyVerdict(True)  # the one that terminated it, or the last safe one
        self.terminated_s: float | None = None  # simulation time of the switch [s]
        if primitive.infeasible is not None:
            self._terminate(obs, primitive.infeasible)
        else:
            self.update(obs)

    def update(self, obs: Observation) -> Trajectory:
        """Re-check the running primitive on `obs` (nothing to do once terminated or without a
        mechanism); the trajectory to follow from now."""
        if self.mechanism is not None and not self.risky:
            self.verdict = self.mechanism.check(self.trajectory, obs, self.ego.length_m,
                                                self.ego.width_m)
            if not self.verdict.safe:
                self._terminate(obs, f'RSS {self.verdict.rule}')
        return self.trajectory

    def _terminate(self, obs: Observation, reason: str) -> None:
        self.trajectory = proper_response(obs, self.decel_mps2)
        self.risky, self.reason, self.terminated_s = True, reason, obs.t_s
