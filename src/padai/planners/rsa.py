"""Reachable-state analysis (RSA): safe by design, and conservative.

A phantom vehicle is assumed at the occlusion boundary of every lane whose route crosses the
ego route: the hidden point of that lane nearest to the conflict, driving at the lane's speed
limit towards it. Its forward reachable set reaches the conflict zone at the earliest time
`dist / v_limit`. For each conflict (phantom or observed vehicle, constant velocity), the ego
either clears the zone before the earliest arrival, with a margin, or keeps a speed profile that
can stop before the zone. Approaching a blind corner it therefore slows until the view opens,
then goes. On the two-lane road it overtakes only if the opposing lane is visible and clear for
the whole manoeuvre against an oncoming vehicle at the speed limit (a phantom stands at the
first hidden point of that lane, e.g. behind the truck); otherwise it follows the leader.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from padai.decision.trajectory import Trajectory
from padai.perception.hidden import crossing_routes, CrossingRoute, first_hidden_s
from padai.planners.lateral import LateralMove
from padai.types import Observation
from padai.world.road import build_road
from padai.world.scenario import Scenario


@dataclass(frozen=True)
class RsaParams:
    horizon_s: float = 3.0  # plan length [s]
    dt_s: float = 0.1  # plan sampling [s]
    accel_mps2: float = 1.5  # comfortable acceleration [m/s^2]
    decel_mps2: float = 3.0  # comfortable deceleration used to keep the ability to stop [m/s^2]
    stop_buffer_m: float = 1.0  # stop this far before a conflict zone [m]
    clear_margin_s: float = 1.0  # clear a zone at least this long before anyone can arrive [s]
    sample_step_m: float = 1.0  # spacing of the visibility samples along lanes [m]
    follow_gap_m: float = 4.0  # standstill gap to a leader [m]
    follow_headway_s: float = 1.5  # time gap to a leader [s]
    overtake_trigger_m: float = 30.0  # consider passing a slower leader this close [m]
    overtake_return_m: float = 10.0  # return once this far past the leader [m]
    lane_change_s: float = 3.0  # lateral move duration [s]


class RsaPlanner:
    name = 'rsa'

    def __init__(self, params: RsaParams = RsaParams()):
        self.p = params
        self._scenario_file: str | None = None

    def reset(self, scenario: Scenario) -> None:
        if scenario.file != self._scenario_file:
            self._prepare(scenario)
        self._passing: int | None = None  # id of the vehicle being overtaken
        self._move = LateralMove(self.p.lane_change_s)

    def _prepare(self, scenario: Scenario) -> None:
        road = build_road(scenario)
        self.scenario, self._scenario_file = scenario, scenario.file
        ego_lane = road.lanes[scenario.ego.route[0]]
        self.speed_limit = ego_lane.speed_limit_mps
        self.ego_half_width_m = 0.5 * ego_lane.width_m  # the zone's extent along the others
        self.conflicts = crossing_routes(road, self.p.sample_step_m)
        lo, hi = scenario.ego.lateral_offset_range_m
        self.pass_offset = hi if abs(hi) >= abs(lo) else lo

    # -- speed -------------------------------------------------------------------------------
    def _allowed_accel(self, obs: Observation, region: shapely.Polygon) -> float:
        """The longitudinal acceleration the conflicts and leaders allow now [m/s^2]."""
        p, ego, spec = self.p, obs.ego, obs.scenario.ego
        v = ego.v_mps
        acc = min(p.accel_mps2, (self.speed_limit - v) / 1.0)
        for c in self.conflicts:
            # The zone is the other lane's extent across the ego route.
            to_entry = c.s_ego_m - c.half_width_m - (ego.s_m + 0.5 * spec.length_m)
            to_exit = c.s_ego_m + c.half_width_m - (ego.s_m - 0.5 * spec.length_m)
            if to_exit <= 0.0:
                continue  # cleared
            t_arrive = self._earliest_arrival(c, obs, region)
            if self._clear_time(v, to_exit) + p.clear_margin_s < t_arrive:
                continue
            if to_entry <= 0.0:
                continue  # already inside: the only way out is through
            room = to_entry - p.stop_buffer_m
            v_ok = math.sqrt(2.0 * p.decel_mps2 * max(room, 0.0))
            if v > v_ok - 1e-3:
                acc = min(acc, -v * v / (2.0 * max(room, 0.05)))
            else:
                acc = min(acc, (v_ok - v) / 1.0)
        acc = min(acc, self._follow_accel(obs))
        return max(acc, -spec.limits.brake_max_mps2)

    def _earliest_arrival(self, c: CrossingRoute, obs: Observation, region) -> float:
        """Earliest time [s] anything on route c can reach the ego lane at the crossing."""
        hidden_s = first_hidden_s(c, region)
        gap = math.inf if hidden_s is None else c.s_other_m - hidden_s
        t = max(gap - self.ego_half_width_m, 0.0) / c.speed_limit_mps
        # Observed vehicles heading for the crossing, at constant speed.
        for a in obs.agents:
            s, d, heading = c.path.project_point(a.x_m, a.y_m, c.s_other_m)
            if abs(d) > c.half_width_m + 0.5 * a.width_m:
                continue
            if s > c.s_other_m + self.ego_half_width_m + 0.5 * a.length_m:
                continue  # already past the crossing
            if math.cos(a.yaw_rad - heading) < 0.5:
                continue
            dist = c.s_other_m - s - self.ego_half_width_m - 0.5 * a.length_m
            t = min(t, 0.0 if dist <= 0.0 else dist / max(a.v_mps, 0.1))
        return t

    def _clear_time(self, v: float, dist: float) -> float:
        """Time [s] to cover dist from speed v accelerating comfortably up to the limit."""
        a, vmax = self.p.accel_mps2, self.speed_limit
        if v >= vmax:
            return dist / max(v, 0.1)
        d_acc = (vmax * vmax - v * v) / (2.0 * a)
        if dist <= d_acc:
            return (-v + math.sqrt(v * v + 2.0 * a * dist)) / a
        return (vmax - v) / a + (dist - d_acc) / vmax

    def _leader(self, obs: Observation, lateral_m: float):
        """(gap [m], speed along the route [m/s], agent) of the nearest observed vehicle ahead
        at the given lateral offset, or None."""
        ego, spec, path = obs.ego, obs.scenario.ego, obs.road.route_path
        best = None
        for a in obs.agents:
            s, d, heading = path.project_point(a.x_m, a.y_m, ego.s_m)
            if abs(d - lateral_m) > 0.5 * (a.width_m + spec.width_m) + 0.3:
                continue
            gap = s - ego.s_m - 0.5 * (a.length_m + spec.length_m)
            if gap > -0.5 * a.length_m and (best is None or gap < best[0]):
                best = (gap, a.v_mps * math.cos(a.yaw_rad - heading), a)
        return best

    def _follow_accel(self, obs: Observation) -> float:
        lead = self._leader(obs, obs.ego.d_m)
        if lead is None:
            return math.inf
        gap, v_lead, _ = lead
        p, v = self.p, obs.ego.v_mps
        # Keep the gap from which comfortable braking still stops behind the leader (plus a
        # standstill and a time gap): IDM-like safe following.
        want = p.follow_gap_m + v * p.follow_headway_s + (v * v - max(v_lead, 0.0) ** 2) / (
            2.0 * p.decel_mps2)
        return min(p.accel_mps2, (gap - want) / 2.0 + (v_lead - v) / 2.0)

    # -- overtaking --------------------------------------------------------------------------
    def _overtake_target(self, obs: Observation, region) -> float:
        """Lateral target: the passing offset while an overtake is on, else 0."""
        if self.pass_offset == 0.0:
            return 0.0
        p, ego, spec, path = self.p, obs.ego, obs.scenario.ego, obs.road.route_path
        if self._passing is not None:
            # Return once the passed vehicle is far enough behind (or out of sight).
            passed = next((a for a in obs.agents if a.agent_id == self._passing), None)
            if passed is None or path.project_point(passed.x_m, passed.y_m, ego.s_m)[0] < (
                    ego.s_m - 0.5 * (passed.length_m + spec.length_m) - p.overtake_return_m):
                self._passing = None
            return 0.0 if self._passing is None else self.pass_offset
        lead = self._leader(obs, 0.0)
        if lead is None or lead[0] > p.overtake_trigger_m or lead[1] > self.speed_limit - 1.0:
            return 0.0
        gap, v_lead, leader = lead
        rel = max(self.speed_limit - v_lead, 0.5)
        t_pass = (gap + leader.length_m + spec.length_m + p.overtake_return_m) / rel \
            + p.lane_change_s
        # Clear for the whole manoeuvre against an oncoming car at the speed limit.
        need = t_pass * 2.0 * self.speed_limit + 10.0
        s_line = np.arange(ego.s_m, ego.s_m + need, p.sample_step_m)
        xy = path.position(s_line, np.full_like(s_line, self.pass_offset))
        if not shapely.contains_xy(region, xy[:, 0], xy[:, 1]).all():
            return 0.0  # part of the passing lane is hidden: a phantom may come from there
        for a in obs.agents:
            s, d, _ = path.project_point(a.x_m, a.y_m, ego.s_m)
            if abs(d - self.pass_offset) < 2.5 and ego.s_m < s < ego.s_m + need:
                return 0.0  # a vehicle in the passing lane
        self._passing = leader.agent_id
        return self.pass_offset

    # -- plan --------------------------------------------------------------------------------
    def plan(self, obs: Observation) -> Trajectory:
        p, ego, path = self.p, obs.ego, obs.road.route_path
        region = shapely.Polygon(obs.visible_region)
        shapely.prepare(region)
        target = self._overtake_target(obs, region)
        acc = self._allowed_accel(obs, region)
        tau = np.arange(0.0, p.horizon_s + 0.5 * p.dt_s, p.dt_s)
        v = np.clip(ego.v_mps + acc * tau, 0.0, max(self.speed_limit, ego.v_mps))
        s = ego.s_m + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * p.dt_s)])
        d, d_rate = self._move.sample(obs, target, tau)
        xy = path.position(s, d)
        yaw = path.heading(s) + np.arctan2(d_rate, np.maximum(v, 1.0))
        a = np.gradient(v, tau)
        return Trajectory(obs.t_s + tau, xy[:, 0], xy[:, 1], yaw, v, a)
