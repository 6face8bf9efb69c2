"""EM planner, speed step: ST obstacles on the chosen path, a DP on the ST grid, then a QP.

Each observed agent's prediction is projected onto the path as the set of stations s the ego
must not occupy at time t (its footprint, grown by the ego's half length and a buffer, meets
the ego's lateral position there). A dynamic programme over an ST grid chooses, for every
blocked region, whether to pass below it (yield) or above it (overtake), trading speed
deviation from the reference, acceleration, jerk and proximity; the free gap around the DP
profile at every 0.1 s is then the corridor of a quadratic programme over the accelerations
(Goldfarb-Idnani dual active set, `emp_qp.dense_qp`).
If the QP fails the documented fallback brakes along the path (see `braking_profile`).
"""

from __future__ import annotations

import numpy as np

from padai.planners.emp_path import SlPath
from padai.planners.emp_qp import dense_qp
from padai.planners.emp_tracks import Tracks

_BLOCKED_COST = 1e7  # finite, so that the DP still returns its least bad profile
_FAR = 1 << 30


def st_mask(path: SlPath, tracks: Tracks, s_grid: np.ndarray, n_t: int, p) -> np.ndarray:
    """Blocked ST cells [n_t, S] at times dt * (0..n_t-1) and stations s_grid [S] (relative)."""
    blocked = np.zeros((n_t, len(s_grid)), bool)
    d_path = path.at(s_grid)  # [S]
    for i in range(tracks.n_agents):
        if tracks.behind[i]:
            continue
        sl = slice(0, n_t)
        reach_s = tracks.half_s[i, sl, None] + 0.5 * tracks.ego_length_m + p.st_long_buffer_m
        reach_d = tracks.half_d[i, sl, None] + 0.5 * tracks.ego_width_m + p.st_lateral_buffer_m
        blocked |= ((np.abs(s_grid[None] - tracks.s_rel[i, sl, None]) < reach_s)
                    & (np.abs(d_path[None] - tracks.d[i, sl, None]) < reach_d))
    return blocked


def _gaps(row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest blocked cell at or above / at or below every cell of a row [S]."""
    idx = np.arange(len(row))
    above = np.minimum.accumulate(np.where(row, idx, _FAR)[::-1])[::-1]
    below = np.maximum.accumulate(np.where(row, idx, -_FAR))
    return above, below


def speed_dp(mask: np.ndarray, ds: float, v0: float, a0: float, v_ref: np.ndarray,
             limits, p) -> tuple[np.ndarray, np.ndarray]:
    """Coarse profile: stations s [K+1] (relative, [m]) at times dt_dp * (0..K) [s]."""
    n_s = mask.shape[1]
    r = int(round(p.st_dt_s / p.dt_s))  # fine steps per DP layer
    n_layers = (mask.shape[0] - 1) // r
    dt = p.st_dt_s
    v_max = max(float(v_ref.max()), v0) + 1.0
    n_m = int(np.ceil(v_max * dt / ds)) + 1
    j = np.arange(n_s)[:, None]  # [S, 1] node
    m = np.arange(n_m)[None, :]  # [1, M] advance in cells
    i = j - m  # [S, M] predecessor
    valid = i >= 0
    ic = np.maximum(i, 0)
    v_e = m * ds / dt  # [1, M] mean speed over the edge
    quantum = ds / dt ** 2
    a_lo, a_hi = -limits.brake_max_mps2 - quantum, limits.accel_max_mps2 + quantum
    cost = np.full(n_s, np.inf)
    cost[0] = 0.0
    vel, acc = np.full(n_s, v0), np.full(n_s, a0)
    parents = []
    for k in range(1, n_layers + 1):
        if k == 1:
            a_e = np.broadcast_to(2.0 * (v_e - v0) / dt, i.shape)
        else:
            a_e = (v_e - vel[ic]) / dt
        jerk = (a_e - acc[ic]) / dt
        c = cost[ic] + dt * (p.w_speed * (v_e - v_ref[:, None]) ** 2 + p.w_accel * a_e ** 2
                             + p.w_jerk * jerk ** 2)
        c = np.where(valid & (a_e >= a_lo) & (a_e <= a_hi), c, np.inf)
        hit = np.zeros(i.shape, bool)
        for q in range(1, r + 1):  # the edge at every fine step, its end node included
            cell = np.clip(np.rint(ic + m * (q / r)).astype(int), 0, n_s - 1)
            hit |= mask[(k - 1) * r + q][cell]
        above, below = _gaps(mask[k * r])
        gap_up = np.where(above < _FAR, (above - j[:, 0]) * ds, np.inf)[:, None]
        gap_down = np.where(below > -_FAR, (j[:, 0] - below) * ds, np.inf)[:, None]
        follow = p.follow_min_gap_m + p.follow_headway_s * v_e
        c = c + p.w_follow * np.maximum(follow - gap_up, 0.0) ** 2
        c = c + p.w_overtake * np.maximum(p.overtake_gap_m - gap_down, 0.0) ** 2
        c = c + np.where(hit, _BLOCKED_COST, 0.0)
        best = np.argmin(c, axis=1)
        rows = np.arange(n_s)
        parents.append(rows - best)
        cost = c[rows, best]
        vel = v_e[0, best]
        acc = a_e[rows, best]
    node = [int(np.argmin(cost))]
    for par in reversed(parents):
        node.append(int(par[node[-1]]))
    return np.arange(n_layers + 1) * dt, np.array(node[::-1]) * ds


_MATRICES: dict = {}


def _matrices(n: int, dt: float):
    """Bv [N+1, N], Bs [N+1, N] (speed and station from the accelerations) and D [N, N]."""
    if (n, dt) not in _MATRICES:
        k = np.arange(n + 1)[:, None]
        i = np.arange(n)[None, :]
        bv = np.where(i < k, dt, 0.0)
        bs = np.where(i < k, dt * dt * (k - i - 0.5), 0.0)
        dmat = np.eye(n) - np.eye(n, k=-1)
        _MATRICES[(n, dt)] = (bv, bs, dmat)
    return _MATRICES[(n, dt)]


def corridor(mask: np.ndarray, ds: float, t_dp: np.ndarray, s_dp: np.ndarray, n: int,
             dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference stations, lower and upper bounds [N+1] at dt: the free gap around the DP."""
    t = np.arange(n + 1) * dt
    s_ref = np.interp(t, t_dp, s_dp)
    lo, hi = np.full(n + 1, -np.inf), np.full(n + 1, np.inf)
    for k in range(1, n + 1):
        row = mask[k]
        if not row.any():
            continue
        j = int(np.clip(np.rint(s_ref[k] / ds), 0, len(row) - 1))
        if row[j]:
            continue  # the DP runs into it: nothing to keep clear of
        above, below = _gaps(row)
        if above[j] < _FAR:
            hi[k] = (above[j] - 1) * ds
        if below[j] > -_FAR:
            lo[k] = (below[j] + 1) * ds
    return s_ref, lo, hi


def _knot_matrix(n: int, dt: float, knot_dt: float) -> np.ndarray:
    """W [N, K]: accelerations at the N steps, linear between K knots knot_dt apart."""
    n_knots = int(np.ceil(n * dt / knot_dt - 1e-9)) + 1
    t = np.arange(n) * dt / knot_dt  # step start in knot units
    j = np.minimum(t.astype(int), n_knots - 2)
    f = t - j
    w = np.zeros((n, n_knots))
    w[np.arange(n), j] = 1.0 - f
    w[np.arange(n), j + 1] = f
    return w


def speed_qp(s_ref: np.ndarray, lo: np.ndarray, hi: np.ndarray, v0: float, a0: float,
             limits, p, comfort: bool = True) -> np.ndarray | None:
    """Accelerations [N] over steps of dt_s, or None when the QP finds no feasible profile.

    The acceleration is piecewise linear between knots qp_knot_s apart (so the jerk is
    piecewise constant); the cost tracks the DP's speeds and stations and weighs
    acceleration and jerk (the step from the ego's acceleration a0 included); constraints:
    acceleration limits (speeding up at most accel_comfort_mps2 when `comfort`), v >= 0 and
    the corridor lo..hi [N+1] on the stations.
    """
    n, dt = len(s_ref) - 1, p.dt_s
    key = (n, dt, p.qp_knot_s)
    if key not in _MATRICES:
        bv, bs, dmat = _matrices(n, dt)
        w = _knot_matrix(n, dt, p.qp_knot_s)
        _MATRICES[key] = (bv @ w, bs @ w, dmat @ w, w)
    bv, bs, dj, w = _MATRICES[key]
    t = np.arange(n + 1) * dt
    v_ref = np.gradient(s_ref, dt)
    v_ref[0] = v0
    jerk0 = np.zeros(n)
    jerk0[0] = a0
    # Quadratic cost 0.5 x'Hx + g'x in the knot accelerations x, per step of dt.
    hess = 2.0 * dt * (p.w_speed * bv.T @ bv + p.w_track * bs.T @ bs
                       + p.w_accel * w.T @ w + p.w_jerk / dt ** 2 * dj.T @ dj)
    grad = 2.0 * dt * (p.w_speed * bv.T @ (v0 - v_ref) + p.w_track * bs.T @ (v0 * t - s_ref)
                       - p.w_jerk / dt ** 2 * dj.T @ jerk0)
    a_lo = -limits.brake_max_mps2 * p.limit_margin
    a_hi = limits.accel_max_mps2 * p.limit_margin
    if comfort:
        a_hi = min(a_hi, p.accel_comfort_mps2)
    up, down = np.isfinite(hi), np.isfinite(lo)
    g_mat = np.concatenate([bv[1:], -bs[up], bs[down]])  # G x >= h
    h_vec = np.concatenate([np.full(n, -v0), v0 * t[up] - hi[up], lo[down] - v0 * t[down]])
    x = np.linalg.solve(hess, -grad)
    if (x >= a_lo).all() and (x <= a_hi).all() and (g_mat @ x >= h_vec - 1e-6).all():
        return w @ x
    n_k = len(x)
    a_mat = np.concatenate([np.eye(n_k), -np.eye(n_k), g_mat])
    b_vec = np.concatenate([np.full(n_k, a_lo), np.full(n_k, -a_hi), h_vec])
    x = dense_qp(hess, grad, a_mat, b_vec)
    return None if x is None else w @ x


def braking_profile(v0: float, hi: np.ndarray, n: int, limits, p) -> np.ndarray:
    """Fallback accelerations [N]: brake at the comfortable rate, harder (up to the limit)
    when the nearest upper bound of the corridor `hi` [N+1] (relative stations) is closer than
    the comfortable stopping distance."""
    decel = p.brake_comfort_mps2
    finite = hi[np.isfinite(hi)]
    if len(finite):
        room = max(float(finite.min()), 0.1)
        decel = min(max(decel, v0 ** 2 / (2.0 * room)), limits.brake_max_mps2 * p.limit_margin)
    return np.full(n, -decel)


def integrate(acc: np.ndarray, v0: float, dt: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stations, speeds, accelerations [N+1] from accelerations [N], never reversing: a step
    that would pass through zero speed stops at zero (constant acceleration within a step)."""
    n = len(acc)
    s, v, a = np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)
    v[0] = v0
    for k in range(n):
        ak = max(float(acc[k]), -v[k] / dt)
        a[k] = ak
        v[k + 1] = v[k] + ak * dt
        s[k + 1] = s[k] + (v[k] + 0.5 * ak * dt) * dt
    a[n] = a[n - 1]
    return s, v, a
