"""SOAP (Zhang & Fisac, RSS 2021): safe occlusion-aware planning with active perception.

An A* search over (progress p, lateral offset l, speed v, time t) in steps of 0.5 s maximises
progress; a child is kept only if the ego wins the zero-sum game against a hidden car from it
(`soap_game.is_safe`), judged on the shadows its parent predicts from its own pose: poses that
reveal more space allow faster, still-safe states (active perception; `baseline=True` skips the
prediction). Between replans the next planned node is re-checked every call against the real
shadows; when it fails, or the search does, a fallback brakes, coasts or speeds through.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from padai.decision.trajectory import Trajectory
from padai.perception.sensor import sensor_origin
from padai.perception.visibility import occluder_edges, visible_region
from padai.planners.lateral import LateralMove
from padai.planners.soap_checks import crossing_ok, GameParams
from padai.world.double_integrator import Dynamics, reach_m, stop_distance_m
from padai.planners.soap_game import GameWorld, is_safe, Snapshot, snapshot, track_agents, Tracked
from padai.perception.shadows import (hidden_points, ONCOMING, ShadowParams, ShadowState,
                                         step_shadows)
from padai.types import Observation
from padai.world.geometry import ccw
from padai.world.road import build_road
from padai.world.scenario import Scenario


@dataclass(frozen=True)
class SoapParams:
    """SOAP's search and execution; None: by scenario (overtake / junction), as theirs."""

    step_s: float = 0.5  # A* step [s]
    grid_p_m: float = 0.25  # progress grid [m]
    grid_l_m: float = 0.25  # lateral grid [m]
    grid_v_mps: float = 0.5  # speed bin of the closed set [m/s]
    closed_l_m: float = 1.0  # lateral bin of the closed set (their code's rounding) [m]
    horizon_s: float | None = None  # T_plan: 7.5 s overtake, 3 s junctions
    replan_s: float | None = None  # T_replan: 1 s overtake, 0.5 s junctions
    straddle_cost: float = 0.02  # per step straddling the two lanes
    opposite_cost: float = 0.08  # per step in the opposing lane
    hidden_v_max_mps: float = 15.0  # our drivers go up to 15 m/s, on 13.9 m/s roads too
    brake_margin_s: float = 1.0  # fallback: full brake under this much travel of margin [s]
    shield_move_s: float = 2.0  # fallback: lateral move back into the own lane [s]
    max_expansions: int = 4000  # give up (fallback) after this many popped nodes
    baseline: bool = False  # no shadow prediction at the nodes
    shadow: ShadowParams = field(default_factory=ShadowParams)
    game: GameParams = field(default_factory=GameParams)


@dataclass(frozen=True)
class _Node:
    p: float
    l: float
    v: float
    t: float
    a: float  # longitudinal acceleration over the step into this node [m/s^2]
    dl: float  # lateral move over that step [m]


class SoapPlanner:
    name = 'soap'

    def __init__(self, params: SoapParams = SoapParams()):
        self.p = params
        self._scenario_file: str | None = None
        self.last_expansions = 0

    def reset(self, scenario: Scenario) -> None:
        if scenario.file != self._scenario_file:
            self._prepare(scenario)
        self._shadows = ShadowState(None, tuple(() for _ in self.world.tracks))
        self._plan: list[_Node] | None = None
        self._plan_t = -math.inf
        self._back = LateralMove(self.p.shield_move_s)
        self.fallback = ''

    def _prepare(self, scenario: Scenario) -> None:
        p = self.p
        road = build_road(scenario)
        self.scenario, self._scenario_file = scenario, scenario.file
        lim = scenario.ego.limits
        v_max = road.lanes[road.ego_route[0]].speed_limit_mps
        self.ego_dyn = Dynamics(v_max, min(0.5 * lim.brake_max_mps2, lim.accel_max_mps2),
                                lim.brake_max_mps2)
        hidden = Dynamics(p.hidden_v_max_mps, 0.5 * lim.brake_max_mps2, lim.brake_max_mps2)
        self.world = GameWorld.build(road, scenario, self.ego_dyn, hidden, p.game, p.shadow)
        overtake = any(t.kind == ONCOMING for t in self.world.tracks)
        self.horizon_s = p.horizon_s or (7.5 if overtake else 3.0)
        self.replan_s = p.replan_s or (1.0 if overtake else 0.5)
        self.edges = occluder_edges([ccw(np.array(b.polygon, dtype=float))
                                     for b in scenario.buildings])
        self.l_range = scenario.ego.lateral_offset_range_m

    # -- shadows ---------------------------------------------------------------------------------
    def _hidden_fn(self, region: np.ndarray, sensor_xy: np.ndarray, boxes: np.ndarray):
        poly = shapely.Polygon(region)
        shapely.prepare(poly)
        sc = self.scenario

        def fn(xy):
            return hidden_points(xy, poly, sensor_xy, sc.sensor.range_m, boxes, self.p.shadow)
        return fn

    def _occluders(self, tracked: Tracked, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The tracked cars' boxes [N, 4, 2] at t_s and every occluding edge [M, 2, 2]."""
        boxes = tracked.boxes(t_s)
        edges = np.concatenate([self.edges, occluder_edges(boxes)]) if len(boxes) else self.edges
        return boxes, edges

    def _node_view(self, node: _Node, tracked: Tracked):
        """What the ego would see at `node`: the lane-point visibility test of its pose."""
        path = self.world.tracks[0].path
        x, y = (float(c) for c in path.position(node.p, node.l))
        yaw = float(path.heading(node.p))
        origin = sensor_origin(x, y, yaw, self.scenario.sensor.mount_x_m)
        boxes, edges = self._occluders(tracked, node.t)
        region = visible_region(origin, self.scenario.sensor.range_m, edges)
        return self._hidden_fn(region, origin, boxes)

    def _predict(self, state: ShadowState, node: _Node, tracked: Tracked) -> ShadowState:
        """The shadows the ego would have at `node`, seeing from its pose (newly seen space is
        empty; the tracked cars, at constant velocity, occlude)."""
        return step_shadows(self.world.tracks, state, node.t, node.p,
                            self._node_view(node, tracked), self.world.hidden, self.p.shadow)

    # -- search ----------------------------------------------------------------------------------
    def _moves(self, n: _Node):
        """SOAP's lateral moves from n that our ego can make: (dl, l_new, a_lat, j_lo, j_hi),
        the progress steps j * grid_p within the friction circle left by each."""
        p, dt = self.p, self.p.step_s
        a_dec, a_acc = self.ego_dyn.a_dec_mps2, self.ego_dyn.a_acc_mps2
        k_max = int(round(a_dec * dt * dt / 4.0 / p.grid_l_m + 1e-9))
        for k in range(-k_max, k_max + 1):
            dl = k * p.grid_l_m
            l_new = n.l + dl
            if not self.l_range[0] - 1e-9 <= l_new <= self.l_range[1] + 1e-9:
                continue
            a_lat = 4.0 * abs(dl) / (dt * dt)
            a_lon = math.sqrt(max(a_dec * a_dec - a_lat * a_lat, 0.0))
            lo = n.v * dt - 0.5 * a_lon * dt * dt
            hi = n.v * dt + 0.5 * min(a_acc, a_lon) * dt * dt
            yield (dl, l_new, a_lat, int(math.ceil(max(lo, 0.0) / p.grid_p_m - 1e-9)),
                   int(math.floor(hi / p.grid_p_m + 1e-9)))

    def _children(self, n: _Node):
        p, dt = self.p, self.p.step_s
        kappa = self.scenario.ego.limits.curvature_max_1pm
        for dl, l_new, a_lat, j_lo, j_hi in self._moves(n):
            for j in range(j_lo, j_hi + 1):
                dp = j * p.grid_p_m
                if abs(dl) > 3.0 * dp + 1e-9:
                    continue
                a = 2.0 * (dp - n.v * dt) / (dt * dt)
                v = n.v + a * dt
                if v < -1e-9 or v > self.ego_dyn.v_max_mps + 1e-9:
                    continue
                v = max(v, 0.0)
                # Our ego must also follow it: lateral accel within the curvature limit.
                if dl and a_lat > kappa * min(n.v, v) ** 2:
                    continue
                yield _Node(n.p + dp, l_new, v, n.t + dt, a, dl)

    def _safe_children(self, n: _Node, view: Snapshot) -> list[_Node]:
        """The children from which the ego wins the game of `view`, in `_children`'s order."""
        return [c for c in self._children(n) if is_safe(self.world, view, c.p, c.l, c.v, c.t)]

    def _cost(self, n: _Node) -> float:
        w, half = self.world.lane_width_m, 0.5 * self.scenario.ego.width_m
        if n.l - half >= 0.5 * w:
            return self.p.opposite_cost
        return self.p.straddle_cost if n.l + half > 0.5 * w else 0.0

    def _h(self, n: _Node, t_end: float) -> float:
        a = self.ego_dyn.a_acc_mps2
        dyn = Dynamics(self.ego_dyn.v_max_mps + 0.5 * a * self.p.step_s, a, 1.0)
        return -(n.p + reach_m(n.v, t_end - n.t, dyn))

    def _search(self, root: _Node, snap: Snapshot, shadows: ShadowState, tracked: Tracked
                ) -> list[_Node] | None:
        """The plan, root first, or None where no safe one was found."""
        p = self.p
        t_end = root.t + self.horizon_s - 1e-6
        goal = self.scenario.ego.goal_s_m
        nodes, parents = [root], [-1]
        views: dict[int, tuple[ShadowState, Snapshot]] = {0: (shadows, snap)}
        heap = [(self._h(root, t_end), 0.0, 0)]
        closed = set()
        self.last_expansions = 0
        while heap and self.last_expansions < p.max_expansions:
            _, g, i = heapq.heappop(heap)
            node = nodes[i]
            key = (round((node.p - root.p) / p.grid_p_m), round(node.l / p.closed_l_m),
                   round((node.t - root.t) / p.step_s), round(node.v / p.grid_v_mps))
            if key in closed:
                continue
            closed.add(key)
            self.last_expansions += 1
            if node.t >= t_end or (node.p >= goal and node.l <= 1e-9):
                chain = [i]
                while parents[chain[-1]] >= 0:
                    chain.append(parents[chain[-1]])
                return [nodes[k] for k in reversed(chain)]
            if i and not p.baseline:
                state = self._predict(views[parents[i]][0], node, tracked)
                views[i] = (state, snapshot(self.world, state, tracked))
            view = views.get(i, views[0])[1]
            for child in self._safe_children(node, view):
                nodes.append(child)
                parents.append(i)
                g2 = g + self._cost(child)
                heapq.heappush(heap, (g2 + self._h(child, t_end), g2, len(nodes) - 1))
        return None

    # -- execution -------------------------------------------------------------------------------
    def plan(self, obs: Observation) -> Trajectory:
        ego = obs.ego
        tracked = track_agents(obs, self.world)
        boxes = tracked.boxes(obs.t_s)
        self._shadows = step_shadows(
            self.world.tracks, self._shadows, obs.t_s, ego.s_m,
            self._hidden_fn(obs.visible_region, obs.sensor_xy, boxes), self.world.hidden,
            self.p.shadow)
        snap = snapshot(self.world, self._shadows, tracked)
        self.fallback = ''
        if self._plan is not None:
            nxt = next((n for n in self._plan if n.t > obs.t_s + 1e-6), None)
            stale = obs.t_s - self._plan_t >= self.replan_s - 1e-6
            if stale or nxt is None or not is_safe(
                    self.world, snap, nxt.p, nxt.l, nxt.v, nxt.t):
                self._plan = None
        if self._plan is None:
            root = _Node(ego.s_m, ego.d_m, ego.v_mps, obs.t_s, 0.0, 0.0)
            self._plan = self._search(root, snap, self._shadows, tracked)
            self._plan_t = obs.t_s
        if self._plan is None:
            return self._fallback(obs, snap)
        return self._trajectory(obs, self._plan)

    def _fallback(self, obs: Observation, snap: Snapshot) -> Trajectory:
        """SOAP's fallback for one step: brake hard when the stopping margin is under about
        `brake_margin_s` of travel, else coast, or speed through a junction that only "fast"
        passes; back towards the own lane from the opposing one."""
        ego, world = obs.ego, self.world
        v = ego.v_mps
        verdict = crossing_ok(ego.s_m, v, obs.t_s, snap.conflicts, snap.t_sense_s, world.ego,
                              world.hidden, world.game)
        ahead = snap.own_shadow_starts[snap.own_shadow_ends > ego.s_m][:1].tolist()
        ahead += [c.s_m - 0.5 * c.length_m for c, d, w in snap.tracked.own if c.s_m > ego.s_m
                  and abs(d - ego.d_m) < 0.5 * (w + world.ego.width_m)]
        # A zone not yet left stands for a car at its near edge (inside it: no room at all).
        ahead += [c.z_in_m + 0.5 * world.ego.length_m + world.game.slack_m
                  for c in snap.conflicts if c.z_out_m > ego.s_m]
        room = min(ahead, default=math.inf) - ego.s_m - world.ego.length_m - world.game.slack_m
        margin = room - stop_distance_m(v, world.ego.dyn)
        if not verdict.can_stop and verdict.fast_ok and not verdict.slow_ok:
            a, self.fallback = world.ego.dyn.a_acc_mps2, 'fast'
        elif margin < v * self.p.brake_margin_s:
            a, self.fallback = -world.ego.dyn.a_dec_mps2, 'brake'
        else:
            a, self.fallback = 0.0, 'coast'
        # In 0.1 s steps: a stop within a planning step must not dilute the braking.
        tau = np.arange(0.0, 2.0 * self.p.step_s + 1e-9, self.scenario.dt_s)
        vs = np.clip(v + a * tau, 0.0, max(world.ego.dyn.v_max_mps, v))
        s = ego.s_m + np.concatenate([[0.0], np.cumsum(0.5 * (vs[1:] + vs[:-1]) * np.diff(tau))])
        target = 0.0 if ego.d_m > world.l_clear_m else ego.d_m
        d, d_rate = self._back.sample(obs, target, tau)
        path = obs.road.route_path
        xy = path.position(s, d)
        yaw = path.heading(s) + np.arctan2(d_rate, np.maximum(vs, 1.0))
        return Trajectory(obs.t_s + tau, xy[:, 0], xy[:, 1], yaw, vs, np.gradient(vs, tau))

    def _trajectory(self, obs: Observation, plan: list[_Node]) -> Trajectory:
        """The plan sampled every simulation step from now: constant acceleration and a
        bang-bang lateral move within each step."""
        dt_sim = self.scenario.dt_s
        t = np.arange(obs.t_s, plan[-1].t + 1e-6, dt_sim)
        if len(t) < 2:
            t = np.array([obs.t_s, obs.t_s + dt_sim])
        starts = np.array([n.t for n in plan[:-1]])
        k = np.clip(np.searchsorted(starts, t, side='right') - 1, 0, len(plan) - 2)
        nxt = [plan[j + 1] for j in k]
        base = [plan[j] for j in k]
        tau = np.clip(t - starts[k], 0.0, self.p.step_s)
        a = np.array([n.a for n in nxt])
        v0 = np.array([n.v for n in base])
        v = np.maximum(v0 + a * tau, 0.0)
        s = np.array([n.p for n in base]) + v0 * tau + 0.5 * a * tau * tau
        u = tau / self.p.step_s
        dl = np.array([n.dl for n in nxt])
        frac = np.where(u < 0.5, 2.0 * u * u, 1.0 - 2.0 * (1.0 - u) ** 2)
        rate = np.where(u < 0.5, 4.0 * u, 4.0 * (1.0 - u)) / self.p.step_s
        d = np.array([n.l for n in base]) + dl * frac
        path = obs.road.route_path
        xy = path.position(s, d)
        yaw = path.heading(s) + np.arctan2(dl * rate, np.maximum(v, 0.5))
        return Trajectory(t, xy[:, 0], xy[:, 1], yaw, v, np.gradient(v, t))
