"""EM planner, path step: a dynamic programme on an SL lattice, then a smoothing QP on d(s).

The lattice has stations every `station_step_m` ahead of the ego and lateral samples across
the scenario's usable offsets; neighbouring layers are joined by quintics in s with zero slope
and curvature at the nodes (the first edge starts from the ego's own d, d', d''). An edge costs
its offset from the lane centre, its d', d'', d''' and its clearance to the observed agents,
taken where their constant-velocity predictions are when the ego would reach each point under
a speed estimate (Apollo's path DP uses the previous speed profile the same way). The chosen
node sequence then fixes on which side each agent is passed; a bounded least-squares fit of
d(s) every `path_fit_step_m` inside that corridor gives the smooth path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from padai.planners.emp_qp import box_qp
from padai.planners.emp_tracks import arrival_time, Tracks

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline


@dataclass(frozen=True)
class SlPath:
    """A smooth lateral profile d(s) relative to the ego: s_rel from 0 [m], d [m]."""

    s_rel: np.ndarray  # [n]
    d: np.ndarray  # [n]
    spline: 'CubicSpline'  # d(s_rel); held constant beyond the last sample

    def at(self, s_rel: np.ndarray, derivative: int = 0) -> np.ndarray:
        """d (or its derivative in s) at s_rel [m]; beyond the end the last value is held."""
        inside = np.clip(s_rel, 0.0, self.s_rel[-1])
        out = self.spline(inside, derivative)
        return out if derivative == 0 else np.where(s_rel > self.s_rel[-1], 0.0, out)


def _quintic_rows(d0, p0, q0, d1, length_m: float) -> np.ndarray:
    """Coefficients [..., 6] of quintics in s from (d0, p0, q0) to (d1, 0, 0) over length_m."""
    d0, p0, q0, d1 = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                           for v in (d0, p0, q0, d1)))
    L = length_m
    m = np.array([[L ** 3, L ** 4, L ** 5], [3 * L ** 2, 4 * L ** 3, 5 * L ** 4],
                  [6 * L, 12 * L ** 2, 20 * L ** 3]])
    rhs = np.stack([d1 - (d0 + p0 * L + 0.5 * q0 * L ** 2), -(p0 + q0 * L), -q0], axis=-1)
    c345 = rhs @ np.linalg.inv(m).T  # [..., 3]
    return np.concatenate([np.stack([d0, p0, 0.5 * q0], axis=-1), c345], axis=-1)


def _evaluate(coeffs: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Value, d', d'', d''' [4, ..., U] of quintics coeffs [..., 6] at positions u [U] (m)."""
    powers = u[None, :] ** np.arange(6)[:, None]  # [6, U]
    out = []
    c = coeffs
    for k in range(4):
        out.append(c @ powers[:6 - k])
        c = c[..., 1:] * np.arange(1, 6 - k)
    return np.stack(out)


def _obstacle_cost(s_rel: np.ndarray, d: np.ndarray, tracks: Tracks, p) -> np.ndarray:
    """Cost [...] of the ego at (s_rel [P], d [..., P]) against every agent at arrival time."""
    cost = np.zeros(d.shape)
    if tracks.n_agents == 0:
        return cost
    k = tracks.time_index(arrival_time(s_rel, tracks, p.path_speed_accel_mps2))  # [P]
    ego_l, ego_w = tracks.ego_length_m, tracks.ego_width_m
    for i in range(tracks.n_agents):
        ds = np.abs(s_rel - tracks.s_rel[i, k]) - tracks.half_s[i, k] - 0.5 * ego_l  # [P]
        near = ds < p.path_long_buffer_m
        if not near.any():
            continue
        gap = np.abs(d - tracks.d[i, k]) - tracks.half_d[i, k] - 0.5 * ego_w  # [..., P]
        hit_cost = p.follow_cost if tracks.followable[i] else p.collision_cost
        c = np.where(gap < p.lateral_buffer_m, hit_cost,
                     p.w_obstacle * np.exp(-np.maximum(gap, 0.0) / p.obstacle_sigma_m))
        cost += np.where(near, c, 0.0)
    return cost


def _edge_costs(coeffs: np.ndarray, s_start: float, step: float, tracks: Tracks,
                max_ddl: float, p) -> np.ndarray:
    """Integrated cost [...] of the quintic edges coeffs [..., 6] starting at s_start [m];
    slopes beyond path_max_slope and d'' beyond max_ddl [1/m] cost infeasible_cost per unit."""
    n = max(2, int(round(step / p.path_sample_m)))
    u = (np.arange(n) + 0.5) * step / n  # midpoints of n equal pieces [U]
    val = _evaluate(coeffs, u)  # [4, ..., U]
    w = np.array([p.w_lateral, p.w_dl, p.w_ddl, p.w_dddl])
    smooth = np.tensordot(w, val ** 2, axes=(0, 0)).sum(axis=-1) * (step / n)
    excess = (np.maximum(np.abs(val[1]) - p.path_max_slope, 0.0)
              + np.maximum(np.abs(val[2]) - max_ddl, 0.0)).sum(axis=-1)
    return (smooth + p.infeasible_cost * excess
            + _obstacle_cost(s_start + u, val[0], tracks, p).sum(axis=-1))


def _corridor(s_rel: np.ndarray, guide: np.ndarray, lo: float, hi: float, tracks: Tracks,
              p) -> tuple[np.ndarray, np.ndarray]:
    """Lateral bounds [n] at s_rel: the usable range, narrowed on the side of each agent that
    the DP path `guide` passes it (agents it runs into are left to the speed step)."""
    low, high = np.full(len(s_rel), lo), np.full(len(s_rel), hi)
    if tracks.n_agents == 0:
        return low, high
    k = tracks.time_index(arrival_time(s_rel, tracks, p.path_speed_accel_mps2))
    for i in range(tracks.n_agents):
        ds = np.abs(s_rel - tracks.s_rel[i, k]) - tracks.half_s[i, k] - 0.5 * tracks.ego_length_m
        reach = tracks.half_d[i, k] + 0.5 * tracks.ego_width_m + p.lateral_buffer_m
        near = ds < p.path_long_buffer_m
        left = guide >= tracks.d[i, k] + reach  # passing it on its left
        right = guide <= tracks.d[i, k] - reach
        low = np.where(near & left, np.maximum(low, tracks.d[i, k] + reach), low)
        high = np.where(near & right, np.minimum(high, tracks.d[i, k] - reach), high)
    bad = low > high
    return np.where(bad, lo, low), np.where(bad, hi, high)


def plan_path(d0: float, p0: float, q0: float, v0: float, lateral_range: tuple[float, float],
              tracks: Tracks, max_ddl: float, p) -> SlPath:
    """The smooth path d(s_rel) from the ego's (d0 [m], d' [-], d'' [1/m]) at speed v0 [m/s].

    Its d'' stays within max_ddl [1/m] and its slope within path_max_slope where it can: a
    fit whose corridor would need more is replaced by the fit to the DP path alone (the
    speed step then keeps clear of what it passes too closely) and that, if still too sharp,
    by a quintic that winds the ego's lateral motion down over lookahead_min_m.
    """
    lo, hi = min(lateral_range[0], 0.0, d0), max(lateral_range[1], 0.0, d0)
    length = float(np.clip(v0 * p.lookahead_time_s, p.lookahead_min_m, p.lookahead_max_m))
    n_layers = max(2, int(np.ceil(length / p.station_step_m)))
    step = p.station_step_m
    length = n_layers * step  # whole stations, so that few fit systems are ever built
    n_lat = max(1, int(np.ceil((hi - lo) / p.lateral_step_m)) + 1)
    lat = np.unique(np.concatenate([np.linspace(lo, hi, n_lat), [0.0]]))  # [L]
    # Layer 1 from the ego's state; later layers join every node to every node.
    first = _quintic_rows(d0, p0, q0, lat, step)  # [L, 6]
    cost = _edge_costs(first, 0.0, step, tracks, max_ddl, p)  # [L]
    inner = _quintic_rows(lat[:, None], 0.0, 0.0, lat[None, :], step)  # [L, L, 6]
    parents = []
    for k in range(1, n_layers):
        total = cost[:, None] + _edge_costs(inner, k * step, step, tracks, max_ddl, p)
        best = np.argmin(total, axis=0)
        parents.append(best)
        cost = total[best, np.arange(len(lat))]
    node = [int(np.argmin(cost))]
    for best in reversed(parents):
        node.append(int(best[node[-1]]))
    node = node[::-1]  # lateral index per layer 1..n_layers
    # The DP path sampled every path_fit_step_m.
    h = p.path_fit_step_m
    s_rel = np.arange(0.0, length + 0.5 * h, h)
    layer = np.minimum((s_rel // step).astype(int), n_layers - 1)
    u = s_rel - layer * step
    edges = np.stack([first[node[0]]] + [inner[node[k - 1], node[k]]
                                         for k in range(1, n_layers)])
    guide = np.einsum('nc,nc->n', edges[layer], u[:, None] ** np.arange(6))
    # The usable range bounds the lattice; the smoothed path may swing a little beyond it.
    lo_fit, hi_fit = lo - p.path_range_margin_m, hi + p.path_range_margin_m
    z = _fit(guide, d0, p0, q0, *_corridor(s_rel, guide, lo_fit, hi_fit, tracks, p), p)
    if _too_sharp(z, h, max_ddl, p.path_max_slope):
        z = _fit(guide, d0, p0, q0, np.full(len(s_rel), lo_fit), np.full(len(s_rel), hi_fit),
                 p)
    if _too_sharp(z, h, max_ddl, p.path_max_slope):
        end = float(np.clip(d0 + 0.5 * p0 * p.lookahead_min_m, lo, hi))
        coeffs = _quintic_rows(d0, p0, q0, end, p.lookahead_min_m)
        ahead = np.minimum(s_rel, p.lookahead_min_m)[:, None] ** np.arange(6) @ coeffs
        z = np.concatenate([z[:2], np.where(s_rel < p.lookahead_min_m, ahead, end)])
    # Imported here: scipy.interpolate takes ~0.9 s to import, which every node that imports
    # the planner registry (planner, prediction, gate) paid at start-up for EMP alone.
    from scipy.interpolate import CubicSpline

    return SlPath(s_rel, z[2:], CubicSpline(np.concatenate([[-2.0 * h, -h], s_rel]), z))


def _too_sharp(z: np.ndarray, h: float, max_ddl: float, max_slope: float) -> bool:
    """Whether samples z (h metres apart) anywhere ahead bend by more than max_ddl [1/m] or
    slope by more than max_slope, beyond what the ego already does (its samples z[:3])."""
    slope = np.abs(np.diff(z[2:])) / h
    bend = np.abs(np.diff(z[1:], 2)) / (h * h)
    return bool(slope.max() > max(max_slope, slope[0] + 1e-6)
                or bend.max() > max(max_ddl, bend[0] + 1e-6))


def _smoothing_system(n: int, h: float, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual rows of the path fit over z = [d_-2, d_-1, d_0, ..., d_n-1] every h metres.

    The two samples behind the ego carry its slope and curvature, so the fit continues the
    ego's lateral motion instead of restarting it. Rows weight d, d - guide and the first three
    differences; returns the matrix [R, n+2], the guide-row weights [R] and the normal matrix
    [n-1, n-1] of the free samples d_1...
    """
    eye = np.eye(n + 2)
    w = np.sqrt(h)  # each row stands for h metres of path
    rows = [np.sqrt(p.w_lateral) * w * eye[3:], np.sqrt(p.w_guide) * w * eye[3:],
            np.sqrt(p.fit_w_dl) * w * np.diff(eye, 1, axis=0)[2:] / h,
            np.sqrt(p.fit_w_ddl) * w * np.diff(eye, 2, axis=0)[1:] / h ** 2,
            np.sqrt(p.fit_w_dddl) * w * np.diff(eye, 3, axis=0) / h ** 3]
    a = np.concatenate(rows)
    guide_w = np.zeros(len(a))
    guide_w[n - 1:2 * (n - 1)] = np.sqrt(p.w_guide) * w
    free = a[:, 3:]
    return a, guide_w, free.T @ free


_SYSTEMS: dict = {}


def _fit(guide, d0, p0, q0, low, high, p) -> np.ndarray:
    """Samples z [n+2] of the smoothed path (two behind the ego, then d_0 = d0, d_1, ...):
    least squares with the corridor low..high [n] as bounds on d_1... (box_qp)."""
    n, h = len(guide), p.path_fit_step_m
    key = (n, h, p)
    if key not in _SYSTEMS:
        _SYSTEMS[key] = _smoothing_system(n, h, p)
    a, guide_w, hess = _SYSTEMS[key]
    fixed = np.array([d0 - 2.0 * p0 * h + 2.0 * q0 * h * h, d0 - p0 * h + 0.5 * q0 * h * h, d0])
    b = -(a[:, :3] @ fixed)
    b[n - 1:2 * (n - 1)] += guide_w[n - 1:2 * (n - 1)] * guide[1:]
    x = box_qp(hess, a[:, 3:].T @ b, low[1:] - 1e-9, high[1:] + 1e-9, 3)
    return np.concatenate([fixed, x])
