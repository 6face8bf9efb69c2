"""Planar geometry on numpy arrays: oriented boxes, convex polygons, separating-axis tests.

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
