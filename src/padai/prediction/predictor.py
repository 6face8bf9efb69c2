"""Short-term prediction of observed agents: the interface, and constant velocity.

A predictor maps what the ego has observed of an agent (its last state and history) to a
short-term trajectory. The safety interaction mechanism and the planners use predictions only
through `Predictor.predict`, so a learned predictor plugs into the same place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from padai.types import Observation, ObservedAgent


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


class GivenPredictor:
    """Predictions made elsewhere (by the ROS prediction node, say), served for the instant
    they were made for: `give(t_s, predictions)`, then `predict` at that instant returns them.

    It refuses, with a ValueError that says why, to answer for another instant, for an agent it
    has no prediction of, or on a horizon or period the given predictions do not have, so a
    planner never runs on predictions of the wrong step.
    """

    name = 'given'

    def __init__(self):
        self.t_s: float | None = None
        self.by_id: dict[int, Prediction] = {}

    def give(self, t_s: float, predictions: list[Prediction]) -> None:
        self.t_s = t_s
        self.by_id = {p.agent_id: p for p in predictions}

    def predict(self, agents: tuple[ObservedAgent, ...], now_s: float, horizon_s: float,
                dt_s: float, observation: Observation | None = None) -> list[Prediction]:
        if self.t_s is None or abs(now_s - self.t_s) > 1e-9:
            raise ValueError(f'no predictions for t = {now_s:.3f} s (have t = {self.t_s})')
        n = int(round(horizon_s / dt_s)) + 1
        out = []
        for a in agents:
            p = self.by_id.get(a.agent_id)
            if p is None:
                raise ValueError(f'no prediction of agent {a.agent_id} at t = {now_s:.3f} s')
            if len(p.t_s) != n or abs(p.t_s[1] - p.t_s[0] - dt_s) > 1e-6:
                raise ValueError(f'prediction of agent {a.agent_id}: expected {n} points '
                                 f'{dt_s} s apart (horizon {horizon_s} s), got {len(p.t_s)}')
            out.append(p)
        return out
