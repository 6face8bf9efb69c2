"""Planners behind one interface: `reset(scenario)`, `plan(observation) -> Trajectory`."""

from padai.planners.base import Planner
from padai.planners.constant_speed import ConstantSpeedPlanner

PLANNERS = {'constant_speed': ConstantSpeedPlanner}


def make_planner(name: str) -> Planner:
    """A planner by its registered name."""
    if name not in PLANNERS:
        raise ValueError(f'unknown planner {name!r} (known: {", ".join(PLANNERS)})')
    return PLANNERS[name]()


__all__ = ['PLANNERS', 'Planner', 'ConstantSpeedPlanner', 'make_planner']
