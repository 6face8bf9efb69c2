"""Time-stamped ego trajectories: the plan any planner (or any other stack) hands the ego."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from padai.world.geometry import wrap_angle
from padai.world.scenario import VehicleLimits

# Trajectories may exceed the ego's limits by this factor before they are refused (numerical
# differentiation of sampled plans is not exact).
_LIMIT_SLACK = 1.05
# Heading change allowed between two samples on top of curvature_max x distance [rad]: sampling
# noise at walking pace, far below a pivot.
_TURN_TOLERANCE_RAD = 0.05
# How far the distance between two samples may differ from what their speeds cover (trapezoid
# rule): this much [m] plus _SPACING_SHARE of it. Sampled plans (a path resampled, speeds
# differentiated) agree within centimetres; a jump of metres in one sample time does not.
_SPACING_TOLERANCE_M = 0.25
_SPACING_SHARE = 0.25
# How far one simulator step may move the ego beyond what its speed and acceleration limit can
# cover in it [m]: lateral sampling error of a plan, not a shortcut.
_STEP_TOLERANCE_M = 0.25


def turn_in_place(x_m: np.ndarray, y_m: np.ndarray, yaw_rad: np.ndarray,
                  curvature_max_1pm: float) -> str | None:
    """Why the poses turn faster than the car can steer over the distance it covers (a car
    cannot pivot: |yaw change| <= curvature_max x distance between samples), or None."""
    # Differences by slicing (np.diff's own arithmetic, without its per-call cost).
    x_m, y_m, yaw_rad = (np.asarray(a, dtype=np.float64) for a in (x_m, y_m, yaw_rad))
    ds = np.hypot(x_m[1:] - x_m[:-1], y_m[1:] - y_m[:-1])
    turn = np.abs(wrap_angle(yaw_rad[1:] - yaw_rad[:-1]))
    excess = turn - (curvature_max_1pm * _LIMIT_SLACK * ds + _TURN_TOLERANCE_RAD)
    if len(excess) and excess.max() > 0.0:
        k = int(np.argmax(excess))
        return (f'yaw turns {turn[k]:.2f} rad over {ds[k]:.2f} m (curvature limit '
                f'{curvature_max_1pm} 1/m)')
    return None


@dataclass(frozen=True)
class Trajectory:
    """Arrays of equal length N; t_s is absolute simulation time [s], strictly increasing.

    Times are rounded to whole nanoseconds on construction: that is the resolution of ROS time,
    so a trajectory handed over ROS (`padai_msgs/Trajectory`, `nav_msgs/Path`) is the very
    same trajectory as in process, and a lockstep ROS run makes the in-process decisions bit
    for bit (without it, a time such as 13.000000000000002 s became 13.0 s on the wire, and
    the ulp that moved the ego could, once in a dozen episodes, shift a decision by 1e-5).
    """

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    v_mps: np.ndarray
    a_mps2: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, 't_s', np.round(np.asarray(self.t_s, dtype=float), 9))

    def __len__(self) -> int:
        return len(self.t_s)

    def sample(self, t: float) -> tuple[float, float, float, float]:
        """(x, y, yaw, v) at absolute time t: linear between samples (yaw the short way round),
        held at the ends."""
        ts = self.t_s
        i = int(np.searchsorted(ts, t, side='right')) - 1
        if i < 0:
            i, f = 0, 0.0
        elif i >= len(ts) - 1:
            i, f = len(ts) - 2, 1.0
        else:
            f = float((t - ts[i]) / (ts[i + 1] - ts[i]))
        j = i + 1

        def lerp(a: np.ndarray) -> float:
            return float(a[i] + (a[j] - a[i]) * f)

        dyaw = (self.yaw_rad[j] - self.yaw_rad[i] + math.pi) % (2.0 * math.pi) - math.pi
        yaw = (float(self.yaw_rad[i] + dyaw * f) + math.pi) % (2.0 * math.pi) - math.pi
        return lerp(self.x_m), lerp(self.y_m), yaw, lerp(self.v_mps)


# Places a stop along a path: (tau [s], arc length s [m], speed v [m/s]) -> (x, y, yaw) arrays.
Placement = Callable[[np.ndarray, np.ndarray, np.ndarray],
                     tuple[np.ndarray, np.ndarray, np.ndarray]]


def stopping_trajectory(t0_s: float, v0_mps: float, decel_mps2: float, place: Placement,
                        s0_m: float = 0.0, horizon_s: float = 3.0,
                        dt_s: float = 0.1) -> Trajectory:
    """Braking from `v0_mps` at a constant `decel_mps2` (> 0) to a standstill, then standing,
    sampled every `dt_s` from `t0_s` over `horizon_s`: the RSS proper response of the safety
    mechanism and the ROS planner node's stop. (The simulator's in-lane brake is no trajectory:
    it integrates one step itself, `Simulator._move_ego`.)

    The speed is v = max(v0 - decel tau, 0) and the arc length s = s0 + v0 tau - decel tau^2 / 2
    (held from the stop on), at the times tau after `t0_s`; `place(tau, s, v)` turns them into
    poses (x, y, yaw): a straight line along the heading, or the route with a settling lateral
    offset.
    """
    if not decel_mps2 > 0.0:
        raise ValueError(f'stopping_trajectory: expected a deceleration > 0, got {decel_mps2}')
    tau = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)
    t_stop = v0_mps / decel_mps2
    tc = np.minimum(tau, t_stop)
    s = s0_m + v0_mps * tc - 0.5 * decel_mps2 * tc ** 2
    v = np.maximum(v0_mps - decel_mps2 * tau, 0.0)
    x, y, yaw = place(tau, s, v)
    return Trajectory(t0_s + tau, x, y, yaw, v, np.where(tau < t_stop, -decel_mps2, 0.0))


def clearing_trajectory(t0_s: float, v0_mps: float, v_clear_mps: float, accel_mps2: float,
                        clear_s_m: float, decel_mps2: float, place: Placement,
                        s0_m: float = 0.0, horizon_s: float = 3.0,
                        dt_s: float = 0.1) -> Trajectory:
    """Drive on to the arc length `clear_s_m` before braking: from `v0_mps` up to `v_clear_mps`
    at `accel_mps2` (no speed is lost: a faster ego keeps its speed), on at that speed until
    the arc length reaches `clear_s_m`, then braking at `decel_mps2` to a standstill: the
    proper response of an ego that cannot stop before a conflict zone (`safety`). Sampled every
    `dt_s` from `t0_s` over `horizon_s`, or longer when the stop comes later; `place` as in
    `stopping_trajectory`."""
    if not (decel_mps2 > 0.0 and accel_mps2 > 0.0):
        raise ValueError(f'clearing_trajectory: expected an acceleration and a deceleration > 0, '
                         f'got {accel_mps2} and {decel_mps2}')
    v_c = max(v0_mps, v_clear_mps)
    t1 = (v_c - v0_mps) / accel_mps2  # end of the acceleration
    s1 = s0_m + v0_mps * t1 + 0.5 * accel_mps2 * t1 ** 2
    t2 = t1 + max(clear_s_m - s1, 0.0) / v_c  # start of the braking
    s2 = s1 + v_c * (t2 - t1)
    t3 = t2 + v_c / decel_mps2  # the stop
    span = max(horizon_s, math.ceil((t3 + dt_s) / dt_s - 1e-9) * dt_s)
    tau = np.arange(0.0, span + 0.5 * dt_s, dt_s)
    ta, tb = np.minimum(tau, t1), np.clip(tau - t2, 0.0, t3 - t2)
    s = np.where(tau < t1, s0_m + v0_mps * ta + 0.5 * accel_mps2 * ta ** 2,
                 np.where(tau < t2, s1 + v_c * (tau - t1),
                          s2 + v_c * tb - 0.5 * decel_mps2 * tb ** 2))
    v = np.where(tau < t1, v0_mps + accel_mps2 * tau,
                 np.where(tau < t2, v_c, np.maximum(v_c - decel_mps2 * (tau - t2), 0.0)))
    a = np.where(tau < t1, accel_mps2, np.where(tau < t2, 0.0,
                                                np.where(tau < t3, -decel_mps2, 0.0)))
    x, y, yaw = place(tau, s, v)
    return Trajectory(t0_s + tau, x, y, yaw, v, a)


def step_reach_m(v_mps: float, dt_s: float, limits: VehicleLimits) -> float:
    """The farthest the ego may move in one step of `dt_s` from speed `v_mps` (full
    acceleration, the limits' slack, and `_STEP_TOLERANCE_M`) [m]."""
    return (v_mps + 0.5 * limits.accel_max_mps2 * dt_s) * dt_s * _LIMIT_SLACK + _STEP_TOLERANCE_M


def check_timing(traj: Trajectory, now_s: float, dt_s: float, ego_xy: np.ndarray,
                 start_tolerance_m: float = 1.0, reach_m: float = math.inf) -> str | None:
    """The part of `check_trajectory` that depends on the moment: `traj` (of valid shape)
    must cover [now, now + dt], start within `start_tolerance_m` of the ego, and be at most
    `reach_m` from the ego at now + dt (`step_reach_m`: no step may teleport the ego)."""
    if traj.t_s[0] > now_s + 1e-6 or traj.t_s[-1] < now_s + dt_s - 1e-6:
        return (f'trajectory covers [{traj.t_s[0]:.3f}, {traj.t_s[-1]:.3f}] s, not '
                f'[{now_s:.3f}, {now_s + dt_s:.3f}] s')
    x0, y0, _, _ = traj.sample(now_s)
    gap = float(np.hypot(x0 - ego_xy[0], y0 - ego_xy[1]))
    if gap > start_tolerance_m:
        return f'trajectory starts {gap:.2f} m from the ego (tolerance {start_tolerance_m} m)'
    if math.isfinite(reach_m):
        x1, y1, _, _ = traj.sample(now_s + dt_s)
        step = float(np.hypot(x1 - ego_xy[0], y1 - ego_xy[1]))
        if step > reach_m:
            return (f'trajectory moves the ego {step:.2f} m in {dt_s:g} s (at most {reach_m:.2f}'
                    f' m from its speed and acceleration limit)')
    return None


def check_trajectory(traj: Trajectory, now_s: float, dt_s: float, ego_xy: np.ndarray,
                     limits: VehicleLimits, start_tolerance_m: float = 1.0,
                     reach_m: float = math.inf) -> str | None:
    """Why the ego must not follow `traj` from time `now_s`, or None when it may.

    Refuses: empty or mismatched arrays, non-finite values, non-increasing time, a plan that
    does not cover [now, now + dt], one that starts more than `start_tolerance_m` from the ego
    or moves it more than `reach_m` in this step, reversing, accelerations beyond the ego's
    limits, samples farther apart (or closer) than their speeds cover, curvatures beyond the
    limit, and turning in place.
    """
    n = len(traj.t_s)
    arrays = (traj.t_s, traj.x_m, traj.y_m, traj.yaw_rad, traj.v_mps, traj.a_mps2)
    if n < 2:
        return f'trajectory has {n} points (need at least 2)'
    if any(len(a) != n for a in arrays):
        return 'trajectory arrays differ in length'
    if not np.isfinite(np.stack(arrays)).all():
        return 'trajectory holds NaN or infinite values'
    t, v, x, y, yaw = (np.asarray(a, dtype=np.float64)
                       for a in (traj.t_s, traj.v_mps, traj.x_m, traj.y_m, traj.yaw_rad))
    dt = t[1:] - t[:-1]  # differences by slicing: np.diff without its per-call cost
    if (dt <= 0.0).any():
        return 'trajectory time is not strictly increasing'
    why = check_timing(traj, now_s, dt_s, ego_xy, start_tolerance_m, reach_m)
    if why is not None:
        return why
    if (v < -1e-6).any():
        return 'trajectory reverses (negative speed)'
    accel = (v[1:] - v[:-1]) / dt
    if accel.max() > limits.accel_max_mps2 * _LIMIT_SLACK:
        return f'acceleration {accel.max():.2f} m/s^2 exceeds {limits.accel_max_mps2} m/s^2'
    if -accel.min() > limits.brake_max_mps2 * _LIMIT_SLACK:
        return f'deceleration {-accel.min():.2f} m/s^2 exceeds {limits.brake_max_mps2} m/s^2'
    dx, dy = x[1:] - x[:-1], y[1:] - y[:-1]
    ds = np.hypot(dx, dy)
    covered = 0.5 * (v[:-1] + v[1:]) * dt  # what the speeds cover
    off = np.abs(ds - covered) - (_SPACING_TOLERANCE_M + _SPACING_SHARE * covered)
    if off.max() > 0.0:
        k = int(np.argmax(off))
        return (f'samples {k} and {k + 1} are {ds[k]:.2f} m apart in {dt[k]:.3f} s, but their '
                f'speeds cover {covered[k]:.2f} m')
    moving = ds > 0.05
    if moving.any():
        # A car moves where it points: yaw must follow the direction of travel...
        travel = np.arctan2(dy[moving], dx[moving])
        slip = np.abs(wrap_angle(travel - yaw[:-1][moving])).max()
        if slip > 0.35:
            return f'yaw disagrees with the direction of travel by {slip:.2f} rad'
        # ...and the path it traces must respect the curvature limit.
        if moving.sum() >= 2:
            kappa = (np.abs(wrap_angle(travel[1:] - travel[:-1])) / ds[moving][1:]).max()
            if kappa > limits.curvature_max_1pm * _LIMIT_SLACK:
                return f'curvature {kappa:.3f} 1/m exceeds {limits.curvature_max_1pm} 1/m'
    return turn_in_place(x, y, yaw, limits.curvature_max_1pm)
