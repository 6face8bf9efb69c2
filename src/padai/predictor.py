"""Short-term prediction of observed agents: the interface, and constant velocity.

A predictor maps what the ego has observed of an agent (its last state and history) to a
short-term trajectory. The safety interaction mechanism and the planners use predictions only
through `Predictor.predict`, so a learned predictor plugs into the same place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from padai.sim import Observation, ObservedAgent


@dataclass(frozen=True)
class Prediction:
    """One predicted future of one agent; arrays [T], t_s absolute simulation time."""

    agent_id: int
    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    v_mps: np.ndarray
    length_m: float
    width_m: float
    probability: float = 1.0


class Predictor(Protocol):
    name: str

    def predict(self, agents: tuple[ObservedAgent, ...], now_s: float, horizon_s: float,
                dt_s: float, observation: Observation | None = None) -> list[Prediction]:
        """Predictions for the agents, sampled at now_s + k dt_s for k = 0..horizon_s/dt_s.

        `observation`, when the caller has it, is the observation the agents come from: its
        map and ego state are context a predictor may use (the learned one does)."""


class ConstantVelocityPredictor:
    """Each agent keeps its last observed speed and heading; an agent last seen `age` seconds
    ago is first advanced by that age (it kept moving while hidden)."""

    name = 'constant_velocity'

    def predict(self, agents: tuple[ObservedAgent, ...], now_s: float, horizon_s: float,
                dt_s: float, observation: Observation | None = None) -> list[Prediction]:
        tau = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)  # [T]
        out = []
        for a in agents:
            dist = a.v_mps * (tau + a.time_since_seen_s)
            c, s = np.cos(a.yaw_rad), np.sin(a.yaw_rad)
            out.append(Prediction(a.agent_id, now_s + tau, a.x_m + c * dist, a.y_m + s * dist,
                                  np.full_like(tau, a.yaw_rad), np.full_like(tau, a.v_mps),
                                  a.length_m, a.width_m))
        return out
