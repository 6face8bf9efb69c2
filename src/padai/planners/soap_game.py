"""SOAP's `is_safe_plan` on our map: shadows and tracked cars turned into the game's checks.

    world = GameWorld.build(road, scenario)
    tracked = track_agents(obs, world)              # once per observation
    snap = snapshot(world, shadows, tracked)        # once per sensed (or predicted) shadow set
    is_safe(world, snap, p_m, l_m, v_mps, t_s)      # for any ego state after the sense time
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from padai.planners.soap_checks import (Car, Conflict, crossing_ok, Ego, GameParams, Hidden,
                                        leader_ok, Overtake, shadow_stop_ok, shield_ok)
from padai.world.double_integrator import Dynamics
from padai.perception.shadows import (build_tracks, CROSSING, FORWARD, ONCOMING, ShadowParams,
                                         ShadowState, Track)
from padai.types import Observation
from padai.world.geometry import box_corners_one
from padai.world.road import RoadMap
from padai.world.scenario import Scenario

CAR = Dynamics(15.0, 4.0, 8.0)  # SOAP's tracked cars: v_max, a_acc, a_dec
TRUCK = Dynamics(15.0, 2.0, 4.0)  # ...and its truck


@dataclass(frozen=True)
class GameWorld:
    """What stays fixed over an episode."""

    tracks: tuple[Track, ...]
    ego: Ego
    hidden: Dynamics  # a hidden car
    game: GameParams
    shadow: ShadowParams
    lane_width_m: float  # the ego lane
    l_clear_m: float  # up to this lateral offset the ego stays out of the opposing lane [m]

    @staticmethod
    def build(road: RoadMap, scenario: Scenario, ego_dyn: Dynamics, hidden: Dynamics,
              game: GameParams, shadow: ShadowParams) -> 'GameWorld':
        width = road.lanes[road.ego_route[0]].width_m
        spec = scenario.ego
        return GameWorld(build_tracks(road, scenario, shadow),
                         Ego(spec.length_m, spec.width_m, ego_dyn), hidden, game, shadow,
                         width, 0.5 * width - 0.5 * spec.width_m)


@dataclass(frozen=True)
class Tracked:
    """The cars the ego tracks, sorted into the lanes of the game, at their sense time."""

    t_sense_s: float
    own: tuple[tuple[Car, float, float], ...]  # ego lane: (car, lateral offset, width)
    oncoming: tuple[Car, ...]  # along the route, speed towards the ego
    crossing: tuple[tuple[Car, ...], ...]  # per track (empty for non-crossing tracks)
    poses: tuple[tuple[float, float, float, float, float, float], ...]  # x, y, yaw, v, L, W

    def boxes(self, t_s: float) -> np.ndarray:
        """Footprints [N, 4, 2] predicted at t_s (constant velocity)."""
        dt = t_s - self.t_sense_s
        return np.array([box_corners_one(x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw),
                                         yaw, ln, w) for x, y, yaw, v, ln, w in self.poses]
                        ).reshape(-1, 4, 2)


def track_agents(obs: Observation, world: GameWorld) -> Tracked:
    """Tracked cars from an observation (their last seen state, predicted to now)."""
    route = obs.road.route_path
    own, oncoming, poses = [], [], []
    crossing = [[] for _ in world.tracks]
    for a in obs.agents:
        dyn = TRUCK if a.agent_class == 'truck' else CAR
        # Constant-speed prediction over the time since it was last seen.
        x = a.x_m + a.v_mps * a.time_since_seen_s * math.cos(a.yaw_rad)
        y = a.y_m + a.v_mps * a.time_since_seen_s * math.sin(a.yaw_rad)
        poses.append((x, y, a.yaw_rad, a.v_mps, a.length_m, a.width_m))
        s, d, heading = route.project_point(x, y, obs.ego.s_m)
        along = math.cos(a.yaw_rad - heading)
        if abs(d) < 0.5 * (world.lane_width_m + a.width_m) and along > 0.5:
            own.append((Car(s, a.v_mps * along, a.length_m, dyn), d, a.width_m))
        elif along < -0.5 and 0.0 <= s <= route.length:
            oncoming.append(Car(s, -a.v_mps * along, a.length_m, dyn))
        for k, track in enumerate(world.tracks):
            if track.kind != CROSSING:
                continue
            ts, td, th = track.path.project_point(x, y, track.s_conflict_m)
            if abs(td) < 0.5 * (track.width_m + a.width_m) and math.cos(a.yaw_rad - th) > 0.5:
                crossing[k].append(Car(ts, a.v_mps, a.length_m, dyn))
    return Tracked(obs.t_s, tuple(own), tuple(oncoming), tuple(tuple(c) for c in crossing),
                   tuple(poses))


@dataclass(frozen=True)
class Snapshot:
    """The game's view at one sense time."""

    t_sense_s: float
    own_shadow_starts: np.ndarray  # near ends of the forward shadows, sorted [m]
    own_shadow_ends: np.ndarray  # their far ends [m]
    conflicts: tuple[Conflict, ...]
    oncoming_hidden: tuple[Hidden, ...]  # along the route, near end first
    tracked: Tracked


def snapshot(world: GameWorld, state: ShadowState, tracked: Tracked) -> Snapshot:
    """The shadows of `state` (sensed or predicted at state.t_s) with the tracked cars."""
    ego = world.ego
    starts, ends, conflicts, oncoming = [], [], [], []
    for k, (track, shadows) in enumerate(zip(world.tracks, state.shadows)):
        if track.kind == FORWARD:
            starts += [sh.s_in_m for sh in shadows]
            ends += [sh.s_out_m for sh in shadows]
        elif track.kind == ONCOMING:
            for sh in shadows:
                near, far = np.interp([sh.s_out_m, sh.s_in_m], track.s_grid, track.route_s)
                oncoming.append(Hidden(float(near), float(far), sh.v_bound_mps))
        elif track.kind == CROSSING:
            half_o, half_e = 0.5 * track.width_m, 0.5 * track.conflict_width_m
            s_c = track.s_route_conflict_m
            conflicts.append(Conflict(
                s_c - half_o - 0.5 * ego.length_m, s_c + half_o + 0.5 * ego.length_m,
                track.s_conflict_m - half_e, track.s_conflict_m + half_e,
                tuple(Hidden(sh.s_in_m, sh.s_out_m, sh.v_bound_mps) for sh in shadows),
                tracked.crossing[k]))
    order = np.argsort(starts)
    return Snapshot(float(state.t_s), np.asarray(starts)[order], np.asarray(ends)[order],
                    tuple(conflicts), tuple(oncoming), tracked)


def _own_shadow(snap: Snapshot, p_m: float) -> float:
    """Near end of the nearest forward shadow not wholly behind p_m (inf: none in range)."""
    i = np.flatnonzero(snap.own_shadow_ends > p_m)
    return float(snap.own_shadow_starts[i[0]]) if len(i) else math.inf


def is_safe(world: GameWorld, snap: Snapshot, p_m: float, l_m: float, v_mps: float, t_s: float
            ) -> bool:
    """SOAP's `is_safe_plan`: the ego at (p, l, v) at t_s wins the game of `snap`."""
    ego, game, tr = world.ego, world.game, snap.tracked
    t0 = snap.t_sense_s
    shadow_m = _own_shadow(snap, p_m)
    in_own_lane = l_m - 0.5 * ego.width_m < 0.5 * world.lane_width_m
    if in_own_lane and shadow_m - p_m <= game.shadow_range_m:
        if not shadow_stop_ok(v_mps, shadow_m - p_m, ego, game):
            return False
    for car, d, width in tr.own:
        beside = abs(d - l_m) < 0.5 * (width + ego.width_m)
        if beside and car.s_m > p_m and not leader_ok(p_m, v_mps, t_s, car, t0, ego, game):
            return False
    if snap.conflicts and not crossing_ok(p_m, v_mps, t_s, snap.conflicts, t0, ego,
                                          world.hidden, game).safe:
        return False
    if l_m > world.l_clear_m:
        o = Overtake(world.l_clear_m, tuple(c for c, _, _ in tr.own), shadow_m,
                     snap.oncoming_hidden, tr.oncoming)
        if not shield_ok(p_m, l_m, v_mps, t_s, o, t0, ego, world.hidden, game):
            return False
    return True
