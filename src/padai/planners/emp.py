"""EM planner baseline (EMP), after Apollo's EM motion planner (Fan et al. 2018).

Every call it plans from the ego's current Frenet state (s, d, d', d'' and v, a), in two
expectation-maximisation style steps: a path step (`emp_path`: DP on an SL lattice, then a
smoothing QP on d(s)) and a speed step along that path (`emp_speed`: ST projection of the
observed agents' constant-velocity predictions, DP on an ST grid, then a QP on s(t)). The
result is a `Trajectory` every 0.1 s, checked with `check_trajectory` before it leaves.

Like the paper's EMP it reacts only to what it observes (`obs.agents`), predicted at constant
velocity; it has no notion of occlusion, so agents that emerge from hidden areas surprise it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from padai.decision.trajectory import check_trajectory, Trajectory
from padai.planners.emp_path import plan_path, SlPath
from padai.planners.emp_speed import (braking_profile, corridor, integrate, speed_dp, speed_qp,
                                      st_mask)
from padai.planners.emp_tracks import build_tracks
from padai.prediction.predictor import ConstantVelocityPredictor, Predictor
from padai.types import Observation
from padai.world.geometry import wrap_angle
from padai.world.scenario import Scenario


@dataclass(frozen=True)
class EmParams:
    """Parameters of the EM planner; costs are dimensionless weights on SI quantities."""

    horizon_s: float = 5.0
    """Length of the trajectory handed to the ego [s]."""
    dt_s: float = 0.1
    """Sampling of the trajectory, the predictions, the ST mask and the speed QP [s]."""
    # -- path DP (SL lattice) ------------------------------------------------------------------
    station_step_m: float = 10.0
    """Spacing of the lattice's stations along the route [m] (look-ahead rounded up to it)."""
    lookahead_time_s: float = 8.0
    """Look-ahead of the path: this long at the current speed [s] ..."""
    lookahead_min_m: float = 50.0
    """... but at least this far [m] ..."""
    lookahead_max_m: float = 150.0
    """... and at most this far [m]."""
    lateral_step_m: float = 0.5
    """Spacing of the lateral samples across the usable offsets (0 always included) [m]."""
    path_sample_m: float = 2.0
    """Spacing of the points at which each lattice edge is costed [m]."""
    path_speed_accel_mps2: float = 2.0
    """Speed estimate of the path step: from the current speed up to the limit at this [m/s^2]."""
    w_lateral: float = 1.0
    """Cost of the squared offset from the lane centre, per metre of path [1/m^3]."""
    w_dl: float = 100.0
    """DP cost of d' (lateral slope) squared, per metre of path [1/m]."""
    w_ddl: float = 1e3
    """DP cost of d'' squared, per metre of path [m]."""
    w_dddl: float = 1e3
    """DP cost of d''' squared, per metre of path [m^3]."""
    fit_w_dl: float = 100.0
    """Smoothing cost of d' squared, per metre [1/m]: the smoothed path has its own, stiffer
    weights, since the DP's nodes force zero slope at every station."""
    fit_w_ddl: float = 3e4
    """Smoothing cost of d'' squared, per metre of path [m]."""
    fit_w_dddl: float = 1e6
    """Smoothing cost of d''' squared, per metre of path [m^3]."""
    w_guide: float = 2.0
    """Pull of the smoothed path towards the DP path (squared offset, per metre) [1/m^3]."""
    path_fit_step_m: float = 2.0
    """Sample spacing of the smoothed path d(s) [m]."""
    path_range_margin_m: float = 0.3
    """How far the smoothed path may swing beyond the usable offsets (lane centres) [m]."""
    path_curvature_share: float = 0.6
    """Share of the vehicle's curvature limit the path's d'' may use."""
    path_max_slope: float = 0.25
    """Largest lateral slope d' of the path (its angle to the lane, about) [-]."""
    infeasible_cost: float = 1e7
    """DP cost per unit of slope or d'' [1/m] beyond those limits, per point."""
    w_obstacle: float = 50.0
    """Cost of a point passing an agent clear of the buffer: w exp(-gap / sigma), per point."""
    obstacle_sigma_m: float = 0.5
    """Decay length of the near-miss cost with the lateral gap [m]."""
    collision_cost: float = 1e6
    """Cost of a point that meets an agent that cannot be followed (oncoming, crossing)."""
    follow_cost: float = 1e3
    """Cost of a point that meets an agent ahead that could be followed (it blocks the way)."""
    lateral_buffer_m: float = 0.5
    """Lateral clearance the path keeps from every agent it passes [m]."""
    path_long_buffer_m: float = 3.0
    """Longitudinal clearance the path step keeps around each agent [m]."""
    # -- speed DP (ST graph) -------------------------------------------------------------------
    st_horizon_s: float = 7.0
    """Horizon of the ST graph and of the predictions [s]."""
    st_dt_s: float = 0.5
    """Time step of the ST graph [s] (a multiple of dt_s)."""
    st_ds_m: float = 0.5
    """Station resolution of the ST graph [m]."""
    st_long_buffer_m: float = 1.0
    """Longitudinal buffer added to every ST obstacle [m]."""
    st_lateral_buffer_m: float = 0.2
    """Lateral clearance below which an agent blocks the path in the ST graph [m] (less than
    lateral_buffer_m, so that an agent the path passes does not block it)."""
    w_speed: float = 1.0
    """Cost of the squared deviation from the reference speed, per second [s/m^2]."""
    w_accel: float = 1.0
    """Cost of acceleration squared, per second [s^3/m^2]."""
    w_jerk: float = 0.1
    """Cost of jerk squared, per second [s^5/m^2]."""
    w_follow: float = 20.0
    """Cost of the squared shortfall of the gap to an obstacle ahead (yield) below the follow
    gap, per ST node [1/m^2]."""
    follow_min_gap_m: float = 3.0
    """Follow gap at standstill, beyond the ST buffer [m] ..."""
    follow_headway_s: float = 1.0
    """... plus this headway times the speed [s]."""
    w_overtake: float = 20.0
    """Cost of the squared shortfall of the gap to an obstacle behind (passed first) below
    overtake_gap_m, per ST node [1/m^2]."""
    overtake_gap_m: float = 3.0
    """Clearance wanted ahead of an obstacle the ego passes first [m]."""
    lateral_accel_max_mps2: float = 3.0
    """Reference speed where the route or the path bends keeps the lateral acceleration below
    this [m/s^2]."""
    # -- speed QP ------------------------------------------------------------------------------
    qp_horizon_s: float = 6.0
    """Horizon of the speed QP [s] (at most st_horizon_s)."""
    qp_knot_s: float = 0.5
    """Spacing of the speed QP's acceleration knots (linear in between) [s]."""
    w_track: float = 0.2
    """Pull of the QP profile towards the DP stations (squared, per second) [1/(m^2 s)]."""
    accel_comfort_mps2: float = 2.0
    """Highest acceleration the QP plans, unless only the vehicle's limit makes it feasible
    [m/s^2]."""
    brake_comfort_mps2: float = 3.0
    """Deceleration of the fallback profile when nothing forces harder braking [m/s^2]."""
    limit_margin: float = 0.97
    """Share of the vehicle's acceleration limits the speed step may use."""


class EmPlanner:
    """The EM planner baseline: path DP + QP, speed DP + QP, blind to occlusion."""

    name = 'emp'

    def __init__(self, params: EmParams = EmParams(), predictor: Predictor | None = None):
        self.p = params
        self.predictor = predictor or ConstantVelocityPredictor()
        self.lateral_range = (0.0, 0.0)
        self._prev: tuple[float, SlPath] | None = None  # (ego s at planning [m], path)
        self.fallbacks = 0  # plans whose speed QP failed (braking fallback used)

    def reset(self, scenario: Scenario) -> None:
        self.lateral_range = tuple(scenario.ego.lateral_offset_range_m)
        self._prev = None
        self.fallbacks = 0

    def plan(self, obs: Observation) -> Trajectory:
        """A trajectory from the ego's state at obs.t_s, sampled every dt_s for horizon_s."""
        p, ego, route = self.p, obs.ego, obs.road.route_path
        limits = obs.scenario.ego.limits
        s_grid = np.arange(0.0, max(ego.v_mps, self._limit(obs, ego.s_m)) * p.st_horizon_s
                           + 20.0, p.st_ds_m)
        tracks = build_tracks(obs, self.predictor, p.st_horizon_s, p.dt_s,
                              self._limit(obs, ego.s_m))
        kappa = float(route.curvature(ego.s_m))
        slope = (1.0 - kappa * ego.d_m) * np.tan(
            float(wrap_angle(ego.yaw_rad - route.heading(ego.s_m))))
        bend = p.path_curvature_share * limits.curvature_max_1pm - float(np.abs(
            route.curvature(ego.s_m + s_grid[::10])).max())
        path = plan_path(ego.d_m, slope, self._prev_curvature(ego.s_m, ego.d_m), ego.v_mps,
                         self.lateral_range, tracks, bend, p)
        self._prev = (ego.s_m, path)
        v_ref = self._reference_speed(obs, s_grid, path)
        n_t = int(round(p.st_horizon_s / p.dt_s)) + 1
        mask = st_mask(path, tracks, s_grid, n_t, p)
        t_dp, s_dp = speed_dp(mask, p.st_ds_m, ego.v_mps, ego.a_mps2, v_ref, limits, p)
        n_qp = int(round(p.qp_horizon_s / p.dt_s))
        s_ref, lo, hi = corridor(mask, p.st_ds_m, t_dp, s_dp, n_qp, p.dt_s)
        acc = speed_qp(s_ref, lo, hi, ego.v_mps, ego.a_mps2, limits, p)
        if acc is None:  # not within comfortable acceleration: use all the ego has
            acc = speed_qp(s_ref, lo, hi, ego.v_mps, ego.a_mps2, limits, p, comfort=False)
        n_out = int(round(p.horizon_s / p.dt_s))
        traj = None
        if acc is not None:
            traj = self._trajectory(obs, path, acc[:n_out])
            if check_trajectory(traj, obs.t_s, obs.scenario.dt_s, np.array([ego.x_m, ego.y_m]),
                                limits) is not None:
                traj = None
        if traj is None:  # documented fallback: brake along the path just planned
            self.fallbacks += 1
            traj = self._trajectory(obs, path, braking_profile(ego.v_mps, hi, n_out, limits, p))
        return traj

    # -- helpers -------------------------------------------------------------------------------
    def _trajectory(self, obs: Observation, path: SlPath, acc: np.ndarray) -> Trajectory:
        """Poses along the path for the speed profile given by accelerations [N]."""
        ego, route, dt = obs.ego, obs.road.route_path, self.p.dt_s
        s_rel, v, a = integrate(acc, ego.v_mps, dt)
        d = path.at(s_rel)
        d[0] = ego.d_m
        xy = route.position(ego.s_m + s_rel, d)
        kappa = route.curvature(ego.s_m + s_rel)
        yaw = route.heading(ego.s_m + s_rel) + np.arctan2(path.at(s_rel, 1), 1.0 - kappa * d)
        xy[0] = (ego.x_m, ego.y_m)
        t = obs.t_s + np.arange(len(s_rel)) * dt
        return Trajectory(t, xy[:, 0], xy[:, 1], wrap_angle(yaw), v, a)

    def _prev_curvature(self, s_m: float, d_m: float) -> float:
        """d'' [1/m] of the previous path where the ego is now (0 when it strayed from it)."""
        if self._prev is None:
            return 0.0
        s_prev, path = self._prev
        u = np.array([s_m - s_prev])
        if not 0.0 <= u[0] <= path.s_rel[-1] or abs(float(path.at(u)[0]) - d_m) > 0.2:
            return 0.0
        return float(path.at(u, 2)[0])

    @staticmethod
    def _limit(obs: Observation, s_m: float) -> float:
        """Speed limit [m/s] of the route lane at arc length s_m."""
        start = 0.0
        lanes = [obs.road.lanes[i] for i in obs.road.ego_route]
        for lane in lanes:
            if s_m < start + lane.path.length:
                return lane.speed_limit_mps
            start += lane.path.length
        return lanes[-1].speed_limit_mps

    def _reference_speed(self, obs: Observation, s_grid: np.ndarray, path: SlPath
                         ) -> np.ndarray:
        """Reference speed [S] at stations s_grid ahead: the lane limit, lower where the route
        or the path bends (lateral acceleration at most lateral_accel_max_mps2)."""
        s = obs.ego.s_m + s_grid
        limit = np.array([self._limit(obs, float(x)) for x in s[::20]])
        limit = np.repeat(limit, 20)[:len(s)]
        kappa = np.abs(obs.road.route_path.curvature(s) + path.at(s_grid, 2))
        return np.minimum(limit, np.sqrt(self.p.lateral_accel_max_mps2 / np.maximum(kappa, 1e-6)))
