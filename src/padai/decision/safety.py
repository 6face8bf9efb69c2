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

import dataclasses
import math
import weakref
from dataclasses import dataclass

import numpy as np
import shapely

from padai.decision.polynomial import evaluate, quintic
from padai.decision.primitives import Primitive
from padai.decision.rss import Body, check_crossing, check_pair, rss_preset, RssParams
from padai.decision.trajectory import clearing_trajectory, stopping_trajectory, Trajectory
from padai.perception.hidden import crossing_routes, first_hidden_s
from padai.perception.shadows import (build_tracks, CROSSING, hidden_points, ShadowParams,
                                      ShadowState, step_shadows, Track)
from padai.prediction.predictor import ConstantVelocityPredictor, Prediction, Predictor
from padai.types import EgoState, Observation, ObservedAgent
from padai.world.double_integrator import Dynamics
from padai.world.geometry import box_corners_one
from padai.world.road import Polyline, RoadMap
from padai.world.scenario import EgoSpec, VehicleLimits


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of the mechanism."""

    rss_preset: str = 'loose'  # RSS parameter preset (see padai.decision.rss)
    horizon_s: float = 1.0  # short-term prediction and check horizon [s]
    dt_s: float = 0.1  # check resolution [s]
    crossing_look_m: float = 60.0  # how far along its heading a crossing agent is followed [m]
    phantom_speed_factor: float = 0.0
    """Phantom vehicles' speed as a multiple of their route's speed limit; 0: none (the
    paper's mechanism, observed agents only). Else one phantom stands on every route that
    crosses the ego route, at its point nearest the crossing (within `phantom_look_m`) that
    the ego cannot see, heading for the crossing at that speed, and the mechanism checks
    against it as against an observed crossing car, except that the ego may brake as hard as
    its RSS `brake_max_mps2` to stop for one (it may not exist; `SafetyMechanism.phantoms`).
    1.15 covers the scenarios' hidden cars (up to 15 m/s on 13.9 m/s roads)."""
    phantom_look_m: float = 30.0
    """How far upstream of a crossing a phantom may stand [m]: hidden space farther out (past
    the sensor's range, say) holds none, since a car there is seen before it gets close.
    Without this bound a short sensor would keep a phantom at its range's edge and the ego
    waiting at the junction for good."""
    phantom_memory: bool = False
    """With phantoms: track the hidden space over the episode as SOAP does
    (`padai.perception.shadows`: hidden space seen empty stays empty until a car could have
    driven into it, at most at the phantom speed, accelerating at RSS's `accel_max_mps2`) and
    put a phantom at the downstream end of every shadow on a crossing route that reaches within
    `phantom_look_m` of the crossing, at that shadow's speed bound, instead of one at every
    route's first hidden point. False: memoryless phantoms, as RSA's."""


@dataclass(frozen=True)
class SafetyVerdict:
    safe: bool
    agent_id: int | None = None  # the agent that triggered, if any
    rule: str = ''  # the RSS rule that triggered, '' when safe
    t_s: float | None = None  # predicted time of the violation [s]
    margin_m: float = math.inf  # tightest margin found (negative when unsafe) [m]


def _crossing_zone(path: Polyline, d_ego: float, x_m: float, y_m: float, yaw_rad: float,
                   look_m: float) -> float | None:
    """Arc length on the ego route where the straight path of an agent at (x_m, y_m) heading
    yaw_rad crosses the ego's lateral offset d_ego, or None when it does not within look_m."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    ray = np.arange(0.0, look_m, 0.5)  # [M]
    pts = np.stack([x_m + c * ray, y_m + s * ray], axis=1)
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
_CONSTANT_VELOCITY = ConstantVelocityPredictor()  # phantoms keep their speed and heading


def _is_crossing(rel_heading_rad: float) -> bool:
    """Does an agent at this heading relative to the route cross it (45 to 135 degrees)?"""
    return math.radians(45.0) < abs(rel_heading_rad) < math.radians(135.0)


def _zone_of(path: Polyline, d_ego: float, s_m: float, d_m: float, x_m: float, y_m: float,
             yaw_rad: float, length_m: float, ego_width_m: float, look_m: float
             ) -> tuple[float, float] | None:
    """The conflict zone of a crossing agent at (x_m, y_m) heading yaw_rad, on the route at
    (s_m, d_m): (the zone's arc length on the ego route, the agent's signed distance to it
    along its heading), or None. The zone is where its straight path crosses the ego's lateral
    offset d_ego ahead of it (`_crossing_zone`); when its centre is past that line but its body
    is still over it (a car that pulled out across the ego's lane and stopped there), it is
    where the agent is, at a negative distance."""
    zone_s = _crossing_zone(path, d_ego, x_m, y_m, yaw_rad, look_m)
    if zone_s is not None:
        zone_xy = path.position(zone_s, d_ego)
        return zone_s, float(np.hypot(zone_xy[0] - x_m, zone_xy[1] - y_m))
    if abs(d_m - d_ego) < 0.5 * length_m + 0.5 * ego_width_m:
        return s_m, -abs(d_m - d_ego)
    return None


@dataclass(frozen=True)
class ConflictZone:
    """Where the ego's body overlaps a crossing agent's straight path: the ego centre's arc
    lengths on its route from entering to leaving [m], and when the agent's body reaches the
    ego's lane at its present speed [s from now; 0 when it is there, inf when it stands]."""

    agent_id: int
    enter_s_m: float
    leave_s_m: float
    arrive_s: float

    @property
    def occupied(self) -> bool:
        return self.arrive_s == 0.0


ZONE_MARGIN_M = 1.0  # the proper response stops this far before a zone, or clears it by this
CLEAR_SPEED_MPS = 3.0  # the least speed at which the proper response clears a zone
CLEAR_BUFFER_S = 0.5  # a zone is cleared only when the ego leaves it this long before the agent


PHANTOM_LENGTH_M = 4.5  # the body of a phantom vehicle [m]
PHANTOM_WIDTH_M = 1.8
PHANTOM_SAMPLE_M = 1.0  # spacing of the visibility samples along a crossing route [m]
PHANTOM_ID = -1  # phantom k (in the order of `SafetyMechanism.phantoms`) has id PHANTOM_ID - k
SHADOWS = ShadowParams()  # how the phantoms' shadows are sampled (phantom_memory)


class SafetyMechanism:
    """Checks ego trajectories against RSS on predicted futures of observed agents (and of
    phantom vehicles in the hidden space, where configured)."""

    def __init__(self, predictor: Predictor, config: SafetyConfig = SafetyConfig()):
        self.predictor = predictor
        self.config = config
        self.params: RssParams = rss_preset(config.rss_preset)
        # A phantom may not exist: the ego may brake for it as hard as RSS lets a leader brake.
        self.phantom_params = dataclasses.replace(self.params,
                                                  brake_min_mps2=self.params.brake_max_mps2)
        self._routes: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # by road
        self._phantoms: tuple[Observation, tuple[ObservedAgent, ...]] | None = None  # the last
        self._tracks: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # by road
        # phantom_memory: the road and the hidden space on it so far
        self._shadows: tuple[RoadMap, ShadowState] | None = None

    def reset(self) -> None:
        """Forget the hidden space tracked so far (`phantom_memory`): a new episode. A
        mechanism also starts afresh by itself when it is shown an earlier time or another
        road than the last."""
        self._phantoms = self._shadows = None

    def phantoms(self, obs: Observation) -> tuple[ObservedAgent, ...]:
        """The phantom vehicles of `obs` (none unless `phantom_speed_factor` > 0): on every
        route that crosses the ego route (`padai.perception.hidden.crossing_routes`), a car at
        the route's first sample upstream of the crossing, within `phantom_look_m`, outside
        the visible region, heading along the route at `phantom_speed_factor` times its speed
        limit; none on a route seen all that way."""
        factor = self.config.phantom_speed_factor
        if factor <= 0.0:
            return ()
        if self._phantoms is not None and self._phantoms[0] is obs:
            return self._phantoms[1]
        if self.config.phantom_memory:
            self._phantoms = (obs, self._shadow_phantoms(obs))
            return self._phantoms[1]
        routes = self._routes.get(obs.road)
        if routes is None:
            routes = self._routes[obs.road] = tuple(
                dataclasses.replace(r, samples_s=r.samples_s[near], samples_xy=r.samples_xy[near])
                for r in crossing_routes(obs.road, PHANTOM_SAMPLE_M)
                for near in [r.samples_s >= r.s_other_m - self.config.phantom_look_m])
        region = shapely.Polygon(obs.visible_region)
        out = []
        for k, route in enumerate(routes):
            s = first_hidden_s(route, region)
            if s is None:
                continue
            (x, y), yaw = route.path.position(s), float(route.path.heading(s))
            speed = factor * route.speed_limit_mps
            out.append(ObservedAgent(PHANTOM_ID - k, 'car', float(x), float(y), yaw, speed, 0.0,
                                     PHANTOM_LENGTH_M, PHANTOM_WIDTH_M,
                                     np.array([[obs.t_s, x, y, speed, yaw]]), 0.0))
        self._phantoms = (obs, tuple(out))
        return self._phantoms[1]

    def _shadow_tracks(self, obs: Observation) -> tuple[tuple[Track, ...], Dynamics]:
        """The crossing tracks of obs's road and the phantoms' dynamics on them."""
        made = self._tracks.get(obs.road)
        if made is None:
            tracks = tuple(t for t in build_tracks(obs.road, obs.scenario, SHADOWS)
                           if t.kind == CROSSING)
            limit = max((obs.road.lanes[t.name.split('+')[0]].speed_limit_mps for t in tracks),
                        default=0.0)
            dyn = Dynamics(self.config.phantom_speed_factor * limit, self.params.accel_max_mps2,
                           self.params.brake_max_mps2)
            made = self._tracks[obs.road] = (tracks, dyn)
        return made

    def _shadow_phantoms(self, obs: Observation) -> tuple[ObservedAgent, ...]:
        """`phantoms` with `phantom_memory`: the shadows grown to obs.t_s and re-scanned with
        what obs sees (once per time), a phantom at the downstream end of each that matters."""
        tracks, dyn = self._shadow_tracks(obs)
        road, state = self._shadows or (None, None)
        if (road is not obs.road or state is None
                or (state.t_s is not None and obs.t_s < state.t_s - 1e-9)):
            state = ShadowState(None, tuple(() for _ in tracks))
        if state.t_s is None or obs.t_s > state.t_s + 1e-9:
            region = shapely.Polygon(obs.visible_region)
            shapely.prepare(region)
            boxes = np.array([box_corners_one(a.x_m + a.v_mps * a.time_since_seen_s
                                              * math.cos(a.yaw_rad),
                                              a.y_m + a.v_mps * a.time_since_seen_s
                                              * math.sin(a.yaw_rad),
                                              a.yaw_rad, a.length_m, a.width_m)
                              for a in obs.agents]).reshape(-1, 4, 2)
            range_m = obs.scenario.sensor.range_m

            def hidden(xy: np.ndarray) -> np.ndarray:
                return hidden_points(xy, region, obs.sensor_xy, range_m, boxes, SHADOWS)
            state = step_shadows(tracks, state, obs.t_s, obs.ego.s_m, hidden, dyn, SHADOWS)
        self._shadows = (obs.road, state)
        look = self.config.phantom_look_m
        out = []
        for track, shadows in zip(tracks, state.shadows):
            near_end = track.s_conflict_m + 0.5 * (track.conflict_width_m + PHANTOM_LENGTH_M)
            for sh in shadows:
                if sh.s_out_m < track.s_conflict_m - look or sh.s_in_m > near_end:
                    continue
                # A hidden car is hidden whole (the simulator sees a car any part of which is
                # in view): its front is at s_out at most.
                s = min(max(sh.s_out_m - 0.5 * PHANTOM_LENGTH_M, sh.s_in_m), track.path.length)
                (x, y), yaw = track.path.position(s), float(track.path.heading(s))
                out.append(ObservedAgent(PHANTOM_ID - len(out), 'car', float(x), float(y), yaw,
                                         sh.v_bound_mps, 0.0, PHANTOM_LENGTH_M, PHANTOM_WIDTH_M,
                                         np.array([[obs.t_s, x, y, sh.v_bound_mps, yaw]]),
                                         0.0))
        return tuple(out)

    def check(self, traj: Trajectory, obs: Observation, ego_length_m: float,
              ego_width_m: float) -> SafetyVerdict:
        """Is following `traj` from now RSS-safe over the check horizon?"""
        cfg = self.config
        phantoms = self.phantoms(obs)
        if not obs.agents and not phantoms:
            return SafetyVerdict(True)
        path = obs.road.route_path
        preds = (self.predictor.predict(obs.agents, obs.t_s, cfg.horizon_s, cfg.dt_s,
                                        observation=obs) if obs.agents else [])
        if phantoms:
            preds += _CONSTANT_VELOCITY.predict(phantoms, obs.t_s, cfg.horizon_s, cfg.dt_s)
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
        half_lane = _half_lane_m(obs)
        best = SafetyVerdict(True)
        n_observed = len(preds) - len(phantoms)  # the phantoms come last
        for i, pred in enumerate(preds):
            params = self.params if i < n_observed else self.phantom_params
            verdict = self._check_agent(ego, taus, pred, path, obs.ego, half_lane, params)
            if not verdict.safe:
                return verdict
            if verdict.margin_m < best.margin_m:
                best = verdict
        return best

    def _check_agent(self, ego: list[Body], taus: np.ndarray, pred: Prediction, path: Polyline,
                     ego_now: EgoState, half_lane_m: float, p: RssParams) -> SafetyVerdict:
        s0, d0, heading0 = path.project_point(float(pred.x_m[0]), float(pred.y_m[0]),
                                              ego_now.s_m)
        rel0 = math.remainder(float(pred.yaw_rad[0]) - heading0, 2.0 * math.pi)
        crossing = _is_crossing(rel0)
        tightest = math.inf
        if crossing:
            zone = _zone_of(path, ego_now.d_m, s0, d0, float(pred.x_m[0]), float(pred.y_m[0]),
                            float(pred.yaw_rad[0]), pred.length_m, ego[0].width_m,
                            self.config.crossing_look_m)
            if zone is None:
                return SafetyVerdict(True, pred.agent_id)
            zone_s, to_zone = zone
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

    def conflict_zones(self, obs: Observation, ego_length_m: float, ego_width_m: float
                       ) -> tuple[ConflictZone, ...]:
        """The conflict zones of the observed crossing agents (and phantoms) on the ego's route
        ahead, from their present poses (the zones `check` puts at the start of its horizon)."""
        path, ego = obs.road.route_path, obs.ego
        zones = []
        for a in obs.agents + self.phantoms(obs):
            s, d, heading = path.project_point(a.x_m, a.y_m, ego.s_m)
            if not _is_crossing(math.remainder(a.yaw_rad - heading, 2.0 * math.pi)):
                continue
            zone = _zone_of(path, ego.d_m, s, d, a.x_m, a.y_m, a.yaw_rad, a.length_m,
                            ego_width_m, self.config.crossing_look_m)
            if zone is None:
                continue
            zone_s, to_zone = zone
            half_e = 0.5 * ego_length_m + 0.5 * a.width_m
            gap = max(abs(to_zone) - 0.5 * a.length_m - 0.5 * ego_width_m, 0.0)
            arrive = 0.0 if gap == 0.0 else gap / a.v_mps if a.v_mps > 1e-3 else math.inf
            zones.append(ConflictZone(a.agent_id, zone_s - half_e, zone_s + half_e, arrive))
        return tuple(zones)


def response_plan(s_m: float, v_mps: float, decel_mps2: float, zones: tuple[ConflictZone, ...],
                  limits: VehicleLimits) -> tuple[float, float | None]:
    """How the proper response meets the conflict zones ahead: (deceleration, arc length to
    clear before braking or None).

    Braking at `decel_mps2` when it stops at least `ZONE_MARGIN_M` before every zone it would
    otherwise enter (or when there is none); else braking at the ego's limit when that stops
    before it; else, committed, the ego clears the zone (and every zone its braking after it
    would end in) at no less than its speed before braking, as RSS's intersection rules
    intend (stopping inside a crossing is where the crossing car hits it), provided it leaves
    each zone `CLEAR_BUFFER_S` before that zone's agent arrives at its present speed; where it
    cannot, it brakes at its limit, to enter as little as it can."""
    ahead = sorted((z for z in zones if z.leave_s_m > s_m), key=lambda z: z.enter_s_m)
    hardest = max(decel_mps2, limits.brake_max_mps2)
    for k, zone in enumerate(ahead):
        entry = zone.enter_s_m - ZONE_MARGIN_M
        if s_m + v_mps ** 2 / (2.0 * decel_mps2) <= entry:
            return decel_mps2, None
        if s_m + v_mps ** 2 / (2.0 * hardest) <= entry:
            return hardest, None
        v_clear = max(v_mps, CLEAR_SPEED_MPS)
        crossed = [zone]
        for later in ahead[k + 1:]:
            clear = max(z.leave_s_m for z in crossed) + ZONE_MARGIN_M
            if clear + v_clear ** 2 / (2.0 * decel_mps2) > later.enter_s_m - ZONE_MARGIN_M:
                crossed.append(later)
        if all(_time_to_cover(z.leave_s_m - s_m, v_mps, v_clear, limits.accel_max_mps2)
               <= z.arrive_s - CLEAR_BUFFER_S for z in crossed):
            return decel_mps2, max(z.leave_s_m for z in crossed) + ZONE_MARGIN_M
        return hardest, None
    return decel_mps2, None


def _time_to_cover(distance_m: float, v0_mps: float, v_mps: float, accel_mps2: float) -> float:
    """Time to drive `distance_m` from `v0_mps`, accelerating at `accel_mps2` up to `v_mps` and
    holding it [s]."""
    t1 = (v_mps - v0_mps) / accel_mps2
    d1 = v0_mps * t1 + 0.5 * accel_mps2 * t1 ** 2
    if distance_m <= d1:
        return (math.sqrt(v0_mps ** 2 + 2.0 * accel_mps2 * max(distance_m, 0.0)) - v0_mps
                ) / accel_mps2
    return t1 + (distance_m - d1) / v_mps


def _half_lane_m(obs: Observation) -> float:
    """Half the width of the ego's own lane (the first of its route) [m]."""
    return 0.5 * obs.road.lanes[obs.road.ego_route[0]].width_m


RETURN_LAT_ACCEL_MPS2 = 3.0  # the lane return's highest lateral acceleration [m/s^2]
RETURN_MARGIN_M = 1.0  # the ego stops this far behind where a vehicle ahead could stop [m]
RETURN_MIN_SPEED_MPS = 1.0  # below this the ego cannot steer back; it stops where it is
RETURN_FOLLOWER_REACTION_S = 1.0  # a follower in the own lane reacts to the ego this late [s]


def lane_return(obs: Observation, limits: VehicleLimits, decel_mps2: float
                ) -> tuple[np.ndarray, float] | None:
    """How an ego whose body is out of its own lane (an overtake in the oncoming lane) gets
    back: a lateral offset d(sigma), quintic in the arc length sigma driven from now, from its
    offset and heading to its lane's centre with no lateral motion left, over the shortest
    length L in whole metres on which the lateral acceleration stays within
    `RETURN_LAT_ACCEL_MPS2` and the curvature within half the ego's limit while it brakes to a
    stop at the end of it. (coefficients [6], L) or None: in its lane already, too slow to
    steer, or an observed agent in its own lane beside it, ahead of it where the ego would
    stop less than `RETURN_MARGIN_M` behind where that one stops braking at the ego's limit
    (RSS's worst case for a leader), or behind it where it could not stop behind the ego
    (reacting in `RETURN_FOLLOWER_REACTION_S`, braking at `decel_mps2`): steering into a car
    is no way out, and the response then stays where it is."""
    ego, sc, path = obs.ego, obs.scenario, obs.road.route_path
    half_lane = _half_lane_m(obs)
    if abs(ego.d_m) + 0.5 * sc.ego.width_m <= half_lane or ego.v_mps < RETURN_MIN_SPEED_MPS:
        return None
    slope = math.tan(math.remainder(ego.yaw_rad - float(path.heading(ego.s_m)), 2.0 * math.pi))
    sigma = np.linspace(0.0, 1.0, 41)  # along the return, as a fraction of its length
    v2 = ego.v_mps ** 2 * (1.0 - sigma)  # braking uniformly to a stop at its end
    for length in range(4, 61):
        coeffs = quintic(ego.d_m, slope, 0.0, 0.0, 0.0, 0.0, float(length))
        kappa = np.abs(evaluate(coeffs, sigma * length, 2))
        if (kappa.max() <= 0.5 * limits.curvature_max_1pm
                and (v2 * kappa).max() <= RETURN_LAT_ACCEL_MPS2):
            break
    else:
        return None
    rear, front_now = ego.s_m - 0.5 * sc.ego.length_m, ego.s_m + 0.5 * sc.ego.length_m
    travel = max(float(length), ego.v_mps ** 2 / (2.0 * decel_mps2))  # to the ego's stop
    for a in obs.agents:
        s, d, _ = path.project_point(a.x_m, a.y_m, ego.s_m)
        if abs(d) >= half_lane + 0.5 * a.width_m:
            continue  # not in the ego's lane
        front, back, v = s + 0.5 * a.length_m, s - 0.5 * a.length_m, max(a.v_mps, 0.0)
        if front > rear and back < front_now:
            return None  # beside the ego
        if back >= front_now and (back + v * v / (2.0 * limits.brake_max_mps2)
                                  < front_now + travel + RETURN_MARGIN_M):
            return None  # ahead: it could stop, braking at the limit, where the ego stops
        if front <= rear and (rear + travel - front
                              < v * RETURN_FOLLOWER_REACTION_S + v * v / (2.0 * decel_mps2)):
            return None  # behind: it could not stop behind where the ego stops
    return coeffs, float(length)


def proper_response(obs: Observation, decel_mps2: float, horizon_s: float = 3.0,
                    dt_s: float = 0.1, zones: tuple[ConflictZone, ...] = (),
                    limits: VehicleLimits | None = None, in_lane: bool = False) -> Trajectory:
    """RSS proper response: brake at `decel_mps2` along the route and stop lateral motion
    (the lateral offset settles smoothly within 1.5 s; with `in_lane` it is held).

    With the conflict zones ahead (`SafetyMechanism.conflict_zones`) and the ego's `limits`
    it does not stop inside a zone where it need not (`response_plan`): it brakes harder to
    stop before it, or clears it first (`clearing_trajectory`). With the limits and no zone,
    an ego whose body is out of its own lane steers back into it where that lane is free
    (`lane_return`), braking no harder than lets it get there before it stops: standing in
    the oncoming lane is where the oncoming car hits it."""
    ego, path = obs.ego, obs.road.route_path
    back = (lane_return(obs, limits, decel_mps2)
            if limits is not None and not zones and not in_lane else None)
    if back is not None:
        coeffs, length = back

        def returning(tau: np.ndarray, s: np.ndarray, v: np.ndarray):
            u = np.clip(s - ego.s_m, 0.0, length)
            d = evaluate(coeffs, u)
            xy = path.position(s, d)
            slope = np.where(u < length, evaluate(coeffs, u, 1), 0.0)
            rel = np.arctan2(slope, 1.0 - path.curvature(s) * d)
            return xy[:, 0], xy[:, 1], path.heading(s) + rel

        decel = min(decel_mps2, ego.v_mps ** 2 / (2.0 * length))
        return stopping_trajectory(obs.t_s, ego.v_mps, decel, returning, ego.s_m, horizon_s,
                                   dt_s)
    heading = float(path.heading(ego.s_m))
    d_dot = 0.0 if in_lane else ego.v_mps * math.sin(ego.yaw_rad - heading)
    settle = 1.5
    lat = quintic(ego.d_m, d_dot, 0.0, ego.d_m + 0.5 * d_dot * settle, 0.0, 0.0, settle)

    def on_route(tau: np.ndarray, s: np.ndarray, v: np.ndarray):
        if in_lane:
            xy = path.position(s, np.full_like(s, ego.d_m))
            return xy[:, 0], xy[:, 1], path.heading(s)
        tl = np.minimum(tau, settle)
        d = evaluate(lat, tl)
        d_rate = np.where(tau < settle, evaluate(lat, tl, 1), 0.0)
        xy = path.position(s, d)
        return xy[:, 0], xy[:, 1], path.heading(s) + np.arctan2(d_rate, np.maximum(v, 0.5))

    decel, clear = (response_plan(ego.s_m, ego.v_mps, decel_mps2, zones, limits)
                    if zones and limits is not None else (decel_mps2, None))
    if clear is not None:
        return clearing_trajectory(obs.t_s, ego.v_mps, CLEAR_SPEED_MPS, limits.accel_max_mps2,
                                   clear, decel, on_route, ego.s_m, horizon_s, dt_s)
    return stopping_trajectory(obs.t_s, ego.v_mps, decel, on_route, ego.s_m, horizon_s, dt_s)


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
        zones = (self.mechanism.conflict_zones(obs, self.ego.length_m, self.ego.width_m)
                 if self.mechanism else ())
        self.trajectory = proper_response(obs, self.decel_mps2, zones=zones,
                                          limits=self.ego.limits)
        self.risky, self.reason, self.terminated_s = True, reason, obs.t_s
