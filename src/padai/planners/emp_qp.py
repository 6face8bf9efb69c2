"""Small quadratic programmes for the EM planner, in numpy: no solver dependency.

`box_qp` solves the banded, box-bounded least squares of the path fit; `dense_qp` the speed
QP (a dozen variables, a few hundred linear inequalities).
"""

from __future__ import annotations

import numpy as np


def _band_of(hess: np.ndarray, bandwidth: int) -> np.ndarray:
    """Upper band storage [bandwidth + 1, n] of a symmetric banded matrix."""
    n = len(hess)
    ab = np.zeros((bandwidth + 1, n))
    for k in range(bandwidth + 1):
        ab[bandwidth - k, k:] = np.diagonal(hess, k)
    return ab


def _solve_held(hess, band, g, x, held):
    """x with the held entries kept and the others minimising 0.5 x'Hx - g'x.

    The free entries' system is the principal submatrix of H, banded again; its band is
    gathered from H's band (entries more than `bandwidth` apart in H are zero)."""
    out = x.copy()
    free = np.flatnonzero(~held)
    if not len(free):
        return out
    u = len(band) - 1
    rhs = (g - hess @ np.where(held, x, 0.0))[free]
    ab = np.zeros((u + 1, len(free)))
    for k in range(u + 1):
        gap = free[k:] - free[:len(free) - k]
        ab[u - k, k:] = np.where(gap <= u, band[u - np.minimum(gap, u), free[k:]], 0.0)
    from scipy.linalg import solveh_banded  # here: scipy's import costs every node ~0.6 s

    out[free] = solveh_banded(ab, rhs, check_finite=False)
    return out


def box_qp(hess: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           bandwidth: int, max_iter: int = 200) -> np.ndarray:
    """argmin 0.5 x'Hx - g'x subject to lo <= x <= hi, for a banded positive definite H.

    First every violated bound is held and the rest solved again, until nothing is violated
    (a few rounds, usually holding a few bounds too many); from that feasible point a primal
    active set (Nocedal and Wright, algorithm 16.3) releases the held bound whose multiplier
    has the wrong sign, or steps as far as feasibility allows and holds the bound that
    blocks. The free part is banded again, so each solve is O(n). Returns the last
    (feasible) iterate if max_iter runs out.
    """
    band = _band_of(hess, bandwidth)
    from scipy.linalg import solveh_banded

    x = solveh_banded(band, g, check_finite=False)
    at_lo, at_hi = np.zeros(len(x), bool), np.zeros(len(x), bool)
    for _ in range(max_iter):  # hold every violated bound at once until none is violated
        new_lo, new_hi = (x < lo) & ~at_lo, (x > hi) & ~at_hi
        if not (new_lo.any() or new_hi.any()):
            break
        at_lo |= new_lo
        at_hi |= new_hi
        x = _solve_held(hess, band, g, np.where(at_lo, lo, np.where(at_hi, hi, x)),
                        at_lo | at_hi)
    x = np.clip(x, lo, hi)
    for _ in range(max_iter):
        held = at_lo | at_hi
        step = _solve_held(hess, band, g, x, held) - x
        if np.abs(step).max() < 1e-12:
            grad = hess @ x - g  # at the optimum >= 0 on held lower bounds, <= 0 on upper
            wrong = np.where(at_lo, -grad, 0.0) + np.where(at_hi, grad, 0.0)
            i = int(np.argmax(wrong))
            if wrong[i] <= 1e-9:
                break
            at_lo[i] = at_hi[i] = False
            continue
        with np.errstate(divide='ignore', invalid='ignore'):
            room = np.where(step < 0.0, (lo - x) / step,
                            np.where(step > 0.0, (hi - x) / step, np.inf))
        room[held] = np.inf
        i = int(np.argmin(room))
        alpha = min(1.0, float(room[i]))
        x = np.clip(x + alpha * step, lo, hi)
        if alpha < 1.0:
            at_lo[i], at_hi[i] = step[i] < 0.0, step[i] > 0.0
    return x


def dense_qp(hess: np.ndarray, grad: np.ndarray, a_mat: np.ndarray, b_vec: np.ndarray,
             tol: float = 1e-9, max_iter: int = 200) -> np.ndarray | None:
    """argmin 0.5 x'Hx + g'x subject to A x >= b, or None when the constraints are
    infeasible (or it does not settle within max_iter steps). H [n, n] positive definite.

    Goldfarb and Idnani's dual active-set method (1983): start at the unconstrained optimum,
    add the most violated constraint, step in the primal and the dual until it holds, dropping
    active constraints whose multipliers would turn negative. For the few variables used here
    the factorisations are simply recomputed at every step.
    """
    j_mat = np.linalg.inv(np.linalg.cholesky(hess)).T  # H^-1 = J J'
    x = -(j_mat @ (j_mat.T @ grad))
    active: list[int] = []
    u = np.zeros(0)
    for _ in range(max_iter):
        slack = a_mat @ x - b_vec
        p = int(np.argmin(slack))
        if slack[p] >= -tol:
            return x
        n_plus = a_mat[p]
        u_plus = np.append(u, 0.0)
        for _ in range(max_iter):
            q = len(active)
            d = j_mat.T @ n_plus
            if q:
                qm, rm = np.linalg.qr(j_mat.T @ a_mat[active].T, mode='complete')
                d = qm.T @ d
                z = j_mat @ (qm[:, q:] @ d[q:])
                r = np.linalg.solve(rm[:q, :q], d[:q])
            else:
                z, r = j_mat @ d, np.zeros(0)
            pos = r > tol
            ratios = np.where(pos, u_plus[:q] / np.where(pos, r, 1.0), np.inf)
            k = int(np.argmin(ratios)) if q else -1
            t1 = float(ratios[k]) if q else np.inf
            zn = float(z @ n_plus)
            t2 = -float(n_plus @ x - b_vec[p]) / zn if zn > tol * max(1.0, n_plus @ n_plus) \
                else np.inf
            t = min(t1, t2)
            if not np.isfinite(t):
                return None  # the constraints contradict each other
            if np.isfinite(t2):
                x = x + t * z
            u_plus[:q] -= t * r
            u_plus[q] += t
            if t == t2:
                active.append(p)
                u = u_plus
                break
            del active[k]
            u_plus = np.delete(u_plus, k)
        else:
            return None
    return None
