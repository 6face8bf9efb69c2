"""EM planner, inputs: observed agents' constant-velocity predictions in the ego's Frenet frame.

Both the path and the speed step look at the agents the same way: where each one's predicted
footprint is along the ego route (s relative to the ego, d) at every prediction time, with its
half extents along and across the route.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from padai.prediction.predictor import Predictor
from padai.types import Observation


@dataclass(frozen=True)
class Tracks:
    """Predicted agents in the route frame; arrays [A, T] at times dt_s * (0..T-1)."""

    dt_s: float  # prediction step [s]
    s_rel: np.ndarray  # centre along the route, relative to the ego [m]
    d: np.ndarray  # centre's lateral offset from the route [m]
    half_s: np.ndarray  # half extent of the footprint along the route [m]
    half_d: np.ndarray  # half extent across the route [m]
    followable: np.ndarray  # [A] not behind, not coming towards the ego: it can fall in behind
    behind: np.ndarray  # [A] wholly behind the ego and going its way: left to drive behind us
    v0_mps: float  # ego speed now [m/s]
    v_ref_mps: float  # reference (lane limit) speed [m/s]
    ego_length_m: float
    ego_width_m: float

    @property
    def n_agents(self) -> int:
        return len(self.s_rel)

    def time_index(self, t_s: np.ndarray) -> np.ndarray:
        """Index of the prediction sample nearest to relative times t_s [s] (clipped)."""
        n_t = self.s_rel.shape[1] if self.n_agents else 1
        return np.clip(np.rint(np.asarray(t_s) / self.dt_s).astype(int), 0, n_t - 1)


def arrival_time(s_rel: np.ndarray, tracks: Tracks, accel_mps2: float) -> np.ndarray:
    """Time [s] the ego needs to cover s_rel [m] when it speeds up at accel_mps2 from its speed
    to the reference speed (the path step's speed estimate)."""
    v0 = max(tracks.v0_mps, 0.5)
    v1 = max(tracks.v_ref_mps, v0)
    s1 = (v1 ** 2 - v0 ** 2) / (2.0 * accel_mps2)
    s = np.maximum(np.asarray(s_rel, dtype=np.float64), 0.0)
    t_acc = (np.sqrt(v0 ** 2 + 2.0 * accel_mps2 * np.minimum(s, s1)) - v0) / accel_mps2
    return t_acc + np.maximum(s - s1, 0.0) / v1


def build_tracks(obs: Observation, predictor: Predictor, horizon_s: float, dt_s: float,
                 v_ref_mps: float) -> Tracks:
    """Predict every observed agent (only `obs.agents`) and project it onto the ego route."""
    ego, path, spec = obs.ego, obs.road.route_path, obs.scenario.ego
    preds = predictor.predict(obs.agents, obs.t_s, horizon_s, dt_s)
    n_t = int(round(horizon_s / dt_s)) + 1
    if not preds:
        empty = np.zeros((0, n_t))
        flags = np.zeros(0, bool)
        return Tracks(dt_s, empty, empty, empty, empty, flags, flags, ego.v_mps, v_ref_mps,
                      spec.length_m, spec.width_m)
    xy = np.stack([np.stack([pr.x_m, pr.y_m], axis=1) for pr in preds])  # [A, T, 2]
    yaw = np.stack([pr.yaw_rad for pr in preds])  # [A, T]
    v = np.stack([pr.v_mps for pr in preds])  # [A, T]
    size = np.array([[pr.length_m, pr.width_m] for pr in preds])  # [A, 2]
    window = (ego.s_m - 100.0, ego.s_m + 300.0)
    s, d = path.project(xy.reshape(-1, 2), s_window=window)
    s, d = s.reshape(yaw.shape) - ego.s_m, d.reshape(yaw.shape)
    rel = yaw - path.heading(s + ego.s_m)  # agent heading relative to the route [A, T]
    c, sn = np.abs(np.cos(rel)), np.abs(np.sin(rel))
    half_s = 0.5 * (c * size[:, :1] + sn * size[:, 1:])
    half_d = 0.5 * (sn * size[:, :1] + c * size[:, 1:])
    along = v[:, 0] * np.cos(rel[:, 0])  # speed along the route [m/s]
    aligned = np.abs(np.cos(rel[:, 0])) > 0.7
    behind = (s[:, 0] + half_s[:, 0] < -0.5 * spec.length_m) & (along >= 0.0) & aligned
    # Going our way (or standing) and not behind: braking lets the ego fall in behind it.
    followable = ~behind & ((along > -0.5) & aligned | (v[:, 0] < 0.5))
    return Tracks(dt_s, s, d, half_s, half_d, followable, behind, ego.v_mps, v_ref_mps,
                  spec.length_m, spec.width_m)
