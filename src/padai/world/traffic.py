"""Other road users: IDM drivers along fixed routes, spawned from a scenario's agent specs.

Drivers look at the ego's state (where it is, how fast) as a human driver would, never at its
plan. A yielding driver waits at its stop line while the ego is about to cross; a non-yielding
one only brakes for what is physically in its path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely

from padai.world.geometry import box_corners
from padai.world.road import Polyline, RoadMap
from padai.world.scenario import AgentSpec, IdmSpec, sample

_LOOKAHEAD_M = 100.0
_LAT_ACCEL_MPS2 = 3.0  # drivers slow down for curves to keep lateral acceleration below this
ARRIVAL_FOCUS_HALF_WIDTH_S = 0.25  # half width of the curriculum's arrival-offset focus [s]


@dataclass
class Agent:
    """One driver; `s_m`, `v_mps`, `a_mps2` are its state along `route`."""

    agent_id: int
    spec: AgentSpec
    route: Polyline
    desired_speed_mps: float
    spawn_time_s: float
    s_m: float
    v_mps: float
    a_mps2: float = 0.0
    active: bool = False
    finished: bool = False
    committed: bool = False  # a yielding driver that has passed its stop line free to go
    conflict_s_m: float | None = None  # where its route crosses the ego route (own s)
    ego_conflict_s_m: float | None = None  # the same place as ego route s
    speed_profile: list[float] | None = None  # curve_speed_profile of its route, per vertex
    trigger: Trigger | None = None  # timing still to come (benchmark v2), see `trigger_due`
    untimed: bool = False  # its timed start was in view; it started later on its route

    def desired_speed_here(self) -> float:
        """Its desired speed, lowered ahead of curves [m/s]."""
        return min(self.desired_speed_mps,
                   profile_at(self.speed_profile, self.route.step, self.s_m))

    def pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of the agent's centre."""
        return self.route.pose_at(self.s_m)


@dataclass(frozen=True)
class Trigger:
    """A hidden agent's pending timing (`scenario.ArrivalSpec`, timing `trigger`): when the ego
    comes within `within_m` of `ego_at_s_m` (the meeting place as ego route arc length), the
    agent is placed to reach `at_s_m` of its own route `offset_s` after the ego would."""

    at_s_m: float  # the meeting place along the agent's route [m]
    ego_at_s_m: float  # the same place along the ego route [m]
    within_m: float  # drawn from the spec's trigger_within_m at reset [m]
    offset_s: float  # drawn at reset [s]


def idm_accel(v: float, v0: float, gap_m: float, dv: float, p: IdmSpec) -> float:
    """Intelligent Driver Model acceleration [m/s^2]; gap_m = inf means a free road."""
    free = 1.0 - (v / max(v0, 0.1)) ** p.delta
    if not math.isfinite(gap_m):
        return min(max(p.accel_mps2 * free, -p.brake_max_mps2), p.accel_mps2)
    s_star = p.min_gap_m + max(0.0, v * p.time_headway_s + v * dv / (
        2.0 * math.sqrt(p.accel_mps2 * p.decel_mps2)))
    acc = p.accel_mps2 * (free - (s_star / max(gap_m, 0.1)) ** 2)
    return min(max(acc, -p.brake_max_mps2), p.accel_mps2)


def curve_speed_profile(route: Polyline, decel_mps2: float) -> np.ndarray:
    """Highest speed [m/s] at each route vertex from which a driver can still slow at
    `decel_mps2` for every curve ahead (lateral acceleration at most _LAT_ACCEL_MPS2)."""
    v_curve = np.sqrt(_LAT_ACCEL_MPS2 / np.maximum(np.abs(route.curvature_v), 1e-6))
    allowed = v_curve.copy()
    ds = np.diff(route.s)
    for i in range(len(allowed) - 2, -1, -1):  # backwards: allowed[i] <= reach of allowed[i+1]
        allowed[i] = min(allowed[i], math.sqrt(allowed[i + 1] ** 2 + 2.0 * decel_mps2 * ds[i]))
    return allowed


def profile_at(profile: list[float], step: float, s_m: float) -> float:
    """A per-vertex speed profile (`curve_speed_profile`) at arc length s_m [m/s]."""
    i = min(max(int(s_m / step), 0), len(profile) - 2)
    f = min(max(s_m / step - i, 0.0), 1.0)
    return profile[i] + (profile[i + 1] - profile[i]) * f


def free_drive(route: Polyline, v0: float, p: IdmSpec, until_s_m: float, dt_s: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, arc lengths and speeds of a driver alone on its route from s = 0 to until_s_m."""
    profile = curve_speed_profile(route, p.decel_mps2).tolist()
    s, v = 0.0, min(v0, profile[0])
    ts, ss, vs = [0.0], [s], [v]
    while s < until_s_m and len(ts) < 100000:
        acc = idm_accel(v, min(v0, profile_at(profile, route.step, s)), math.inf, 0.0, p)
        v_new = max(0.0, v + acc * dt_s)
        s += 0.5 * (v + v_new) * dt_s
        v = v_new
        ts.append(ts[-1] + dt_s)
        ss.append(s)
        vs.append(v)
    return np.array(ts), np.array(ss), np.array(vs)


def route_crossing(a: Polyline, b: Polyline) -> tuple[float, float] | None:
    """First crossing of route a with route b as (s on a, s on b), or None."""
    inter = shapely.intersection(a.linestring(), b.linestring())
    if inter.is_empty:
        return None
    pts = np.array([g.coords[0] for g in getattr(inter, 'geoms', [inter])])
    s_a, _ = a.project(pts)
    k = int(np.argmin(s_a))
    s_b, _ = b.project(pts[k:k + 1])
    return float(s_a[k]), float(s_b[0])


def focused_offset(u: float, offset_range_s: tuple[float, float], bias: float) -> float:
    """Arrival offset [s] from one uniform draw u in [0, 1), by the inverse CDF of a mixture:
    with weight 1 - bias uniform on the range, with weight bias uniform within
    ARRIVAL_FOCUS_HALF_WIDTH_S of the most dangerous offset (0, clipped into the range).

    One draw whatever the bias, so the draw sequence never changes; bias 0 is exactly the
    uniform draw `scenario.sample` makes.
    """
    lo, hi = offset_range_s
    if bias <= 0.0 or hi <= lo:
        return float(lo + (hi - lo) * u)
    c = min(max(0.0, lo), hi)
    a = max(lo, c - ARRIVAL_FOCUS_HALF_WIDTH_S)
    b = min(hi, c + ARRIVAL_FOCUS_HALF_WIDTH_S)
    xs = np.array(sorted({lo, a, b, hi}))  # breakpoints of the piecewise-linear CDF
    mid = 0.5 * (xs[:-1] + xs[1:])
    density = (1.0 - bias) / (hi - lo) + np.where((mid >= a) & (mid <= b), bias / (b - a), 0.0)
    cdf = np.concatenate([[0.0], np.cumsum(density * np.diff(xs))])
    return float(np.interp(u * cdf[-1], cdf, xs))


def spawn_agent(agent_id: int, spec: AgentSpec, road: RoadMap, ego_s0: float,
                ego_v0: float, dt_s: float, rng: np.random.Generator,
                arrival_bias: float = 0.0) -> Agent:
    """Draw one agent's speed and start from its spec (one fixed sequence of draws).

    arrival_bias in [0, 1] concentrates a hidden agent's arrival offset near 0 (see
    `focused_offset`), for a training curriculum; 0 is the scenario's own distribution.
    """
    route = road.route(spec.route)
    v = sample(rng, spec.desired_speed_mps)
    crossing = route_crossing(route, road.route_path)
    conflict_s, ego_conflict_s = crossing if crossing else (None, None)
    spawn_time = 0.0
    profile = curve_speed_profile(route, spec.idm.decel_mps2).tolist()
    trigger = None
    if spec.arrival is not None and spec.arrival.trigger_within_m is not None:
        at_s = _arrival_place(spec, conflict_s)
        ego_s_at, _ = road.route_path.project(route.position(at_s)[None])
        offset = focused_offset(rng.random(), spec.arrival.offset_s, arrival_bias)
        trigger = Trigger(at_s, float(ego_s_at[0]), sample(rng, spec.arrival.trigger_within_m),
                          offset)
        spawn_time, s0, v_start = math.inf, 0.0, 0.0
    elif spec.start_s_m is not None:
        s0 = sample(rng, spec.start_s_m)
        v_start = min(v, profile_at(profile, route.step, s0))
    else:
        at_s = _arrival_place(spec, conflict_s)
        ego_s_at, _ = road.route_path.project(route.position(at_s)[None])
        t_arrive = (float(ego_s_at[0]) - ego_s0) / max(ego_v0, 0.1) + focused_offset(
            rng.random(), spec.arrival.offset_s, arrival_bias)
        spawn_time, s0, v_start = timed_start(route, v, spec.idm, at_s, t_arrive, dt_s)
    return Agent(agent_id=agent_id, spec=spec, route=route, desired_speed_mps=v,
                 spawn_time_s=spawn_time, s_m=s0, v_mps=v_start, conflict_s_m=conflict_s,
                 ego_conflict_s_m=ego_conflict_s, speed_profile=profile, trigger=trigger)


def timed_start(route: Polyline, v0: float, p: IdmSpec, at_s_m: float, t_arrive_s: float,
                dt_s: float) -> tuple[float, float, float]:
    """(delay [s], start s [m], start speed [m/s]) of a driver alone on its route, at desired
    speed v0, that reaches at_s_m t_arrive_s from now: where it would be t_arrive_s before, or
    entering at the route start after a delay when the route is too short for that."""
    ts, ss, vs = free_drive(route, v0, p, at_s_m, dt_s)
    t_into = ts[-1] - t_arrive_s
    if t_into <= 0.0:
        return -t_into, 0.0, float(vs[0])
    return 0.0, float(np.interp(t_into, ts, ss)), float(np.interp(t_into, ts, vs))


def _arrival_place(spec: AgentSpec, conflict_s: float | None) -> float:
    """Where on its route a timed agent meets the ego: `arrival.at_s_m`, else the crossing."""
    at_s = spec.arrival.at_s_m if spec.arrival.at_s_m is not None else conflict_s
    if at_s is None:
        raise ValueError(f'agent {spec.name!r}: its route never crosses the ego route; '
                         f'give arrival.at_s_m')
    return at_s


def trigger_due(agent: Agent, ego_s_m: float) -> bool:
    """Whether a pending agent's trigger fires with the ego's centre at ego_s_m."""
    tr = agent.trigger
    return tr is not None and tr.ego_at_s_m - ego_s_m <= tr.within_m


HIDE_STEP_M = 1.0  # how far back along its route an agent's start moves while it is in view


def time_at_trigger(agent: Agent, t_s: float, ego_s_m: float, ego_v_mps: float, dt_s: float,
                    hidden: Callable[[Agent], bool]) -> None:
    """Place a pending agent now (t_s): it reaches its meeting place `offset_s` after the ego
    would at its current speed (at least 1 m/s), driving alone at its desired speed from a
    start on its route, or entering at the route start later when the route is too short for
    that. `hidden(agent)` says whether the agent, as placed, is out of the ego's view; while it
    is not, the start moves back along the route (the agent is then `untimed`)."""
    tr, spec = agent.trigger, agent.spec
    agent.trigger = None
    t_arrive = max(0.0, tr.ego_at_s_m - ego_s_m) / max(ego_v_mps, 1.0) + tr.offset_s
    delay, agent.s_m, agent.v_mps = timed_start(agent.route, agent.desired_speed_mps, spec.idm,
                                                tr.at_s_m, t_arrive, dt_s)
    agent.spawn_time_s = t_s + delay
    if delay > 0.0:
        return  # it enters at the route start later
    while agent.s_m > 0.0 and not hidden(agent):
        agent.untimed = True
        agent.s_m = max(0.0, agent.s_m - HIDE_STEP_M)


# A body in the path: (x, y, yaw, length, width, speed, s on this route or None).
Body = tuple[float, float, float, float, float, float, float | None]


def _leader_gap(agent: Agent, others: list[Body]) -> tuple[float, float]:
    """Gap [m] to and along-route speed [m/s] of the nearest body in the agent's path.

    A body that drives on the agent's very route carries its arc length there, so its gap is
    exact in one dimension. Others are projected onto the route; their extent along and across
    it follows from their yaw relative to the route there (exact where the route is straight).
    Plain floats throughout: with a handful of bodies numpy's call overhead would dominate.
    """
    half_len = 0.5 * agent.spec.length_m
    half_w = 0.5 * agent.spec.width_m + 0.2
    front = agent.s_m + half_len
    x, y, yaw = agent.pose()
    ch, sh = math.cos(yaw), math.sin(yaw)
    (lo_x, lo_y), (hi_x, hi_y) = agent.route.bounds_py
    margin = 10.0  # half a lane plus the largest half-extent of a vehicle [m]
    reach2 = (_LOOKAHEAD_M + half_len + margin) ** 2
    best_gap, best_v = math.inf, 0.0
    for ox, oy, oyaw, length, width, speed, s_same in others:
        if s_same is not None:
            gap, v_along = s_same - 0.5 * length - front, speed
        else:
            rx, ry = ox - x, oy - y
            fwd = rx * ch + ry * sh
            if (rx * rx + ry * ry > reach2 or fwd < -half_len - margin or ox < lo_x - margin
                    or ox > hi_x + margin or oy < lo_y - margin or oy > hi_y + margin):
                continue
            s, d, heading = agent.route.project_point(ox, oy, agent.s_m + fwd)
            rel = oyaw - heading
            c, sn = abs(math.cos(rel)), abs(math.sin(rel))
            if abs(d) - 0.5 * (length * sn + width * c) > half_w:
                continue
            gap = s - 0.5 * (length * c + width * sn) - front
            v_along = speed * math.cos(rel)
        if -half_len < gap < min(_LOOKAHEAD_M, best_gap):
            best_gap, best_v = gap, v_along
    return (max(best_gap, 0.0), best_v) if best_gap < math.inf else (math.inf, 0.0)


class Traffic:
    """All agents of an episode, advanced together one step at a time."""

    def __init__(self, agents: list[Agent]):
        self.agents = agents
        self._refresh()

    def _refresh(self) -> None:
        """Recompute the cached poses and footprints of the active agents."""
        self._active = [ag for ag in self.agents if ag.active]
        n = len(self._active)
        self.poses = np.array([ag.pose() for ag in self._active]).reshape(n, 3)  # x, y, yaw
        self.corners = box_corners(
            self.poses[:, 0], self.poses[:, 1], self.poses[:, 2],
            np.array([ag.spec.length_m for ag in self._active]),
            np.array([ag.spec.width_m for ag in self._active])) if n else np.zeros((0, 4, 2))

    def activate(self, t_s: float) -> None:
        changed = False
        for ag in self.agents:
            if not ag.active and not ag.finished and t_s >= ag.spawn_time_s - 1e-9:
                ag.active = changed = True
        if changed:
            self._refresh()

    def active(self) -> list[Agent]:
        return self._active

    def footprints(self) -> np.ndarray:
        """Corners [N_active, 4, 2] of the active agents, in `active()` order."""
        return self.corners

    def step(self, dt_s: float, ego_pose: np.ndarray, ego_dims: tuple[float, float],
             ego_v: float, ego_route_s: float) -> None:
        """Advance every active agent by dt_s from the current (simultaneous) states.

        ego_pose: (x, y, yaw); ego_dims: (length, width) [m]; ego_route_s: ego arc length [m].
        """
        act = self._active
        ego: Body = (float(ego_pose[0]), float(ego_pose[1]), float(ego_pose[2]), ego_dims[0],
                     ego_dims[1], ego_v, None)
        bodies: list[Body] = [(p[0], p[1], p[2], ag.spec.length_m, ag.spec.width_m, ag.v_mps,
                               ag.s_m) for ag, p in zip(act, self.poses.tolist())]
        accels = []
        for i, ag in enumerate(act):
            others = [ego] if ag.spec.reactive else []
            others += [b if act[j].spec.route == ag.spec.route else b[:6] + (None,)
                       for j, b in enumerate(bodies) if j != i]
            gap, v_lead = _leader_gap(ag, others)
            if ag.spec.yielding and not ag.committed:
                # It commits when it reaches its stop line free to go; one that overshoots
                # the line while it must wait stops where it is.
                stop_gap = ag.spec.stop_line_s_m - (ag.s_m + 0.5 * ag.spec.length_m)
                wait = self._must_wait(ag, ego_route_s, ego_v, ego_dims[0])
                if stop_gap <= 0.0 and not wait:
                    ag.committed = True
                elif wait and stop_gap < gap:
                    gap, v_lead = max(stop_gap, 0.0), 0.0
            accels.append(idm_accel(ag.v_mps, ag.desired_speed_here(), gap, ag.v_mps - v_lead,
                                    ag.spec.idm))
        for ag, acc in zip(act, accels):
            v_new = max(0.0, ag.v_mps + acc * dt_s)
            ag.s_m += 0.5 * (ag.v_mps + v_new) * dt_s
            ag.a_mps2 = (v_new - ag.v_mps) / dt_s
            ag.v_mps = v_new
            if ag.s_m - 0.5 * ag.spec.length_m > ag.route.length:
                ag.active, ag.finished = False, True
        self._refresh()

    @staticmethod
    def _must_wait(ag: Agent, ego_s: float, ego_v: float, ego_length_m: float) -> bool:
        if ag.ego_conflict_s_m is None:
            return False
        to_go = ag.ego_conflict_s_m - ego_s
        if to_go < -ego_length_m:  # the ego has cleared the conflict
            return False
        return to_go / max(ego_v, 0.5) < ag.spec.gap_acceptance_s
