"""The vectorised, ego-centric observation of the occluded scene (paper Sec. III.A).

Everything is expressed in the ego frame: the ego's centre at the origin, its heading along +x,
left along +y. The scene becomes up to P polylines of up to V vectors with F = 9 features each:

    (x_start, y_start, x_end, y_end, speed, cos_yaw, sin_yaw, t_rel_s, valid)

- positions are in the ego frame divided by `range_m` (unitless);
- speed is divided by `speed_scale_mps`; yaw is relative to the ego heading;
- t_rel_s is in seconds relative to now (<= 0), not scaled;
- visible-region and lane vectors have speed 0 and t_rel 0; their (cos, sin) give the direction
  of the vector; agent- and ego-history vectors join consecutive history points (0.1 s apart,
  or across a gap while the agent was hidden) and carry the end point's speed, yaw and time;
- padded vectors and padded polylines are all zeros (valid = 0).

Polylines come in a fixed order (padding last): the visible region's boundary (resampled at
equal arc length, starting where the ray from the sensor along the ego heading leaves it, going
counter-clockwise), the ego's own history, the observed agents, the lanes. Agents come only
from `Observation.agents`, i.e. what the ego perceives; a hidden agent appears nowhere.

`observe` returns a dict of numpy arrays (`observation_shapes`): `vectors` [P, V, F] float32,
`vector_mask` [P, V] bool, `polyline_type` [P] int64 (`PolylineType`), `polyline_mask` [P] bool,
`ego_state` [E] float32, E = 5: (speed / speed_scale_mps, acceleration / accel_scale_mps2,
lateral offset d on the route / lateral_scale_m, heading relative to the route / pi, distance
to the goal along the route / goal_scale_m). With `representation='grid'`: `grid` [C, H, W]
(`padai.perception.grid`) and the same `ego_state`.
"""

from __future__ import annotations

import enum
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from padai.types import EgoState, Observation
from padai.world.road import RoadMap

VECTOR_FEATURES = 9  # F
EGO_FEATURES = 5  # E


class PolylineType(enum.IntEnum):
    """Values of `polyline_type`."""

    PAD = 0
    VISIBLE_REGION = 1
    LANE = 2
    AGENT = 3
    EGO = 4


@dataclass(frozen=True)
class ObservationConfig:
    """Layout and scales of the observation."""

    representation: str = 'vector'
    """'vector' (the paper's polylines) or 'grid' (the occupancy-grid ablation)."""
    max_polylines: int = 48
    """P: polylines in the array; lanes farthest from the ego are dropped first when full."""
    max_vectors: int = 20
    """V: vectors per polyline; longer lines are split into several polylines."""
    vr_vectors: int = 120
    """Vectors the visible-region boundary is resampled to (ceil(vr_vectors / V) polylines)."""
    lane_spacing_m: float = 2.0
    """Spacing of the key points sampled along lane lines [m]."""
    lane_edges: bool = False
    """False: lane centrelines only; True: also both edges of every lane (more polylines)."""
    max_agents: int = 8
    """Observed agents kept (the nearest to the ego when there are more)."""
    history_steps: int = 10
    """Vectors of agent history (at the simulation step, 0.1 s), at most V."""
    ego_history_steps: int = 10
    """Vectors of the ego's own history, at most V."""
    range_m: float = 100.0
    """Scale of positions [m]: ego-frame coordinates are divided by it."""
    speed_scale_mps: float = 15.0
    """Scale of speeds [m/s]."""
    accel_scale_mps2: float = 8.0
    """Scale of the ego's acceleration [m/s^2]."""
    lateral_scale_m: float = 3.5
    """Scale of the ego's lateral offset from its route [m]."""
    goal_scale_m: float = 200.0
    """Scale of the ego's distance to the goal along its route [m]."""
    use_visible_region: bool = True
    """False (ablation): no visible-region polylines (no VR channel content in the grid)."""
    grid_cells: int = 64
    """Grid: H = W cells."""
    grid_cell_m: float = 1.5
    """Grid: cell size [m]."""
    grid_behind_m: float = 24.0
    """Grid: how far the grid reaches behind the ego centre [m] (the rest lies ahead)."""

    def __post_init__(self):
        if self.representation not in ('vector', 'grid'):
            raise ValueError(f'representation: expected vector or grid, got '
                             f'{self.representation!r}')
        for name in ('max_polylines', 'max_vectors', 'vr_vectors', 'max_agents',
                     'history_steps', 'ego_history_steps', 'grid_cells'):
            if getattr(self, name) < 1:
                raise ValueError(f'{name}: expected at least 1, got {getattr(self, name)}')
        for name in ('history_steps', 'ego_history_steps'):
            if getattr(self, name) > self.max_vectors:
                raise ValueError(f'{name}: expected at most max_vectors ({self.max_vectors}), '
                                 f'got {getattr(self, name)}')
        fixed = self.vr_polylines + 1 + self.max_agents
        if self.max_polylines <= fixed:
            raise ValueError(f'max_polylines: expected more than the {fixed} taken by the '
                             f'visible region, ego and agents, got {self.max_polylines}')

    @property
    def vr_polylines(self) -> int:
        """Polylines taken by the visible region."""
        return -(-self.vr_vectors // self.max_vectors) if self.use_visible_region else 0


def to_ego_frame(ego: EgoState, xy: np.ndarray) -> np.ndarray:
    """World points [..., 2] [m] into the ego frame [..., 2] [m]."""
    c, s = math.cos(ego.yaw_rad), math.sin(ego.yaw_rad)
    dx, dy = xy[..., 0] - ego.x_m, xy[..., 1] - ego.y_m
    out = np.empty(dx.shape + (2,))
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    return out


def ego_state_features(obs: Observation, cfg: ObservationConfig) -> np.ndarray:
    """The ego's own state [E] (layout in the module docstring), float32."""
    e = obs.ego
    heading = float(obs.road.route_path.heading(e.s_m))
    rel = math.remainder(e.yaw_rad - heading, 2.0 * math.pi)
    to_goal = obs.scenario.ego.goal_s_m - e.s_m
    return np.array([e.v_mps / cfg.speed_scale_mps, e.a_mps2 / cfg.accel_scale_mps2,
                     e.d_m / cfg.lateral_scale_m, rel / math.pi, to_goal / cfg.goal_scale_m],
                    dtype=np.float32)


def _path_vectors(pts: np.ndarray) -> np.ndarray:
    """Static vectors [N-1, F] along ego-frame points [N, 2] (already scaled)."""
    start, end = pts[:-1], pts[1:]
    d = end - start
    n = np.hypot(d[:, 0], d[:, 1])
    safe = np.where(n > 1e-12, n, 1.0)
    out = np.zeros((len(d), VECTOR_FEATURES))
    out[:, 0:2], out[:, 2:4] = start, end
    out[:, 5], out[:, 6] = d[:, 0] / safe, d[:, 1] / safe  # (0, 0) for a zero-length vector
    out[:, 8] = 1.0
    return out


def _track_vectors(rows: np.ndarray, ego: EgoState, now_s: float,
                   cfg: ObservationConfig) -> np.ndarray:
    """History vectors [max(N-1, 1), F] from rows [N, 5] (t, x, y, v, yaw) in the world frame;
    a single row gives one vector of zero length."""
    rows = np.concatenate([rows, rows]) if len(rows) == 1 else rows
    pts = to_ego_frame(ego, rows[:, 1:3]) / cfg.range_m
    yaw = rows[1:, 4] - ego.yaw_rad
    out = np.zeros((len(rows) - 1, VECTOR_FEATURES))
    out[:, 0:2], out[:, 2:4] = pts[:-1], pts[1:]
    out[:, 4] = rows[1:, 3] / cfg.speed_scale_mps
    out[:, 5], out[:, 6] = np.cos(yaw), np.sin(yaw)
    out[:, 7] = rows[1:, 0] - now_s
    out[:, 8] = 1.0
    return out


def visible_region_points(obs: Observation, n_vectors: int) -> np.ndarray:
    """The visible region's boundary resampled to n_vectors + 1 ego-frame points [m] (closed:
    last = first) at equal arc length, from where the ray from the sensor along the ego
    heading leaves the region, counter-clockwise."""
    poly = to_ego_frame(obs.ego, np.asarray(obs.visible_region, dtype=np.float64))
    sensor = to_ego_frame(obs.ego, np.asarray(obs.sensor_xy, dtype=np.float64))
    ring = np.concatenate([poly, poly[:1]])  # [K+1, 2]
    seg = np.diff(ring, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    # Edges crossing the heading ray upwards (counter-clockwise); the nearest one is the exit.
    y0, y1 = ring[:-1, 1] - sensor[1], ring[1:, 1] - sensor[1]
    up = (y0 < 0.0) & (y1 >= 0.0)
    w = np.where(up, -y0 / np.where(up, y1 - y0, 1.0), 0.0)
    x_cross = ring[:-1, 0] + w * seg[:, 0] - sensor[0]
    cand = np.flatnonzero(up & (x_cross > 0.0))
    if len(cand):
        k = int(cand[np.argmin(x_cross[cand])])
        u0 = cum[k] + w[k] * (cum[k + 1] - cum[k])
    else:  # degenerate region: start at the vertex nearest the heading direction
        ang = np.arctan2(poly[:, 1] - sensor[1], poly[:, 0] - sensor[0])
        u0 = cum[int(np.argmin(np.abs(ang)))]
    u = (u0 + cum[-1] * np.arange(n_vectors + 1) / n_vectors) % max(cum[-1], 1e-12)
    u[-1] = u[0]
    return np.stack([np.interp(u, cum, ring[:, 0]), np.interp(u, cum, ring[:, 1])], axis=1)


_LANE_SAMPLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def lane_key_points(road: RoadMap, spacing_m: float, edges: bool) -> list[np.ndarray]:
    """World key points [N_i, 2] along every lane line (centrelines, and both edges if asked),
    at `spacing_m` from each lane's start plus its end; cached per road."""
    return _lane_samples(road, spacing_m, edges)[0]


def _lane_samples(road: RoadMap, spacing_m: float, edges: bool) -> tuple:
    """`lane_key_points`, and the same points stacked [M, 2] with masks [M] of each line's
    first and last point; cached per road."""
    cache = _LANE_SAMPLES.setdefault(road, {})
    key = (spacing_m, edges)
    if key not in cache:
        lines = []
        for lane in road.lanes.values():
            # Stop short of the end so that no key point lands (within rounding) on it.
            s = np.append(np.arange(0.0, lane.path.length - 1e-6, spacing_m), lane.path.length)
            offsets = (0.0, 0.5 * lane.width_m, -0.5 * lane.width_m) if edges else (0.0,)
            lines.extend(lane.path.position(s, np.full_like(s, d)) for d in offsets)
        starts = np.cumsum([0] + [len(pts) for pts in lines])
        first, last = np.zeros((2, starts[-1]), dtype=np.bool_)
        first[starts[:-1]], last[starts[1:] - 1] = True, True
        cache[key] = lines, np.concatenate(lines), first, last
    return cache[key]


def _lane_polylines(obs: Observation, cfg: ObservationConfig) -> list[np.ndarray]:
    """Lane vector blocks [<= V, F]: key points within sensor range, split every V vectors.

    Every lane's points are transformed and turned into vectors in one batch; a block is a
    slice of that batch within one run of consecutive in-range points of one line.
    """
    reach = obs.scenario.sensor.range_m
    _, pts, first, last = _lane_samples(obs.road, cfg.lane_spacing_m, cfg.lane_edges)
    inside = np.hypot(pts[:, 0] - obs.sensor_xy[0], pts[:, 1] - obs.sensor_xy[1]) <= reach
    before = np.concatenate([[False], inside[:-1]]) & ~first
    after = np.concatenate([inside[1:], [False]]) & ~last
    runs = [(a, b) for a, b in zip(np.flatnonzero(inside & ~before),
                                   np.flatnonzero(inside & ~after) + 1) if b - a >= 2]
    if not runs:
        return []
    vectors = _path_vectors(to_ego_frame(obs.ego, pts) / cfg.range_m)  # [M - 1, F]
    return [vectors[k:min(k + cfg.max_vectors, b - 1)]
            for a, b in runs for k in range(a, b - 1, cfg.max_vectors)]


def vector_observation(obs: Observation, ego_history: Sequence[EgoState],
                       cfg: ObservationConfig = ObservationConfig()) -> dict[str, np.ndarray]:
    """The vectorised observation (layout in the module docstring).

    ego_history: the ego's past states at the simulation step, oldest first; `obs.ego` is
    appended unless the sequence already ends at its time.
    """
    ego, now, dt = obs.ego, obs.t_s, obs.scenario.dt_s
    blocks: list[tuple[PolylineType, np.ndarray]] = []
    if cfg.use_visible_region:
        vr = _path_vectors(visible_region_points(obs, cfg.vr_vectors) / cfg.range_m)
        blocks += [(PolylineType.VISIBLE_REGION, vr[k:k + cfg.max_vectors])
                   for k in range(0, cfg.vr_vectors, cfg.max_vectors)]
    hist = list(ego_history)
    if not hist or abs(hist[-1].t_s - now) > 1e-6:
        hist.append(ego)
    hist = hist[-(cfg.ego_history_steps + 1):]
    rows = np.array([[e.t_s, e.x_m, e.y_m, e.v_mps, e.yaw_rad] for e in hist])
    blocks.append((PolylineType.EGO, _track_vectors(rows, ego, now, cfg)))
    agents = obs.agents
    if len(agents) > cfg.max_agents:  # keep the nearest, in observation order
        dist = [math.hypot(a.x_m - ego.x_m, a.y_m - ego.y_m) for a in agents]
        keep = set(np.argsort(dist, kind='stable')[:cfg.max_agents].tolist())
        agents = tuple(a for i, a in enumerate(agents) if i in keep)
    for a in agents:
        rows = np.asarray(a.history, dtype=np.float64)[-(cfg.history_steps + 1):]
        recent = rows[:, 0] >= now - cfg.history_steps * dt - 1e-6
        recent[-1] = True
        blocks.append((PolylineType.AGENT, _track_vectors(rows[recent], ego, now, cfg)))
    lanes = _lane_polylines(obs, cfg)
    free = cfg.max_polylines - len(blocks)
    if len(lanes) > free:  # drop the lane polylines farthest from the ego
        dist = [float(np.min(np.hypot(b[:, 0], b[:, 1]))) for b in lanes]
        keep = set(np.argsort(dist, kind='stable')[:free].tolist())
        lanes = [b for i, b in enumerate(lanes) if i in keep]
    blocks += [(PolylineType.LANE, b) for b in lanes]

    p, v = cfg.max_polylines, cfg.max_vectors
    vectors = np.zeros((p, v, VECTOR_FEATURES), dtype=np.float32)
    vector_mask = np.zeros((p, v), dtype=np.bool_)
    polyline_type = np.zeros(p, dtype=np.int64)
    # Every block into its row in one scatter: row i gets block i's vectors from column 0.
    lengths = np.array([len(block) for _, block in blocks])
    rows = np.repeat(np.arange(len(blocks)), lengths)
    cols = np.arange(len(rows)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    vectors[rows, cols] = np.concatenate([block for _, block in blocks])
    vector_mask[rows, cols] = True
    polyline_type[:len(blocks)] = [kind for kind, _ in blocks]
    return {'vectors': vectors, 'vector_mask': vector_mask, 'polyline_type': polyline_type,
            'polyline_mask': polyline_type != PolylineType.PAD,
            'ego_state': ego_state_features(obs, cfg)}
