"""Planners behind one interface: `reset(scenario)`, `plan(observation) -> Trajectory`."""

from padai.planners.base import Planner
from padai.planners.constant_speed import ConstantSpeedPlanner
from padai.planners.emp import EmPlanner
from padai.planners.padai_planner import PadaiPlanner
from padai.planners.rsa import RsaPlanner
from padai.planners.soap import SoapPlanner
from padai.planners.soap_fast import SoapFastPlanner

PLANNERS = {'constant_speed': ConstantSpeedPlanner, 'emp': EmPlanner, 'padai': PadaiPlanner,
            'rsa': RsaPlanner, 'soap': SoapPlanner, 'soap_fast': SoapFastPlanner}


def make_planner(name: str, checkpoint: str | None = None) -> Planner:
    """A planner by its registered name.

    `checkpoint` (a path to learned weights) is passed as `checkpoint=` to a factory that has
    that argument; it is refused by one that has not, and required where it has no default.
    """
    import inspect

    if name not in PLANNERS:
        raise ValueError(f'unknown planner {name!r} (known: {", ".join(PLANNERS)})')
    factory = PLANNERS[name]
    arg = inspect.signature(factory).parameters.get('checkpoint')
    if arg is None:
        if checkpoint is not None:
            raise ValueError(f'planner {name!r} takes no checkpoint (got {str(checkpoint)!r})')
        return factory()
    if checkpoint is None:
        if arg.default is inspect.Parameter.empty:
            raise ValueError(f'planner {name!r} needs a checkpoint (--checkpoint PATH)')
        return factory()
    return factory(checkpoint=checkpoint)


__all__ = ['PLANNERS', 'Planner', 'ConstantSpeedPlanner', 'make_planner']
