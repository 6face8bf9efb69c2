"""What the ego's sensor perceives of the world: the visible region and the observed agents.

One class serves the simulator (in-process episodes, training) and the ROS visibility node, so
that both hand the planner the same observation from the same world state:

    perception = Perception(buildings, range_m=100.0)
    percept = perception.update(t_s, sensor_xy, world)   # world: WorldAgents at t_s
    percept.region, percept.seen, percept.agents

It keeps, per agent, the history observed at each step (while the agent is seen) and remembers
an agent for `memory_s` after it was last seen; `reset` forgets both (a new episode).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from padai.perception.visibility import (boxes_overlap, observed_mask, occluder_edges,
                                         visible_region)
from padai.types import ObservedAgent
from padai.world.geometry import ccw


def sensor_origin(x_m: float, y_m: float, yaw_rad: float, mount_x_m: float) -> np.ndarray:
    """Where a sensor `mount_x_m` ahead of the vehicle's centre is [2]."""
    return np.array([x_m + mount_x_m * np.cos(yaw_rad), y_m + mount_x_m * np.sin(yaw_rad)])


@dataclass(frozen=True)
class PerceptionConfig:
    """Sensor memory and the visible region's approximation."""

    history_steps: int = 30
    """Observed history kept per agent [steps of the caller's period]."""
    memory_s: float = 1.0
    """An agent stays in the observation this long after it was last seen [s]."""
    arc_tolerance_m: float = 0.05
    """Largest gap between the range circle and the region's polygonal arc [m]."""


@dataclass(frozen=True)
class WorldAgents:
    """Ground truth of the active agents at one instant, in one order; arrays [N, ...]."""

    ids: np.ndarray  # [N] int
    classes: tuple[str, ...]  # [N] 'car' | 'truck'
    states: np.ndarray  # [N, 6]: x, y, yaw, v, length, width
    accel: np.ndarray  # [N] longitudinal acceleration [m/s^2]
    footprints: np.ndarray  # [N, 4, 2] corners

    @staticmethod
    def empty() -> 'WorldAgents':
        return WorldAgents(np.zeros(0, np.int64), (), np.zeros((0, 6)), np.zeros(0),
                           np.zeros((0, 4, 2)))


@dataclass(frozen=True)
class Percept:
    """The result of one `Perception.update`."""

    region: np.ndarray  # [K, 2] counter-clockwise visible-region polygon
    seen: np.ndarray  # [N] bool: which of the world's agents are (partly) visible now
    agents: tuple[ObservedAgent, ...]  # seen now or within memory, by agent id


class Perception:
    """Visible region by exact ray casting against buildings and vehicles, observed agents with
    history and memory (see the module docstring)."""

    def __init__(self, buildings: list[np.ndarray], range_m: float,
                 config: PerceptionConfig = PerceptionConfig()):
        self.buildings = [ccw(np.asarray(b, dtype=float)) for b in buildings]
        self.range_m = float(range_m)
        self.config = config
        # Axis-aligned boxes of the buildings [B, 2, 2], for the overlap test.
        self.building_boxes = np.array(
            [[b.min(axis=0), b.max(axis=0)] for b in self.buildings]).reshape(-1, 2, 2)
        self.buildings_overlap = boxes_overlap(self.building_boxes[:, 0],
                                               self.building_boxes[:, 1])
        self.building_edges = occluder_edges(self.buildings)
        self.reset()

    def reset(self) -> None:
        """Forget every agent (a new episode)."""
        self._histories: dict[int, deque] = {}
        self._last_seen: dict[int, tuple[float, str, np.ndarray, float]] = {}

    def region(self, origin: np.ndarray, footprints: np.ndarray) -> np.ndarray:
        """The visible region [K, 2] from the sensor at `origin` [2], with the buildings and
        the vehicles of `footprints` [N, 4, 2] as occluders."""
        edges = self.building_edges
        overlap = self.buildings_overlap
        if len(footprints):
            edges = np.concatenate([edges, occluder_edges(footprints)])
            lo, hi = footprints.min(axis=1), footprints.max(axis=1)
            overlap = overlap or boxes_overlap(lo, hi, self.building_boxes)
        # Overlapping occluders need the (costlier) search for crossing edges; they are rare.
        return visible_region(origin, self.range_m, edges, self.config.arc_tolerance_m,
                              overlap)

    def sees(self, region: np.ndarray, footprints: np.ndarray) -> np.ndarray:
        """Which of `footprints` [N, 4, 2] are (partly) inside `region` [N] bool."""
        return observed_mask(region, footprints)

    def update(self, t_s: float, origin: np.ndarray, world: WorldAgents) -> Percept:
        """Perceive the world at time t_s from the sensor at `origin` [2]."""
        foot = world.footprints
        region = self.region(origin, foot)
        seen = self.sees(region, foot)
        for agent_id, cls, st, acc, s in zip(world.ids.tolist(), world.classes, world.states,
                                             world.accel.tolist(), seen):
            if s:
                hist = self._histories.setdefault(
                    agent_id, deque(maxlen=self.config.history_steps))
                hist.append((t_s, st[0], st[1], st[3], st[2]))
                self._last_seen[agent_id] = (t_s, cls, st, acc)
        observed = []
        for agent_id, (t_seen, cls, st, acc) in sorted(self._last_seen.items()):
            age = round(t_s - t_seen, 9)
            if age > self.config.memory_s + 1e-9:
                continue
            hist = self._histories[agent_id]
            observed.append(ObservedAgent(
                agent_id, cls, float(st[0]), float(st[1]), float(st[2]), float(hist[-1][3]),
                float(acc), float(st[4]), float(st[5]), np.array(hist), age))
        return Percept(region, seen, tuple(observed))
