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
        nxt = np.concatenate([polygons[:, 1:], polygons[:, :1]], axis=1)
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
    # In coordinate columns (x and y as [M] arrays), with one arctan2 for every boundary
    # point: the simulator calls this at every step, and numpy's per-call cost dominates.
    origin = np.asarray(origin, dtype=np.float64)
    start = edges[:, 0, :]
    a = start - origin  # [M, 2] edge starts relative to the sensor
    e = edges[:, 1, :] - start  # [M, 2] edge vectors
    ax, ay, ex, ey = a[:, 0], a[:, 1], e[:, 0], e[:, 1]
    # Only edges that face the sensor can be the first thing a ray meets (the back of a closed
    # polygon is always behind its front), and only those that come within range.
    num_t = ax * ey - ay * ex  # [M] a x e, negative for front faces
    ee = ex * ex + ey * ey
    ae = ax * ex + ay * ey
    t = np.clip(-ae / np.maximum(ee, 1e-12), 0.0, 1.0)
    cx, cy = ax + t * ex, ay + t * ey  # the point of each edge closest to the sensor
    r2 = range_m * range_m
    keep = np.flatnonzero((num_t < 0.0) & (cx * cx + cy * cy < r2))
    arc = _arc_angles(float(range_m), float(arc_tolerance_m))
    if not len(keep):
        dx, dy = np.cos(arc), np.sin(arc)
        return np.stack([origin[0] + dx * range_m, origin[1] + dy * range_m], axis=1)
    ax, ay, ex, ey = ax[keep], ay[keep], ex[keep], ey[keep]
    num_t, ee, ae = num_t[keep], ee[keep], ae[keep]

    # Boundary points whose directions get a ray (and one just either side): the vertices...
    px, py = [ax, ax + ex], [ay, ay + ey]
    # ...where edges cross the range circle: |a + u e| = r, u in [0, 1]...
    qb = 2.0 * ae
    qc = (ax * ax + ay * ay) - r2
    disc = qb * qb - 4.0 * ee * qc
    ok = disc >= 0.0
    root = np.sqrt(np.where(ok, disc, 0.0))
    for sign in (-1.0, 1.0):
        u = (-qb + sign * root) / (2.0 * ee)
        hit = ok & (u >= 0.0) & (u <= 1.0)
        if hit.any():
            px.append(ax[hit] + u[hit] * ex[hit])
            py.append(ay[hit] + u[hit] * ey[hit])
    # ...and where two edges cross (overlapping occluders): the nearest edge changes there too.
    if may_overlap and len(keep) > 1:
        cross_e = ex[:, None] * ey[None, :] - ey[:, None] * ex[None, :]  # [M, M]
        dax = ax[None, :] - ax[:, None]  # [M, M]: a_j - a_i
        day = ay[None, :] - ay[:, None]
        with np.errstate(divide='ignore', invalid='ignore'):
            u = (dax * ey[None, :] - day * ex[None, :]) / cross_e
            w = (dax * ey[:, None] - day * ex[:, None]) / cross_e
        # Strictly inside both edges: edges of one polygon meet only at shared vertices.
        inner = 1e-9
        hit = ((np.abs(cross_e) > 1e-12) & (u > inner) & (u < 1.0 - inner)
               & (w > inner) & (w < 1.0 - inner))
        if hit.any():
            i, _ = np.nonzero(hit)
            px.append(ax[i] + u[hit] * ex[i])
            py.append(ay[i] + u[hit] * ey[i])
    ang = np.arctan2(np.concatenate(py), np.concatenate(px))
    theta = np.concatenate([arc, ang - _EPS_RAD, ang, ang + _EPS_RAD])
    theta.sort()
    dx, dy = np.cos(theta), np.sin(theta)  # [K] ray directions

    # Ray o + t d meets segment a + u e where t = (a x e) / (d x e), u = (a x d) / (d x e).
    # Front faces have a x e < 0, so a hit ahead (t > 0) needs d x e < 0, and then
    # 0 <= u <= 1 reads denom <= a x d <= 0: no division needed to decide.
    denom = dx[:, None] * ey - dy[:, None] * ex  # [K, M]
    num_u = ax * dy[:, None] - ay * dx[:, None]  # [K, M]
    # A little slack on u so that a ray cast exactly at a vertex cannot slip between the
    # two edges that meet there through rounding.
    slack = 1e-9 * np.abs(denom)
    valid = (denom < 0.0) & (num_u <= slack) & (num_u >= denom - slack)
    t_hit = np.divide(num_t, denom, out=np.full(denom.shape, np.inf), where=valid)
    dist = np.minimum(range_m, t_hit.min(axis=1))
    return np.stack([origin[0] + dx * dist, origin[1] + dy * dist], axis=1)


def boxes_overlap(lo: np.ndarray, hi: np.ndarray, others: np.ndarray | None = None) -> bool:
    """Whether any two of the axis-aligned boxes [N, 2] (lower and upper corners) overlap, or,
    with `others` [B, 2, 2], any of them one of those (which are not tested against one
    another: the buildings, whose overlap `Perception` tests once)."""
    n = len(lo)
    touch = ((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :])).all(-1)
    if n > 1 and touch[~np.eye(n, dtype=bool)].any():
        return True
    if others is None or not len(others) or not n:
        return False
    olo, ohi = others[:, 0], others[:, 1]
    return bool(((lo[:, None, :] <= ohi[None]) & (olo[None] <= hi[:, None, :])).all(-1).any())


def observed_mask(region: np.ndarray, footprints: np.ndarray) -> np.ndarray:
    """Which footprints [N, 4, 2] intersect the visible region polygon [K, 2]; bool [N].

    (No range pre-filter: the region lies within the sensor's range, and one vectorised GEOS
    call over every footprint costs less than the numpy that would pick the candidates.)
    """
    if len(footprints) == 0:
        return np.zeros(0, dtype=bool)
    return shapely.intersects(shapely.Polygon(region), shapely.polygons(footprints))
