"""1-D double integrators along lanes: SOAP's players (Zhang & Fisac, RSS 2021).

Every agent of SOAP's game, the ego included, has a in [-a_dec, a_acc] and v in [0, v_max]. These
closed forms are what the shadows grow by (`padai.perception.shadows`) and what SOAP's safety
checks compare (`padai.planners.soap_checks`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Dynamics:
    """A 1-D double integrator."""

    v_max_mps: float
    """Top speed [m/s]."""
    a_acc_mps2: float
    """Largest acceleration [m/s^2]."""
    a_dec_mps2: float
    """Largest deceleration, a magnitude [m/s^2]."""


def reach_m(v_mps: float, t_s: float, dyn: Dynamics) -> float:
    """Furthest distance [m] covered in `t_s` from speed v: full a_acc up to v_max."""
    if t_s <= 0.0:
        return 0.0
    v = min(max(v_mps, 0.0), dyn.v_max_mps)
    t_acc = min(t_s, (dyn.v_max_mps - v) / dyn.a_acc_mps2)
    return v * t_acc + 0.5 * dyn.a_acc_mps2 * t_acc * t_acc + dyn.v_max_mps * (t_s - t_acc)


def brake_travel_m(v_mps: float, t_s: float, dyn: Dynamics) -> float:
    """Shortest distance [m] covered in `t_s` from speed v: full a_dec, then standing still."""
    if t_s <= 0.0:
        return 0.0
    v = max(v_mps, 0.0)
    t_b = min(t_s, v / dyn.a_dec_mps2)
    return v * t_b - 0.5 * dyn.a_dec_mps2 * t_b * t_b


def stop_distance_m(v_mps: float, dyn: Dynamics) -> float:
    """Distance [m] to a standstill at full a_dec."""
    return max(v_mps, 0.0) ** 2 / (2.0 * dyn.a_dec_mps2)


def cover_s(d_m: float, v_mps: float, a_mps2: float, v_cap_mps: float) -> float:
    """Time [s] to cover `d_m` at constant acceleration a (either sign), the speed held at
    `v_cap_mps` once reached (a > 0) or the motion ending at a standstill (a < 0, then inf
    when it stops short)."""
    if d_m <= 0.0:
        return 0.0
    v = max(v_mps, 0.0)
    if a_mps2 > 0.0 and v < v_cap_mps:
        d_acc = (v_cap_mps * v_cap_mps - v * v) / (2.0 * a_mps2)
        if d_m > d_acc:
            return (v_cap_mps - v) / a_mps2 + (d_m - d_acc) / v_cap_mps
    elif a_mps2 >= 0.0:
        return math.inf if v <= 0.0 else d_m / v
    disc = v * v + 2.0 * a_mps2 * d_m
    if disc < 0.0:
        return math.inf  # stops first
    return 2.0 * d_m / (v + math.sqrt(disc))  # the root of v t + a t^2 / 2 = d, exact as a -> 0


def speed_after_m(d_m: float, v_mps: float, a_mps2: float, v_cap_mps: float) -> float:
    """Speed [m/s] after covering `d_m` as in `cover_s` (0 where it stops short)."""
    v2 = max(v_mps, 0.0) ** 2 + 2.0 * a_mps2 * max(d_m, 0.0)
    return min(math.sqrt(max(v2, 0.0)), max(v_cap_mps, v_mps))
