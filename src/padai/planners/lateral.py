"""A lateral move along the route, planned once and then followed to its end.

Replanning a move from the current state at every 0.1 s call would keep postponing it (each new
quintic starts slowly); so the move is fixed when its target changes and sampled in open loop.
"""

from __future__ import annotations

import math

import numpy as np

from padai.decision.polynomial import evaluate, quintic
from padai.types import Observation


class LateralMove:
    """Quintic move of the lateral offset d to a target within `duration_s`."""

    def __init__(self, duration_s: float):
        self.duration_s = duration_s
        self.reset()

    def reset(self) -> None:
        self._target: float | None = None
        self._t0 = 0.0
        self._coeffs: np.ndarray | None = None

    def sample(self, obs: Observation, target_m: float, tau: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Offsets d [m] and their rates [m/s] at obs.t_s + tau [s], towards `target_m`; a new
        target starts a new move from the ego's current offset and lateral speed."""
        if self._coeffs is None or target_m != self._target:
            ego, path = obs.ego, obs.road.route_path
            d_dot = ego.v_mps * math.sin(ego.yaw_rad - float(path.heading(ego.s_m)))
            self._target, self._t0 = target_m, obs.t_s
            self._coeffs = quintic(ego.d_m, d_dot, 0.0, target_m, 0.0, 0.0, self.duration_s)
        tm = np.minimum(obs.t_s - self._t0 + tau, self.duration_s)  # time into the move
        d = evaluate(self._coeffs, tm)
        d_rate = np.where(tm < self.duration_s, evaluate(self._coeffs, tm, 1), 0.0)
        return d, d_rate
