"""The planner interface every planner (and the closed-loop harness) uses."""

from __future__ import annotations

from typing import Protocol

from padai.scenario import Scenario
from padai.sim import Observation
from padai.trajectory import Trajectory


class Planner(Protocol):
    """Maps what the ego perceives to a time-stamped trajectory."""

    name: str

    def reset(self, scenario: Scenario) -> None:
        """Forget the previous episode."""

    def plan(self, observation: Observation) -> Trajectory:
        """A trajectory starting at the ego, stamped in simulation time."""
