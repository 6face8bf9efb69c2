"""SOAP's information space: shadows, the stretches of the lanes that matter that nobody sees.

A *track* is one lane path, in its direction of travel, sampled every 0.5 m:

- `forward`: the ego route; a hidden car there drives away from the ego (forward shadows);
- `oncoming`: a lane the ego may swerve into that runs the other way (backward shadows);
- `crossing`: a lane path that crosses the ego route (backward shadows, up to the conflict).

A shadow is one hidden interval [s_in, s_out] of a track (intervals, where SOAP keeps trees over
lane links: a track is a whole chain of successor lanes, so growth spills into successors by
construction). Each tick it grows by the reach of a hidden car at the shadow's speed bound (a_acc
up to v_max), then is re-scanned: the part now seen is known empty, so the shadow shrinks, or
splits where a seen stretch lies between hidden ones. Hidden space outside every grown shadow is
empty too, except where a shadow's end is open (beyond the window of the track, or cut at 40 m):
cars may come from there at any speed.

The speed bound: the upstream end s_in of a shadow keeps a history of (t_k, s_k), the times at
which it first lay at each position. A car hidden now at x = s_out - 3 m (the depth - 3 m point)
was hidden at t_k, so at or past s_k. With dt = t - t_k and ds = x - s_k:
v_in = max(0, (ds - a_dec dt^2 / 2) / dt), v <= min(v_max, sqrt(v_in^2 + 2 a_acc ds));
the minimum over samples, the maximum over the branches merged into the shadow. Samples older
than v_max / a_acc are dropped; shadows shorter than 3 m hold v = 0; cut ones v_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import shapely

from padai.perception.hidden import lane_chains
from padai.world.double_integrator import Dynamics, reach_m
from padai.world.geometry import points_in_convex
from padai.world.road import Polyline, RoadMap
from padai.world.scenario import Scenario
from padai.world.traffic import route_crossing

History = tuple[tuple[float, float], ...]  # (t_s, s_in_m), oldest first
HiddenFn = Callable[[np.ndarray], np.ndarray]  # points [P, 2] -> hidden [P] bool

FORWARD, ONCOMING, CROSSING = 'forward', 'oncoming', 'crossing'


@dataclass(frozen=True)
class ShadowParams:
    """How shadows are sampled, cut and bounded."""

    sample_step_m: float = 0.5
    """Spacing of the lane samples [m]."""
    seen_radius_m: float = 5.0
    """Lane points this close to the sensor count as seen [m]."""
    min_depth_m: float = 3.0
    """The speed bound is evaluated this far inside the shadow's end; shorter shadows hold a
    stopped car at most [m]."""
    max_depth_m: float = 40.0
    """Backward shadows are cut this far upstream of their root; forward ones deeper than this
    may hide a car at any speed [m]."""
    behind_ego_m: float = 2.5
    """Tracks are scanned from this far behind the ego [m]."""
    look_ahead_m: float = 200.0
    """...to this far ahead of it [m]."""
    zone_pad_m: float = 2.5
    """Crossing tracks are scanned this far past the conflict zone [m]."""


@dataclass(frozen=True)
class Shadow:
    """One hidden interval of a track, in the track's arc length."""

    s_in_m: float  # upstream end [m]
    s_out_m: float  # downstream end [m]
    open_in: bool  # upstream end not a seen point: cars may come from there at any speed
    open_out: bool  # downstream end beyond the scanned window (forward tracks)
    branches: tuple[History, ...]  # the upstream-bound histories merged into this shadow
    v_bound_mps: float  # fastest a hidden car in it can be now [m/s]

    @property
    def depth_m(self) -> float:
        return self.s_out_m - self.s_in_m


@dataclass(frozen=True)
class Track:
    """One lane path whose hidden stretches are tracked."""

    name: str
    kind: str  # FORWARD, ONCOMING or CROSSING
    path: Polyline  # in the direction of travel
    s_grid: np.ndarray  # [N] sample arc lengths [m]
    xy: np.ndarray  # [N, 2] sample positions
    route_s: np.ndarray  # [N] the samples' arc length along the ego route [m]
    width_m: float  # lane width [m]
    s_conflict_m: float = math.nan  # CROSSING: where it crosses the ego route, along it [m]
    s_route_conflict_m: float = math.nan  # ...and along the ego route [m]
    conflict_width_m: float = 0.0  # CROSSING: width of the ego lane it crosses [m]


@dataclass(frozen=True)
class ShadowState:
    """All shadows at one time."""

    t_s: float | None  # None: nothing scanned yet
    shadows: tuple[tuple[Shadow, ...], ...]  # per track


def speed_bound_mps(branches: tuple[History, ...], t_s: float, x_m: float, dyn: Dynamics
                    ) -> float:
    """SOAP's history speed bound [m/s] of a car hidden at x_m now (module docstring)."""
    best = 0.0
    for history in branches:
        v = dyn.v_max_mps
        for t_k, s_k in history:
            dt = t_s - t_k
            if dt <= 1e-9:
                continue
            ds = max(x_m - s_k, 0.0)
            v_in = max(0.0, (ds - 0.5 * dyn.a_dec_mps2 * dt * dt) / dt)
            v = min(v, math.sqrt(v_in * v_in + 2.0 * dyn.a_acc_mps2 * ds))
        best = max(best, v)
        if best >= dyn.v_max_mps:
            break
    return best


def grow(shadow: Shadow, dt_s: float, dyn: Dynamics) -> Shadow:
    """The shadow after dt_s: its downstream end advanced by a hidden car's reach."""
    return replace(shadow, s_out_m=shadow.s_out_m + reach_m(shadow.v_bound_mps, dt_s, dyn))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [i0, i1] (inclusive) of the True runs of a bool array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1)
                    .tolist()))


def rescan(grown: tuple[Shadow, ...] | None, s: np.ndarray, hidden: np.ndarray, t_s: float,
           kind: str, dyn: Dynamics, p: ShadowParams) -> tuple[Shadow, ...]:
    """The shadows of one track after a visibility update.

    grown: the previous shadows already grown to t_s, or None on the first scan (every hidden
    point may hide a car); s [M]: the window's sample arc lengths, hidden [M] their visibility.
    """
    m = len(s)
    if m == 0:
        return ()
    if grown is None:
        cand = hidden.copy()
    else:
        cover = np.zeros(m, dtype=bool)
        for sh in grown:
            lo = -math.inf if sh.open_in else sh.s_in_m
            hi = math.inf if sh.open_out else sh.s_out_m
            cover |= (s >= lo - 1e-9) & (s <= hi + 1e-9)
        cand = hidden & cover
    out = []
    for i0, i1 in _runs(cand):
        a, b = float(s[i0]), float(s[i1])
        parents = [] if grown is None else [
            sh for sh in grown if (sh.open_in or sh.s_in_m <= b + 1e-9)
            and (sh.open_out or sh.s_out_m >= a - 1e-9)]
        branches: tuple[History, ...] = ()
        for sh in parents:
            branches += tuple(h for h in sh.branches if h not in branches)
        # Upstream end: the point before the run, or a parent's own bound where that point is
        # hidden but outside every shadow (known empty); the window's first point is open.
        open_in = i0 == 0
        s_in = a if open_in else float(s[i0 - 1])
        if parents and not open_in:
            s_in = max(s_in, min(-math.inf if sh.open_in else sh.s_in_m for sh in parents))
        if not open_in and not hidden[i0 - 1]:
            # The bound was seen at t_s: every car now in the run was past it then.
            branches = tuple(_record(h, t_s, s_in) for h in (branches or ((),)))
        # Downstream end: the next point, or no further than a parent grew.
        open_out = kind == FORWARD and i1 == m - 1
        s_out = float(s[i1 + 1]) if i1 + 1 < m else b
        if parents:
            s_out = max(b, min(s_out, max(math.inf if sh.open_out else sh.s_out_m
                                          for sh in parents)))
        if kind != FORWARD and s_out - s_in > p.max_depth_m:
            s_in, open_in = s_out - p.max_depth_m, True  # cut: any speed beyond
        if open_in:
            branches = ((),)  # nothing is known of cars that may come from upstream
        out.append(_bounded(s_in, s_out, open_in, open_out, branches, t_s, kind, dyn, p))
    return tuple(out)


def _record(history: History, t_s: float, s_m: float) -> History:
    """The history with the bound at s_m from t_s on (kept once per position)."""
    if history and abs(history[-1][1] - s_m) < 1e-9:
        return history
    return history + ((t_s, s_m),)


def _bounded(s_in: float, s_out: float, open_in: bool, open_out: bool,
             branches: tuple[History, ...], t_s: float, kind: str, dyn: Dynamics,
             p: ShadowParams) -> Shadow:
    """A shadow with its speed bound, its histories pruned to v_max / a_acc."""
    keep = dyn.v_max_mps / dyn.a_acc_mps2
    branches = tuple(tuple(x for x in h if t_s - x[0] <= keep + 1e-9) for h in branches)
    depth = s_out - s_in
    cut = open_in or (kind == FORWARD and (open_out or depth > p.max_depth_m))
    if cut:
        v = dyn.v_max_mps
    elif depth < p.min_depth_m:
        v = 0.0
    else:
        v = speed_bound_mps(branches or ((),), t_s, s_out - p.min_depth_m, dyn)
    return Shadow(s_in, s_out, open_in, open_out, branches, v)


# -- the map's tracks and the tick ----------------------------------------------------------------

def _samples(path: Polyline, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    s = np.arange(0.0, path.length + 1e-9, step_m)
    return s, path.position(s)


def build_tracks(road: RoadMap, scenario: Scenario, p: ShadowParams) -> tuple[Track, ...]:
    """The ego route, the lanes that cross it and the opposing lanes the ego may swerve into."""
    route = road.route_path
    ego_lane = road.lanes[road.ego_route[0]]
    s, xy = _samples(route, p.sample_step_m)
    tracks = [Track('+'.join(road.ego_route), FORWARD, route, s, xy, s, ego_lane.width_m)]
    lo, hi = scenario.ego.lateral_offset_range_m
    reach_d = (lo - 0.5 * ego_lane.width_m, hi + 0.5 * ego_lane.width_m)
    for chain in lane_chains(road):
        if list(chain) == list(road.ego_route):
            continue
        path = road.route(chain)
        lane = road.lanes[chain[0]]
        s, xy = _samples(path, p.sample_step_m)
        rs, rd = route.project(xy)
        cross = route_crossing(path, route)
        if cross is not None:
            tracks.append(Track('+'.join(chain), CROSSING, path, s, xy, rs, lane.width_m,
                                cross[0], cross[1], ego_lane.width_m))
            continue
        along = np.cos(path.heading(s) - route.heading(np.clip(rs, 0.0, route.length)))
        beside = (rd > reach_d[0]) & (rd < reach_d[1]) & (rs > 0.0) & (rs < route.length)
        if beside.any() and (along[beside] < -0.5).all():
            tracks.append(Track('+'.join(chain), ONCOMING, path, s, xy, rs, lane.width_m))
    return tuple(tracks)


def window(track: Track, ego_s_m: float, p: ShadowParams) -> tuple[int, int]:
    """Index range [i0, i1) of the samples scanned with the ego at route arc length ego_s_m."""
    if track.kind == CROSSING:
        lo = track.s_conflict_m - p.look_ahead_m
        hi = track.s_conflict_m + 0.5 * track.conflict_width_m + p.zone_pad_m
        return (int(np.searchsorted(track.s_grid, lo)),
                int(np.searchsorted(track.s_grid, hi, side='right')))
    ahead = (track.route_s >= ego_s_m - p.behind_ego_m) & (
        track.route_s <= ego_s_m + p.look_ahead_m)
    idx = np.flatnonzero(ahead)
    return (int(idx[0]), int(idx[-1]) + 1) if len(idx) else (0, 0)


def step_shadows(tracks: tuple[Track, ...], state: ShadowState, t_s: float, ego_s_m: float,
                 hidden_fn: HiddenFn, dyn: Dynamics, p: ShadowParams) -> ShadowState:
    """Grow every shadow to t_s and re-scan the tracks with what is hidden now."""
    scans = []
    for track in tracks:
        i0, i1 = window(track, ego_s_m, p)
        scans.append((i0, i1, hidden_fn(track.xy[i0:i1])))
    return scan_shadows(tracks, state, t_s, scans, dyn, p)


Scan = tuple[int, int, np.ndarray]  # a track's window [i0, i1) and its samples' hidden flags


def scan_shadows(tracks: tuple[Track, ...], state: ShadowState, t_s: float,
                 scans: list[Scan] | tuple[Scan, ...], dyn: Dynamics, p: ShadowParams
                 ) -> ShadowState:
    """Grow every shadow to t_s and re-scan track k with scans[k] = (i0, i1, hidden [i1 - i0])."""
    out = []
    for k, (track, (i0, i1, hidden)) in enumerate(zip(tracks, scans)):
        grown = None
        if state.t_s is not None:
            grown = tuple(grow(sh, t_s - state.t_s, dyn) for sh in state.shadows[k])
        out.append(rescan(grown, track.s_grid[i0:i1], hidden, t_s, track.kind, dyn, p))
    return ShadowState(t_s, tuple(out))


def hidden_points(xy: np.ndarray, region: shapely.Polygon, sensor_xy: np.ndarray,
                  range_m: float, occupied: np.ndarray, p: ShadowParams) -> np.ndarray:
    """Which lane points [P, 2] are hidden: outside the visible region (prepared polygon) or
    beyond range, and neither within `seen_radius_m` of the sensor nor inside the footprint of
    a tracked vehicle (occupied [N, 4, 2], counter-clockwise): no one hides inside a car the
    ego sees, and that car is the checks' business."""
    if len(xy) == 0:
        return np.zeros(0, dtype=bool)
    dist = np.hypot(xy[:, 0] - sensor_xy[0], xy[:, 1] - sensor_xy[1])
    seen = shapely.contains_xy(region, xy[:, 0], xy[:, 1]) & (dist <= range_m)
    seen |= dist <= p.seen_radius_m
    for box in occupied:
        lo, hi = box.min(axis=0), box.max(axis=0)
        near = ((xy >= lo) & (xy <= hi)).all(axis=1)
        if near.any():
            seen[near] |= points_in_convex(xy[near], box)
    return ~seen
