"""Other road users: IDM drivers along fixed routes, spawned from a scenario's agent specs.

Drivers look at the ego's state (where it is, how fast) as a human driver would, never at its
plan. A yielding driver waits at its stop line while the ego is about to cross; a non-yielding
one only brakes for what is physically in its path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from padai.geometry import box_corners
from padai.road import Polyline, RoadMap
from padai.scenario import AgentSpec, IdmSpec, sample

_LOOKAHEAD_M = 100.0
_LAT_ACCEL_MPS2 = 3.0  # drivers slow down for curves to keep lateral acceleration below this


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
    committed: bool = False  # a yielding driver that has passed its stop line
    conflict_s_m: float | None = None  # where its route crosses the ego route (own s)
    ego_conflict_s_m: float | None = None  # the same place as ego route s

    def pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of the agent's centre."""
        return self.route.pose_at(self.s_m)


def idm_accel(v: float, v0: float, gap_m: float, dv: float, p: IdmSpec) -> float:
    """Intelligent Driver Model acceleration [m/s^2]; gap_m = inf means a free road."""
    free = 1.0 - (v / max(v0, 0.1)) ** p.delta
    if not np.isfinite(gap_m):
        return float(np.clip(p.accel_mps2 * free, -p.brake_max_mps2, p.accel_mps2))
    s_star = p.min_gap_m + max(0.0, v * p.time_headway_s + v * dv / (
        2.0 * np.sqrt(p.accel_mps2 * p.decel_mps2)))
    acc = p.accel_mps2 * (free - (s_star / max(gap_m, 0.1)) ** 2)
    return float(np.clip(acc, -p.brake_max_mps2, p.accel_mps2))


def curve_speed(route: Polyline, s_m: float, v0: float, decel_mps2: float) -> float:
    """Desired speed [m/s] at s_m so that the driver can slow comfortably for curves ahead."""
    lo = int(max(0.0, s_m) / route.step)
    hi = min(len(route.s), lo + int(_LOOKAHEAD_M / route.step) + 1)
    kappa = np.abs(route.curvature_v[lo:hi])
    v_curve = np.sqrt(_LAT_ACCEL_MPS2 / np.maximum(kappa, 1e-6))
    dist = np.maximum(route.s[lo:hi] - s_m, 0.0)
    allowed = np.sqrt(v_curve ** 2 + 2.0 * decel_mps2 * dist)
    return float(min(v0, allowed.min())) if len(allowed) else v0


def free_drive(route: Polyline, v0: float, p: IdmSpec, until_s_m: float, dt_s: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, arc lengths and speeds of a driver alone on its route from s = 0 to until_s_m."""
    s, v = 0.0, curve_speed(route, 0.0, v0, p.decel_mps2)
    ts, ss, vs = [0.0], [s], [v]
    while s < until_s_m and len(ts) < 100000:
        acc = idm_accel(v, curve_speed(route, s, v0, p.decel_mps2), np.inf, 0.0, p)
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


def spawn_agent(agent_id: int, spec: AgentSpec, road: RoadMap, ego_s0: float,
                ego_v0: float, dt_s: float, rng: np.random.Generator) -> Agent:
    """Draw one agent's speed and start from its spec (one fixed sequence of draws)."""
    route = road.route(spec.route)
    v = sample(rng, spec.desired_speed_mps)
    crossing = route_crossing(route, road.route_path)
    conflict_s, ego_conflict_s = crossing if crossing else (None, None)
    spawn_time = 0.0
    if spec.start_s_m is not None:
        s0 = sample(rng, spec.start_s_m)
        v_start = curve_speed(route, s0, v, spec.idm.decel_mps2)
    else:
        at_s = spec.arrival.at_s_m if spec.arrival.at_s_m is not None else conflict_s
        if at_s is None:
            raise ValueError(f'agent {spec.name!r}: its route never crosses the ego route; '
                             f'give arrival.at_s_m')
        ego_s_at, _ = road.route_path.project(route.position(at_s)[None])
        t_arrive = (float(ego_s_at[0]) - ego_s0) / max(ego_v0, 0.1) + sample(
            rng, spec.arrival.offset_s)
        # Start where a driver alone on its route would be t_arrive before reaching at_s, or
        # enter at the route start later when the route is too short for that.
        ts, ss, vs = free_drive(route, v, spec.idm, at_s, dt_s)
        t_into = ts[-1] - t_arrive
        if t_into <= 0.0:
            spawn_time, s0, v_start = -t_into, 0.0, float(vs[0])
        else:
            s0, v_start = float(np.interp(t_into, ts, ss)), float(np.interp(t_into, ts, vs))
    return Agent(agent_id=agent_id, spec=spec, route=route, desired_speed_mps=v,
                 spawn_time_s=spawn_time, s_m=s0, v_mps=v_start, conflict_s_m=conflict_s,
                 ego_conflict_s_m=ego_conflict_s)


def _leader_gap(agent: Agent, poses: np.ndarray, dims: np.ndarray, speed: np.ndarray
                ) -> tuple[float, float]:
    """Gap [m] to and along-route speed [m/s] of the nearest body in the agent's path.

    poses [N, 3] (x, y, yaw), dims [N, 2] (length, width), speed [N]: every other vehicle.
    A body's extent along and across the route follows from its yaw relative to the route at
    its projection (exact where the route is straight there).
    """
    if len(poses) == 0:
        return np.inf, 0.0
    half_len = 0.5 * agent.spec.length_m
    x, y, _ = agent.pose()
    lo, hi = agent.route.bounds
    margin = 15.0
    near = ((np.hypot(poses[:, 0] - x, poses[:, 1] - y) < _LOOKAHEAD_M + half_len + margin)
            & (poses[:, 0] > lo[0] - margin) & (poses[:, 0] < hi[0] + margin)
            & (poses[:, 1] > lo[1] - margin) & (poses[:, 1] < hi[1] + margin))
    if not near.any():
        return np.inf, 0.0
    poses, dims, speed = poses[near], dims[near], speed[near]
    window = (agent.s_m - half_len - 15.0, agent.s_m + _LOOKAHEAD_M + half_len + 15.0)
    s, d = agent.route.project(poses[:, :2], window)
    rel = poses[:, 2] - agent.route.heading(s)
    c, sn = np.abs(np.cos(rel)), np.abs(np.sin(rel))
    along = 0.5 * (dims[:, 0] * c + dims[:, 1] * sn)  # half extent along the route
    across = 0.5 * (dims[:, 0] * sn + dims[:, 1] * c)  # half extent across it
    gap = s - along - (agent.s_m + half_len)  # [N]
    in_path = ((np.abs(d) - across <= 0.5 * agent.spec.width_m + 0.2)
               & (gap > -half_len) & (gap < _LOOKAHEAD_M))
    if not in_path.any():
        return np.inf, 0.0
    k = int(np.argmin(np.where(in_path, gap, np.inf)))
    return max(float(gap[k]), 0.0), float(speed[k] * np.cos(rel[k]))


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
        poses = np.concatenate([ego_pose[None], self.poses])  # [1 + N, 3], ego first
        dims = np.array([ego_dims] + [(ag.spec.length_m, ag.spec.width_m) for ag in act])
        speed = np.array([ego_v] + [ag.v_mps for ag in act])
        accels = []
        for i, ag in enumerate(act):
            others = np.arange(len(poses)) != i + 1
            gap, v_lead = _leader_gap(ag, poses[others], dims[others], speed[others])
            if ag.spec.yielding and not ag.committed:
                stop_gap = ag.spec.stop_line_s_m - (ag.s_m + 0.5 * ag.spec.length_m)
                if stop_gap <= 0.0:
                    ag.committed = True
                elif self._must_wait(ag, ego_route_s, ego_v, ego_dims[0]) and stop_gap < gap:
                    gap, v_lead = stop_gap, 0.0
            v0 = curve_speed(ag.route, ag.s_m, ag.desired_speed_mps, ag.spec.idm.decel_mps2)
            accels.append(idm_accel(ag.v_mps, v0, gap, ag.v_mps - v_lead, ag.spec.idm))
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
