"""Road map: lanes as arc-length-parametrised polylines, the Frenet frame, the drivable area."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from padai.world.geometry import fillet, wrap_angle
from padai.world.scenario import Scenario


class Polyline:
    """An arc-length-parametrised polyline with a Frenet frame (s along, d to the left).

    Vertices are resampled at `spacing_m` so that look-ups by s are O(1).
    """

    def __init__(self, points: np.ndarray, spacing_m: float = 1.0):
        points = np.asarray(points, dtype=np.float64)
        seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-9])
        points = points[keep]
        if len(points) < 2:
            raise ValueError('a polyline needs at least two distinct points')
        s_raw = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        n = max(2, int(np.ceil(s_raw[-1] / spacing_m)) + 1)
        self.s = np.linspace(0.0, s_raw[-1], n)  # [N]
        self.xy = np.stack([np.interp(self.s, s_raw, points[:, 0]),
                            np.interp(self.s, s_raw, points[:, 1])], axis=1)  # [N, 2]
        self.length = float(self.s[-1])
        self.bounds = (self.xy.min(axis=0), self.xy.max(axis=0))  # axis-aligned box [m]
        self.bounds_py = (tuple(self.bounds[0].tolist()), tuple(self.bounds[1].tolist()))
        self.step = float(self.s[1] - self.s[0])
        d = np.diff(self.xy, axis=0)  # [N-1, 2]
        self.seg_len = np.linalg.norm(d, axis=1)
        self.tangent = d / self.seg_len[:, None]  # [N-1, 2]
        self._seg_start = self.xy[:-1]
        # Clipping bounds of the along-segment coordinate; the end segments extend to infinity.
        self._t_lo = np.zeros_like(self.seg_len)
        self._t_hi = self.seg_len.copy()
        self._t_lo[0], self._t_hi[-1] = -np.inf, np.inf
        seg_heading = np.arctan2(self.tangent[:, 1], self.tangent[:, 0])
        # Vertex headings: mean of the adjacent segments (unwrapped), so heading(s) is continuous.
        unwrapped = np.unwrap(seg_heading)
        vh = np.concatenate([[unwrapped[0]], 0.5 * (unwrapped[1:] + unwrapped[:-1]),
                             [unwrapped[-1]]])
        self.heading_v = vh  # [N], unwrapped
        self.curvature_v = np.gradient(vh, self.s)  # [N]
        # Plain-float copies for the scalar fast path (numpy's per-call overhead dominates there).
        self._py = (self.xy.tolist(), self.tangent.tolist(), vh.tolist())

    def pose_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, heading) on the centreline at one arc length s; same values as `position`
        and `heading`, computed without numpy for speed."""
        xy, tan, vh = self._py
        i = min(max(int(s / self.step), 0), len(xy) - 2)
        ds = s - i * self.step
        x = xy[i][0] + tan[i][0] * ds
        y = xy[i][1] + tan[i][1] * ds
        f = min(max(ds / self.step, 0.0), 1.0)
        h = vh[i] + (vh[i + 1] - vh[i]) * f
        return x, y, (h + math.pi) % (2.0 * math.pi) - math.pi

    def project_point(self, x: float, y: float, s_guess: float) -> tuple[float, float, float]:
        """Frenet (s, d) and route heading of one point, by a local search from `s_guess`.

        Walks segment by segment from the guess to the nearest one, so it costs a few
        microseconds where `project` costs tens; it finds the nearest point of the stretch the
        guess lies on (the global one wherever the route does not double back within a few
        metres of the point). Same conventions as `project`.
        """
        xy, tan, vh = self._py
        n_seg = len(xy) - 1
        i = min(max(int(s_guess / self.step), 0), n_seg - 1)
        direction = 0
        while True:
            t = (x - xy[i][0]) * tan[i][0] + (y - xy[i][1]) * tan[i][1]
            if t < 0.0 and i > 0 and direction <= 0:
                i, direction = i - 1, -1
            elif t > self.step and i < n_seg - 1 and direction >= 0:
                i, direction = i + 1, 1
            else:
                break
        if 0 < i:
            t = max(t, 0.0)
        if i < n_seg - 1:
            t = min(t, self.step)
        s = i * self.step + t
        d = tan[i][0] * (y - xy[i][1]) - tan[i][1] * (x - xy[i][0])
        f = min(max(t / self.step, 0.0), 1.0)
        h = vh[i] + (vh[i + 1] - vh[i]) * f
        return s, d, (h + math.pi) % (2.0 * math.pi) - math.pi

    def _index(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = np.clip((np.asarray(s) / self.step).astype(np.int64), 0, len(self.s) - 2)
        return i, np.asarray(s) - self.s[i]

    def position(self, s, d=0.0) -> np.ndarray:
        """(x, y) [..., 2] at arc length s [m] and lateral offset d [m] (left positive).

        Beyond either end the polyline is extended along its end segments.
        """
        return self.position_heading(s, d)[0]

    def position_heading(self, s, d=0.0) -> tuple[np.ndarray, np.ndarray]:
        """`position(s, d)` and `heading(s)`, the heading interpolated once for both."""
        s = np.asarray(s, dtype=np.float64)
        i, ds = self._index(s)
        heading = self.heading(s)
        d = np.asarray(d, dtype=np.float64)
        base = self.xy[i] + self.tangent[i] * ds[..., None]  # on the centreline
        out = np.empty((*np.broadcast_shapes(s.shape, d.shape), 2))
        out[..., 0] = base[..., 0] + -np.sin(heading) * d  # along the left normal (-sin, cos)
        out[..., 1] = base[..., 1] + np.cos(heading) * d
        return out, heading

    def heading(self, s) -> np.ndarray:
        """Tangent heading [rad] at arc length s (interpolated between vertices)."""
        return wrap_angle(np.interp(s, self.s, self.heading_v))

    def curvature(self, s) -> np.ndarray:
        """Signed curvature [1/m] at arc length s."""
        return np.interp(s, self.s, self.curvature_v)

    def project(self, xy: np.ndarray, s_window: tuple[float, float] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Frenet coordinates (s, d) of points [P, 2]; returns two arrays [P].

        The nearest segment wins; on the first and last segment the projection is not clipped,
        so points before the start get s < 0 and points past the end s > length.
        `s_window` = (s_lo, s_hi) restricts the search to that stretch (faster when the caller
        knows roughly where the points are).
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        n_seg = len(self.seg_len)
        j0, j1 = 0, n_seg
        if s_window is not None:
            j0 = int(np.clip(s_window[0] / self.step, 0, n_seg - 1))
            j1 = int(np.clip(np.ceil(s_window[1] / self.step) + 1, j0 + 1, n_seg))
        a = self._seg_start[j0:j1]
        tan = self.tangent[j0:j1]
        rx = xy[:, 0:1] - a[None, :, 0]  # [P, S]
        ry = xy[:, 1:2] - a[None, :, 1]  # [P, S]
        t = rx * tan[None, :, 0] + ry * tan[None, :, 1]  # [P, S] along-segment coordinate
        tc = np.clip(t, self._t_lo[j0:j1], self._t_hi[j0:j1])
        fx = rx - tc * tan[None, :, 0]
        fy = ry - tc * tan[None, :, 1]
        j = np.argmin(fx * fx + fy * fy, axis=1)  # [P]
        rows = np.arange(len(xy))
        s = self.s[j0 + j] + tc[rows, j]
        d = tan[j, 0] * ry[rows, j] - tan[j, 1] * rx[rows, j]
        return s, d

    def linestring(self) -> LineString:
        return LineString(self.xy)


@dataclass(frozen=True)
class Lane:
    """One lane: its centreline and attributes."""

    lane_id: str
    path: Polyline
    width_m: float
    speed_limit_mps: float
    successors: tuple[str, ...]

    def polygon(self) -> Polygon:
        return self.path.linestring().buffer(0.5 * self.width_m, cap_style='flat')


class RoadMap:
    """All lanes, the ego route and the drivable area of a scenario."""

    def __init__(self, lanes: Sequence[Lane], ego_route: Sequence[str],
                 extra_drivable: Sequence[np.ndarray] = ()):
        self.lanes = {lane.lane_id: lane for lane in lanes}
        self.ego_route = tuple(ego_route)
        self.route_path = self.route(ego_route)
        parts = [lane.polygon() for lane in lanes] + [Polygon(p) for p in extra_drivable]
        self.drivable = shapely.union_all(parts).buffer(0.05)
        shapely.prepare(self.drivable)

    def route(self, lane_ids: Sequence[str]) -> Polyline:
        """One polyline through consecutive lanes (each must list the next as a successor)."""
        pts = []
        for k, lane_id in enumerate(lane_ids):
            lane = self.lanes[lane_id]
            if k + 1 < len(lane_ids) and lane_ids[k + 1] not in lane.successors:
                raise ValueError(f'lane {lane_id!r} has no successor {lane_ids[k + 1]!r}')
            pts.append(lane.path.xy if not pts else lane.path.xy[1:])
        return Polyline(np.concatenate(pts), spacing_m=self.lanes[lane_ids[0]].path.step)

    def on_road(self, points: np.ndarray) -> np.ndarray:
        """Which points [P, 2] lie on the drivable area."""
        return shapely.contains_xy(self.drivable, points[:, 0], points[:, 1])


def build_road(scenario: Scenario) -> RoadMap:
    """The scenario's lanes (corners filleted), ego route and drivable area."""
    lanes = [Lane(spec.lane_id, Polyline(fillet(np.array(spec.centerline), spec.fillet_m)),
                  spec.width_m, spec.speed_limit_mps, spec.successors)
             for spec in scenario.lanes]
    return RoadMap(lanes, scenario.ego.route,
                   extra_drivable=[np.array(j) for j in scenario.junctions])
