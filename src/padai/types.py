"""The state types that flow between the layers: the ego's state, an agent as the ego perceives
it, the perceived world a planner decides on (`Observation`) and an episode's outcome.

This module imports nothing heavy (numpy only; the road and scenario types are annotations), so
that a planner, the safety mechanism or the ROS bridge can be read and imported without the
simulator. The simulator (`padai.sim.simulator`) produces these; everything after it consumes
them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from padai.world.road import Polyline, RoadMap
    from padai.world.scenario import Scenario

__all__ = ['EgoState', 'GroundTruth', 'ObservedAgent', 'Observation', 'Outcome']


class Outcome(enum.IntEnum):
    """Episode outcome; values match padai_msgs/EpisodeStatus."""

    RUNNING = 0
    SUCCESS = 1
    COLLISION = 2
    TIMEOUT = 3
    OFFROAD = 4


@dataclass(frozen=True)
class EgoState:
    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    a_mps2: float
    s_m: float  # arc length along the ego route [m]
    d_m: float  # lateral offset from the route, left positive [m]


@dataclass(frozen=True)
class ObservedAgent:
    """An agent as the ego perceives it: last observed state and observed history."""

    agent_id: int
    agent_class: str
    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    a_mps2: float
    length_m: float
    width_m: float
    history: np.ndarray  # [H, 5]: t_s, x_m, y_m, v_mps, yaw_rad at 0.1 s, oldest first
    time_since_seen_s: float


@dataclass(frozen=True)
class Observation:
    """Everything a planner may use: the ego's own state, the map and what it sees."""

    t_s: float
    ego: EgoState
    sensor_xy: np.ndarray  # [2]
    visible_region: np.ndarray  # [K, 2] counter-clockwise polygon
    agents: tuple[ObservedAgent, ...]
    road: RoadMap
    scenario: Scenario


@dataclass(frozen=True)
class GroundTruth:
    """The whole world at one step, hidden agents included, for the full-information reference
    planner only (`padai.planners.oracle`): `world` is an `Observation` whose agents are every
    agent on the road with its true history and whose visible region is the sensor's whole
    range; `perceived` is what the ego sees. Only the simulator makes one; the planners behind
    the `Planner` interface are never given one (`padai.evaluation.rollout`)."""

    perceived: Observation
    world: Observation
    routes: dict[int, tuple[Polyline, float, list[float]]]
    """Every agent's route, arc length on it [m] and speed profile along it (per vertex of the
    route, `padai.world.traffic.curve_speed_profile`), by agent id."""

