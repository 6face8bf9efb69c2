"""Planar geometry on numpy arrays: oriented boxes, convex polygons, separating-axis tests,
rounded polylines.

Everything here is float64 and allocation-light, because the simulator calls it every 0.1 s
step for every vehicle.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


def box_corners(x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
                length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Corners of oriented boxes centred at (x, y), counter-clockwise.

    All arguments broadcast to shape [N] (scalars allowed). Returns [N, 4, 2] in metres.
    """
    x, y, yaw, length, width = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (x, y, yaw, length, width)))
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    # Corner signs in the body frame: front-right, front-left, rear-left, rear-right (CCW).
    sl = np.array([1.0, 1.0, -1.0, -1.0])
    sw = np.array([-1.0, 1.0, 1.0, -1.0])
    lx = hl[:, None] * sl[None, :]  # [N, 4]
    ly = hw[:, None] * sw[None, :]  # [N, 4]
    cx = x[:, None] + c[:, None] * lx - s[:, None] * ly
    cy = y[:, None] + s[:, None] * lx + c[:, None] * ly
    return np.stack([cx, cy], axis=-1)  # [N, 4, 2]


def box_corners_one(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    """Corners [4, 2] of one oriented box; same order as `box_corners`, without broadcasting
    overhead (the simulator calls it every step)."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    return np.array([[x + c * hl + s * hw, y + s * hl - c * hw],
                     [x + c * hl - s * hw, y + s * hl + c * hw],
                     [x - c * hl - s * hw, y - s * hl + c * hw],
                     [x - c * hl + s * hw, y - s * hl - c * hw]])


def polygon_axes(poly: np.ndarray) -> np.ndarray:
    """Edge normals of convex polygons [..., V, 2] -> [..., V, 2] (not normalised)."""
    edges = np.roll(poly, -1, axis=-2) - poly
    return np.stack([-edges[..., 1], edges[..., 0]], axis=-1)


def convex_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test between convex polygons.

    a: [V, 2] one polygon; b: [N, W, 2] candidates. Returns bool [N], True where they overlap
    (touching counts as overlap).
    """
    b = np.asarray(b, dtype=np.float64)
    if b.ndim == 2:
        b = b[None]
    n = b.shape[0]
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    # Bounding circles first: most pairs are far apart and need no axis tests.
    ca, cb = a.mean(axis=0), b.mean(axis=1)  # [2], [N, 2]
    ra = np.sqrt(((a - ca) ** 2).sum(-1).max())
    rb = np.sqrt(((b - cb[:, None]) ** 2).sum(-1).max(-1))  # [N]
    close = ((cb - ca) ** 2).sum(-1) <= (ra + rb) ** 2
    if not close.any():
        return out
    out[close] = _sat(a, b[close])
    return out


def pairwise_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test of convex polygons pair by pair: a [N, V, 2] against b [N, W, 2];
    bool [N], True where a[i] and b[i] overlap (touching counts, as in `convex_overlap`)."""
    axes = np.concatenate([polygon_axes(a), polygon_axes(b)], axis=1)  # [N, V+W, 2]
    pa = np.einsum('nvk,nak->nav', a, axes)  # [N, A, V]
    pb = np.einsum('nwk,nak->naw', b, axes)  # [N, A, W]
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))  # [N, A]
    return ~separated.any(axis=1)


def _sat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = b.shape[0]
    axes_a = np.broadcast_to(polygon_axes(a), (n,) + a.shape)  # [N, V, 2]
    axes = np.concatenate([axes_a, polygon_axes(b)], axis=1)  # [N, V+W, 2]
    pa = np.einsum('vk,nak->nav', a, axes)  # [N, A, V]
    pb = np.einsum('nwk,nak->naw', b, axes)  # [N, A, W]
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))  # [N, A]
    return ~separated.any(axis=1)


def points_in_convex(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Which points [P, 2] lie inside (or on) a counter-clockwise convex polygon [V, 2]."""
    edges = np.roll(poly, -1, axis=0) - poly  # [V, 2]
    rel = points[:, None, :] - poly[None, :, :]  # [P, V, 2]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]  # [P, V]
    return (cross >= -1e-12).all(axis=1)


def ccw(poly: np.ndarray) -> np.ndarray:
    """Return the polygon [V, 2] in counter-clockwise order."""
    x, y = poly[:, 0], poly[:, 1]
    area2 = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
    return poly if area2 >= 0 else poly[::-1].copy()


def convexity_problem(poly: np.ndarray) -> str | None:
    """Why a polygon [V, 2] [m], its vertices in order (either way round), is no convex
    polygon of non-zero area, or None when it is one. Vertices on a straight edge are allowed;
    a vertex repeated, an edge that doubles back, a turn against the others (a non-convex or
    self-intersecting polygon) and a boundary that winds round more than once are not."""
    poly = np.asarray(poly, dtype=np.float64)
    n = len(poly)
    edges = np.roll(poly, -1, axis=0) - poly  # [V, 2] edge i from vertex i to i + 1
    lengths = np.hypot(edges[:, 0], edges[:, 1])  # [V]
    repeated = np.flatnonzero(lengths <= 1e-9 * lengths.max())
    if repeated.size:
        return f'vertex {(repeated[0] + 1) % n} repeats vertex {repeated[0]}'
    after = np.roll(edges, -1, axis=0)  # [V, 2] the edge after each edge
    cross = edges[:, 0] * after[:, 1] - edges[:, 1] * after[:, 0]  # [V] turn at vertex i + 1
    dot = (edges * after).sum(axis=1)  # [V]
    straight = np.abs(cross) <= 1e-9 * lengths * np.roll(lengths, -1)  # [V] within rounding
    if straight.all():
        return 'all its vertices lie on one line (no area)'
    back = np.flatnonzero(straight & (dot < 0.0))
    if back.size:
        return f'its edges double back at vertex {(back[0] + 1) % n}'
    way = np.sign(cross[~straight][0])
    against = np.flatnonzero(~straight & (np.sign(cross) != way))
    if against.size:
        return (f'it turns the other way at vertex {(against[0] + 1) % n} (not convex, or its '
                'edges cross)')
    turns = np.abs(np.arctan2(cross, dot)).sum() / (2.0 * np.pi)  # 1 for a simple polygon
    if turns > 1.5:
        return f'its edges cross (the boundary winds round {round(turns)} times)'
    return None


def fillet(points: np.ndarray, radius_m: float, arc_step_m: float = 0.5) -> np.ndarray:
    """Round every interior corner of a polyline [N, 2] with a circular arc of `radius_m`.

    The arc is tangent to both segments; a radius too big for the segments is shrunk so that
    the tangent points stay on them.
    """
    if radius_m <= 0.0 or len(points) < 3:
        return points
    out = [points[0]]
    for i in range(1, len(points) - 1):
        p_prev, p, p_next = points[i - 1], points[i], points[i + 1]
        u_in = (p - p_prev) / np.linalg.norm(p - p_prev)
        u_out = (p_next - p) / np.linalg.norm(p_next - p)
        turn = np.arctan2(u_in[0] * u_out[1] - u_in[1] * u_out[0], np.dot(u_in, u_out))
        if abs(turn) < 1e-6:
            out.append(p)
            continue
        half = abs(turn) / 2.0
        max_tangent = 0.5 * min(np.linalg.norm(p - p_prev), np.linalg.norm(p_next - p))
        r = min(radius_m, max_tangent / np.tan(half))
        tangent = r * np.tan(half)
        start = p - u_in * tangent
        normal = np.array([-u_in[1], u_in[0]]) * np.sign(turn)  # towards the arc centre
        centre = start + normal * r
        n_steps = max(2, int(np.ceil(r * abs(turn) / arc_step_m)))
        a0 = np.arctan2(start[1] - centre[1], start[0] - centre[0])
        angles = a0 + np.linspace(0.0, turn, n_steps + 1)
        out.extend(centre + r * np.stack([np.cos(angles), np.sin(angles)], axis=1))
    out.append(points[-1])
    return np.asarray(out)
