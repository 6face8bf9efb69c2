"""The planner interface every planner (and the closed-loop harness) uses."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from padai.decision.trajectory import Trajectory
from padai.types import Observation
from padai.world.scenario import Scenario


class Planner(Protocol):
    """Maps what the ego perceives to a time-stamped trajectory."""

    name: str

    def reset(self, scenario: Scenario) -> None:
        """Forget the previous episode."""

    def plan(self, observation: Observation) -> Trajectory:
        """A trajectory starting at the ego, stamped in simulation time."""


@dataclass(frozen=True)
class StepSummary:
    """What a planner's last plan call decided, for debug messages and visualisation."""

    target_speed_mps: float  # end speed of the plan (Pad-AI: its end condition v_xe)
    target_lateral_offset_m: float  # end lateral offset (Pad-AI: d_ye)
    safe: bool | None  # RSS verdict on the running plan; None: the planner does not check
    risky: bool  # the plan was refused or terminated by the safety mechanism
    trigger: str  # why, or ''
    candidates: tuple[tuple[Trajectory, bool], ...] = ()  # plans considered, with verdicts


def summarize(planner: Planner, trajectory: Trajectory) -> StepSummary:
    """The planner's own `summary(trajectory)` where it has one; else what the trajectory
    says (end speed, no RSS check)."""
    own = getattr(planner, 'summary', None)
    if own is not None:
        return own(trajectory)
    return StepSummary(float(trajectory.v_mps[-1]), 0.0, None, False, '')
