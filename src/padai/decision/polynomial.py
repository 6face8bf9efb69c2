"""Closed-form boundary-value polynomials (Werling et al. 2010) for smooth motion in time."""

from __future__ import annotations

import functools

from collections.abc import Sequence

import numpy as np


def quintic(x0: float, v0: float, a0: float, x1: float, v1: float, a1: float,
            duration_s: float) -> np.ndarray:
    """Coefficients c[0..5] of x(t) = sum c_i t^i meeting position, velocity and acceleration
    at t = 0 and t = duration_s."""
    T = duration_s
    c0, c1, c2 = x0, v0, 0.5 * a0
    m = _quintic_matrix(T)
    rhs = np.array([x1 - (c0 + c1 * T + c2 * T ** 2), v1 - (c1 + 2 * c2 * T), a1 - 2 * c2])
    c3, c4, c5 = np.linalg.solve(m, rhs)
    return np.array([c0, c1, c2, c3, c4, c5])


@functools.lru_cache(maxsize=8)
def _quintic_matrix(T: float) -> np.ndarray:
    """`quintic`'s system matrix for a duration T (read-only; the same for every primitive)."""
    m = np.array([[T ** 3, T ** 4, T ** 5],
                  [3 * T ** 2, 4 * T ** 3, 5 * T ** 4],
                  [6 * T, 12 * T ** 2, 20 * T ** 3]])
    m.setflags(write=False)
    return m


def derivative_coeffs(coeffs: np.ndarray, derivative: int) -> np.ndarray:
    """The coefficients, lowest power first, of the polynomial's `derivative`-th derivative."""
    c = np.asarray(coeffs, dtype=np.float64)
    for _ in range(derivative):
        c = c[1:] * np.arange(1, len(c))
    return c


def evaluate(coeffs: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Value (or the given derivative) of the polynomial at times t.

    Horner's scheme on the derivative's coefficients, in numpy.polynomial's order of operations
    (so the values are those of `np.polynomial.Polynomial(coeffs).deriv(derivative)(t)`, bit for
    bit, a test checks it) without building its objects: this runs for every primitive.
    """
    c = derivative_coeffs(coeffs, derivative)
    t = np.asarray(t, dtype=np.float64)
    if len(c) == 0:
        return np.zeros_like(t)
    out = c[-1] + t * 0
    for ci in c[-2::-1]:
        out = ci + out * t
    return out


def evaluate_rows(coeffs: Sequence[np.ndarray], derivatives: Sequence[int],
                  t: np.ndarray) -> np.ndarray:
    """`evaluate(coeffs[r], t, derivatives[r])` for every r at once [R, N]: one Horner pass over
    all rows, the shorter ones padded with leading zero coefficients, which keeps each row's
    numbers those of `evaluate` (up to the sign of a zero; a test checks it). A primitive
    evaluates four such polynomials on the same times."""
    rows = [derivative_coeffs(c, k) for c, k in zip(coeffs, derivatives)]
    t = np.asarray(t, dtype=np.float64)
    k = max(len(c) for c in rows)
    if k == 0:
        return np.zeros((len(rows), *t.shape))
    table = np.zeros((k, len(rows), 1))  # [K, R, 1], highest power first
    for r, c in enumerate(rows):
        table[k - len(c):, r, 0] = c[::-1]
    out = table[0] + t * 0
    for ci in table[1:]:
        out = ci + out * t
    return out
