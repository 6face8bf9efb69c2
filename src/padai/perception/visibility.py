"""Visibility: the region a sensor sees past buildings and vehicles, by angular ray casting.

Rays are cast only at the angles where the boundary can change: towards every occluder vertex
(and just either side of it), where occluder edges cross the range circle or each other
(overlapping occluders), and at a uniform
spacing fine enough that the range arc is approximated to `arc_tolerance_m`. Between two
consecutive such angles the nearest obstacle is one edge (or the range circle), so the polygon
through the hit points is the exact visible region up to that arc tolerance.
"""

from __future__ import annotations

import functools

import numpy as np
import shapely

_EPS_RAD = 1e-5


@functools.lru_cache(maxsize=32)
def _arc_angles(range_m: float, arc_tolerance_m: float) -> np.ndarray:
    """Uniform ray angles [rad] fine enough that chords stay within the tolerance of the arc."""
    # Sagitta of a chord spanning dtheta: r (1 - cos(dtheta / 2)) <= tol.
    dtheta = 2.0 * np.arccos(max(-1.0, 1.0 - arc_tolerance_m / range_m))
    n = max(16, int(np.ceil(2.0 * np.pi / dtheta)))
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    angles.setflags(write=False)
    return angles


def occluder_edges(polygons: list[np.ndarray] | np.ndarray) -> np.ndarray:
    """Edges [M, 2, 2] of closed polygons: a list of [V_i, 2] or an array [N, V, 2]."""
    if isinstance(polygons, np.ndarray):  # [N, V, 2]: all at once
        nxt = np.roll(polygons, -1, axis=1)
        return np.stack([polygons, nxt], axis=2).reshape(-1, 2, 2)
    if not polygons:
        return np.zeros((0, 2, 2))
    return np.concatenate([np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polygons])


def visible_region(origin: np.ndarray, range_m: float, edges: np.ndarray,
                   arc_tolerance_m: float = 0.05, may_overlap: bool = True) -> np.ndarray:
    """Visible region from `origin` [2] as a counter-clockwise star polygon [K, 2].

    edges: [M, 2, 2] occluding segments of counter-clockwise polygons (see `occluder_edges`).
    Occluders are opaque; the sensor sees up to `range_m`. `may_overlap=False` (the caller
    knows no two occluders overlap) skips the search for crossing edges.
    """
    origin = np.asarray(origin, dtype=np.float64)
    a = edges[:, 0, :] - origin  # [M, 2] edge starts relative to the sensor
    e = edges[:, 1, :] - edges[:, 0, :]  # [M, 2] edge vectors
    # Only edges that face the sensor can be the first thing a ray meets (the back of a closed
    # polygon is always behind its front), and only those that come within range.
    num_t = a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0]  # [M] a x e, negative for front faces
    t = np.clip(-np.einsum('mk,mk->m', a, e) / np.maximum(np.einsum('mk,mk->m', e, e), 1e-12),
                0.0, 1.0)
    closest = a + t[:, None] * e
    keep = (num_t < 0.0) & (np.einsum('mk,mk->m', closest, closest) < range_m * range_m)
    a, e, num_t = a[keep], e[keep], num_t[keep]

    angles = [_arc_angles(float(range_m), float(arc_tolerance_m))]
    if len(a):
        ends = np.concatenate([a, a + e])
        vert = np.arctan2(ends[:, 1], ends[:, 0])
        angles += [vert - _EPS_RAD, vert, vert + _EPS_RAD]
        # Where edges cross the range circle: |a + u e| = r, u in [0, 1].
        qa = np.einsum('mk,mk->m', e, e)
        qb = 2.0 * np.einsum('mk,mk->m', a, e)
        qc = np.einsum('mk,mk->m', a, a) - range_m * range_m
        disc = qb * qb - 4.0 * qa * qc
        ok = disc >= 0.0
        root = np.sqrt(np.where(ok, disc, 0.0))
        for sign in (-1.0, 1.0):
            u = (-qb + sign * root) / (2.0 * qa)
            hit = ok & (u >= 0.0) & (u <= 1.0)
            p = a[hit] + u[hit, None] * e[hit]
            ang = np.arctan2(p[:, 1], p[:, 0])
            angles += [ang - _EPS_RAD, ang, ang + _EPS_RAD]
        # Where two edges cross (overlapping occluders): the nearest edge changes there too.
        if may_overlap and len(a) > 1:
            cross_e = e[:, None, 0] * e[None, :, 1] - e[:, None, 1] * e[None, :, 0]  # [M, M]
            da = a[None, :, :] - a[:, None, :]  # [M, M, 2]: a_j - a_i
            with np.errstate(divide='ignore', invalid='ignore'):
                u = (da[..., 0] * e[None, :, 1] - da[..., 1] * e[None, :, 0]) / cross_e
                w = (da[..., 0] * e[:, None, 1] - da[..., 1] * e[:, None, 0]) / cross_e
            # Strictly inside both edges: edges of one polygon meet only at shared vertices.
            inner = 1e-9
            hit = ((np.abs(cross_e) > 1e-12) & (u > inner) & (u < 1.0 - inner)
                   & (w > inner) & (w < 1.0 - inner))
            if hit.any():
                i, _ = np.nonzero(hit)
                p = a[i] + u[hit][:, None] * e[i]
                ang = np.arctan2(p[:, 1], p[:, 0])
                angles += [ang - _EPS_RAD, ang, ang + _EPS_RAD]
    theta = np.sort(np.concatenate(angles))
    d = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # [K, 2] ray directions

    dist = np.full(len(theta), range_m)
    if len(a):
        # Ray o + t d meets segment a + u e where t = (a x e) / (d x e), u = (a x d) / (d x e).
        # Front faces have a x e < 0, so a hit ahead (t > 0) needs d x e < 0, and then
        # 0 <= u <= 1 reads denom <= a x d <= 0: no division needed to decide.
        denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # [K, M]
        num_u = a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]  # [K, M]
        # A little slack on u so that a ray cast exactly at a vertex cannot slip between the
        # two edges that meet there through rounding.
        slack = 1e-9 * np.abs(denom)
        valid = (denom < 0.0) & (num_u <= slack) & (num_u >= denom - slack)
        with np.errstate(divide='ignore', invalid='ignore'):
            t_hit = np.where(valid, num_t[None, :] / denom, np.inf)
        dist = np.minimum(dist, t_hit.min(axis=1))
    return origin + d * dist[:, None]


def boxes_overlap(lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether any two of the axis-aligned boxes [N, 2] (lower and upper corners) overlap."""
    n = len(lo)
    if n < 2:
        return False
    touch = ((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :])).all(-1)
    return bool(touch[~np.eye(n, dtype=bool)].any())


def observed_mask(region: np.ndarray, footprints: np.ndarray, origin: np.ndarray | None = None,
                  range_m: float = np.inf) -> np.ndarray:
    """Which footprints [N, 4, 2] intersect the visible region polygon [K, 2]; bool [N].

    With the sensor `origin` and `range_m`, footprints wholly out of range are rejected without
    the polygon test.
    """
    out = np.zeros(len(footprints), dtype=bool)
    if len(footprints) == 0:
        return out
    candidates = np.ones(len(footprints), dtype=bool)
    if origin is not None:
        centre = footprints.mean(axis=1)  # [N, 2]
        radius = np.sqrt(((footprints - centre[:, None]) ** 2).sum(-1).max(-1))
        candidates = ((centre - origin) ** 2).sum(-1) <= (range_m + radius) ** 2
    if candidates.any():
        poly = shapely.Polygon(region)
        out[candidates] = shapely.intersects(poly, shapely.polygons(footprints[candidates]))
    return out
