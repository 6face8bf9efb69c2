"""Closed-form boundary-value polynomials (Werling et al. 2010) for smooth motion in time."""

from __future__ import annotations

import numpy as np


def quintic(x0: float, v0: float, a0: float, x1: float, v1: float, a1: float,
            duration_s: float) -> np.ndarray:
    """Coefficients c[0..5] of x(t) = sum c_i t^i meeting position, velocity and acceleration
    at t = 0 and t = duration_s."""
    T = duration_s
    c0, c1, c2 = x0, v0, 0.5 * a0
    m = np.array([[T ** 3, T ** 4, T ** 5],
                  [3 * T ** 2, 4 * T ** 3, 5 * T ** 4],
                  [6 * T, 12 * T ** 2, 20 * T ** 3]])
    rhs = np.array([x1 - (c0 + c1 * T + c2 * T ** 2), v1 - (c1 + 2 * c2 * T), a1 - 2 * c2])
    c3, c4, c5 = np.linalg.solve(m, rhs)
    return np.array([c0, c1, c2, c3, c4, c5])


def evaluate(coeffs: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Value (or the given derivative) of the polynomial at times t."""
    p = np.polynomial.Polynomial(coeffs)
    return p.deriv(derivative)(t) if derivative else p(t)
