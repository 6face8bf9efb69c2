"""Semantic motion primitives (paper Sec. III.B): short, smooth trajectories with a meaning.

In the Frenet frame of the ego route, a quartic longitudinal polynomial runs from the current
(s, s', s'') to the target speed v_xe (with a_xe = 0, position free) and a quintic lateral one
from (d, d', d'') to (d_ye, 0, 0), both over the horizon T, in closed form (Werling et al.
2010). The primitive is sampled every 0.1 s, turned back into a Cartesian, time-stamped
trajectory (x, y, yaw, v, a, curvature) and checked for dynamic feasibility; what fails is
reported in `Primitive.infeasible`, never silently repaired.

The end-condition space (v_xe range, d_ye range) comes from the scenario; `EndConditions` maps
a normalised action in [-1, 1]^2 onto it, so the learned policy and any sampler share it.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from padai.decision.polynomial import evaluate_rows, quintic
from padai.decision.trajectory import Trajectory, turn_in_place
from padai.types import EgoState
from padai.world.geometry import wrap_angle
from padai.world.road import Polyline
from padai.world.scenario import Scenario, VehicleLimits


def quartic(x0: float, v0: float, a0: float, v1: float, a1: float,
            duration_s: float) -> np.ndarray:
    """Coefficients c[0..4] of x(t) meeting x, x', x'' at t = 0 and x', x'' at t = duration_s
    (the end position is free: velocity keeping)."""
    T = duration_s
    c0, c1, c2 = x0, v0, 0.5 * a0
    m = _quartic_matrix(T)
    rhs = np.array([v1 - (c1 + 2 * c2 * T), a1 - 2 * c2])
    c3, c4 = np.linalg.solve(m, rhs)
    return np.array([c0, c1, c2, c3, c4])


@functools.lru_cache(maxsize=8)
def _quartic_matrix(T: float) -> np.ndarray:
    """`quartic`'s system matrix for a duration T (read-only; the same for every primitive)."""
    m = np.array([[3 * T ** 2, 4 * T ** 3],
                  [6 * T, 12 * T ** 2]])
    m.setflags(write=False)
    return m


@dataclass(frozen=True)
class SmpConfig:
    """Primitive sampling and the feasibility limits that the scenario does not give."""

    horizon_s: float = 3.0  # primitive duration T [s]
    dt_s: float = 0.1  # sampling interval [s]
    lat_accel_max_mps2: float = 4.0  # lateral (centripetal) acceleration limit [m/s^2]
    curvature_min_speed_mps: float = 1.0  # curvature is not limited below this speed [m/s]


@dataclass(frozen=True)
class FrenetState:
    """Ego state in the route's Frenet frame; derivatives are with respect to time."""

    s_m: float
    s_dot_mps: float
    s_ddot_mps2: float
    d_m: float
    d_dot_mps: float
    d_ddot_mps2: float


def frenet_state(ego: EgoState, path: Polyline) -> FrenetState:
    """The ego's Frenet state on `path` from its Cartesian state (acceleration along yaw)."""
    heading = float(path.heading(ego.s_m))
    kappa = float(path.curvature(ego.s_m))
    rel = float(wrap_angle(ego.yaw_rad - heading))
    scale = max(1.0 - kappa * ego.d_m, 1e-3)
    return FrenetState(ego.s_m, ego.v_mps * np.cos(rel) / scale, ego.a_mps2 * np.cos(rel),
                       ego.d_m, ego.v_mps * np.sin(rel), ego.a_mps2 * np.sin(rel))


@dataclass(frozen=True)
class Primitive:
    """A sampled primitive; arrays [N] over t_s (absolute simulation time)."""

    v_target_mps: float
    d_target_m: float
    t_s: np.ndarray
    s_m: np.ndarray
    s_dot_mps: np.ndarray
    d_m: np.ndarray
    d_dot_mps: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    v_mps: np.ndarray
    a_mps2: np.ndarray
    curvature_1pm: np.ndarray
    infeasible: str | None  # why it is not dynamically feasible, or None

    def trajectory(self) -> Trajectory:
        return Trajectory(self.t_s, self.x_m, self.y_m, self.yaw_rad, self.v_mps, self.a_mps2)


@functools.lru_cache(maxsize=8)
def _gradient_weights(horizon_s: float, dt_s: float) -> tuple | None:
    """`np.gradient(f, tau)`'s weights on the primitive's sample times tau: the interior
    weights a, b, c [N-2] and the two end spacings of numpy's non-uniform formula, which it
    takes since those times are not exactly evenly spaced in floating point; None where they
    are (numpy's uniform formula then)."""
    tau = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)
    dx = np.diff(tau)
    if (dx == dx[0]).all():
        return None
    dx1, dx2 = dx[:-1], dx[1:]
    return (-dx2 / (dx1 * (dx1 + dx2)), (dx2 - dx1) / (dx1 * dx2), dx1 / (dx2 * (dx1 + dx2)),
            float(dx[0]), float(dx[-1]))


def _time_derivative(f: np.ndarray, horizon_s: float, dt_s: float) -> np.ndarray:
    """`np.gradient(f, tau)` on the primitive's sample times, the same numbers (the same
    operations in the same order) without its per-call overhead."""
    weights = _gradient_weights(horizon_s, dt_s)
    if weights is None:
        return np.gradient(f, np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s))
    a, b, c, dx0, dxn = weights
    out = np.empty_like(f)
    out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
    out[0] = (f[1] - f[0]) / dx0
    out[-1] = (f[-1] - f[-2]) / dxn
    return out


def _step_difference(f: np.ndarray) -> np.ndarray:
    """`np.gradient(f, axis=0)` (unit spacing), the same numbers without its overhead."""
    out = np.empty_like(f)
    out[1:-1] = (f[2:] - f[:-2]) / 2.0
    out[0] = (f[1] - f[0]) / 1.0
    out[-1] = (f[-1] - f[-2]) / 1.0
    return out


def generate(state: FrenetState, v_target_mps: float, d_target_m: float, path: Polyline,
             t0_s: float, limits: VehicleLimits, config: SmpConfig = SmpConfig()) -> Primitive:
    """The primitive from `state` at time t0_s to the end conditions (v_xe, d_ye)."""
    T = config.horizon_s
    tau = _sample_times(T, config.dt_s)  # [N]
    lon = quartic(state.s_m, state.s_dot_mps, state.s_ddot_mps2, v_target_mps, 0.0, T)
    lat = quintic(state.d_m, state.d_dot_mps, state.d_ddot_mps2, d_target_m, 0.0, 0.0, T)
    s, s_dot, d, d_dot = evaluate_rows((lon, lon, lat, lat), (0, 1, 0, 1), tau)
    xy, heading = path.position_heading(s, d)  # [N, 2], [N]
    kappa_ref = path.curvature(s)
    along = s_dot * (1.0 - kappa_ref * d)  # speed along the route tangent at offset d
    v = np.hypot(along, d_dot)
    # Yaw follows the direction of travel; at standstill it keeps the last defined value.
    yaw = wrap_angle(heading + np.arctan2(d_dot, np.maximum(along, 1e-9)))
    moving = v > 1e-3
    if not moving.all():
        idx = np.maximum.accumulate(np.where(moving, np.arange(len(v)), 0))
        yaw = yaw[idx]
    a = _time_derivative(v, T, config.dt_s)
    ds = np.maximum(np.hypot(*_step_difference(xy).T), 1e-9)
    curvature = _step_difference(_unwrap(yaw)) / ds
    prim = Primitive(v_target_mps, d_target_m, t0_s + tau, s, s_dot, d, d_dot, xy[:, 0],
                     xy[:, 1], yaw, v, a, curvature, None)
    why = check_feasible(prim, limits, config)
    return prim if why is None else dataclasses.replace(prim, infeasible=why)


@functools.lru_cache(maxsize=8)
def _sample_times(horizon_s: float, dt_s: float) -> np.ndarray:
    """The primitive's sample times from its start, 0 to horizon_s every dt_s [N] (read-only:
    one array for every primitive)."""
    tau = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)
    tau.setflags(write=False)
    return tau


def _unwrap(yaw: np.ndarray) -> np.ndarray:
    """`np.unwrap(yaw)`'s steps (the same numbers, up to the sign of a zero) without its
    per-call cost where no step between samples reaches pi, as in nearly every primitive."""
    step = yaw[1:] - yaw[:-1]
    return yaw if len(step) and np.abs(step).max() < np.pi else np.unwrap(yaw)


def check_feasible(prim: Primitive, limits: VehicleLimits,
                   config: SmpConfig = SmpConfig()) -> str | None:
    """Why the primitive is not dynamically feasible, or None."""
    if not np.isfinite(np.stack([prim.x_m, prim.y_m, prim.v_mps])).all():
        return 'non-finite values'
    if prim.s_dot_mps.min() < -1e-6:
        return f'reverses (s_dot {prim.s_dot_mps.min():.2f} m/s)'
    a_max, a_min = prim.a_mps2.max(), prim.a_mps2.min()
    if a_max > limits.accel_max_mps2 + 1e-6:
        return f'longitudinal acceleration {a_max:.2f} > {limits.accel_max_mps2} m/s^2'
    if -a_min > limits.brake_max_mps2 + 1e-6:
        return f'longitudinal deceleration {-a_min:.2f} > {limits.brake_max_mps2} m/s^2'
    fast = prim.v_mps > config.curvature_min_speed_mps
    if fast.any():
        kappa = np.abs(prim.curvature_1pm[fast]).max()
        if kappa > limits.curvature_max_1pm:
            return f'curvature {kappa:.3f} > {limits.curvature_max_1pm} 1/m'
    lat = (prim.v_mps ** 2 * np.abs(prim.curvature_1pm)).max()
    if lat > config.lat_accel_max_mps2:
        return f'lateral acceleration {lat:.2f} > {config.lat_accel_max_mps2} m/s^2'
    # Below curvature_min_speed_mps too: sliding sideways from standstill is a pivot.
    return turn_in_place(prim.x_m, prim.y_m, prim.yaw_rad, limits.curvature_max_1pm)


@dataclass(frozen=True)
class EndConditions:
    """The scenario's end-condition space and the map from normalised actions onto it."""

    v_range_mps: tuple[float, float]  # target longitudinal speed v_xe [m/s]
    d_range_m: tuple[float, float]  # target lateral offset d_ye [m]

    @staticmethod
    def of(scenario: Scenario, path_speed_limit_mps: float) -> 'EndConditions':
        """Speeds from standstill to the route's limit; offsets from the scenario."""
        return EndConditions((0.0, path_speed_limit_mps), scenario.ego.lateral_offset_range_m)

    def from_action(self, action: np.ndarray) -> tuple[float, float]:
        """(v_xe, d_ye) from an action in [-1, 1]^2 (clipped), linearly."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        v = self.v_range_mps[0] + 0.5 * (a[0] + 1.0) * (self.v_range_mps[1] - self.v_range_mps[0])
        d = self.d_range_m[0] + 0.5 * (a[1] + 1.0) * (self.d_range_m[1] - self.d_range_m[0])
        return float(v), float(d)

    def to_action(self, v_mps: float, d_m: float) -> np.ndarray:
        """The action [2] that maps to (v, d); 0 where a range is a single value."""
        def norm(x: float, lo: float, hi: float) -> float:
            return 0.0 if hi <= lo else float(np.clip(2.0 * (x - lo) / (hi - lo) - 1.0, -1, 1))
        return np.array([norm(v_mps, *self.v_range_mps), norm(d_m, *self.d_range_m)])
