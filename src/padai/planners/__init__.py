"""Planners behind one interface: `reset(scenario)`, `plan(observation) -> Trajectory`.

`PLANNERS` registers each under its name (`--planner` of the command line, the planner node's
`planner` parameter) with how to build it: its factory, a one-line description, whether it
takes learned weights (a checkpoint) and whether it needs them. The command line's and the
node's lists of planners, and their checks, are made from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from padai.planners.base import Planner
from padai.planners.constant_speed import ConstantSpeedPlanner
from padai.planners.emp import EmPlanner
from padai.planners.oracle import GroundTruthPlanner, OracleEmPlanner
from padai.planners.padai_planner import PadaiPlanner
from padai.planners.rsa import RsaPlanner
from padai.planners.soap import SoapPlanner
from padai.planners.soap_fast import SoapFastPlanner


@dataclass(frozen=True)
class Registered:
    """A registered planner."""

    factory: Callable[..., Planner]
    """Builds it: `factory()`, or `factory(checkpoint=path)` for one that takes a checkpoint."""
    description: str
    """What it is, in a few words."""
    takes_checkpoint: bool = False
    """It takes learned weights (`checkpoint=`)."""
    needs_checkpoint: bool = False
    """It cannot be built without them."""

    def __post_init__(self):
        if self.needs_checkpoint and not self.takes_checkpoint:
            raise ValueError('Registered: a planner that needs a checkpoint must take one')


PLANNERS: dict[str, Registered] = {
    'constant_speed': Registered(ConstantSpeedPlanner, 'constant speed, blind to occlusion '
                                 '(overtakes a slow vehicle it sees)'),
    'emp': Registered(EmPlanner, "EM planner baseline, after Apollo's (Fan et al. 2018)"),
    'padai': Registered(PadaiPlanner, 'the trained Pad-AI policy under the safety mechanism',
                        takes_checkpoint=True, needs_checkpoint=True),
    'rsa': Registered(RsaPlanner, 'reachable-state analysis, safe by design and '
                       'conservative'),
    'soap': Registered(SoapPlanner, 'safe occlusion-aware planning with active perception '
                       '(Zhang & Fisac 2021)'),
    'soap_fast': Registered(SoapFastPlanner, "soap's decisions with vectorised geometry"),
    'oracle_emp': Registered(OracleEmPlanner, 'a reference, not a competitor: EMP on the '
                             "simulator's ground truth, hidden agents included (in-process "
                             'only)'),
}


def registered(name: str, checkpoint: str | None = None) -> Registered:
    """The registration of the planner called `name`; ValueError for an unknown name (naming the
    known ones) or a checkpoint given to a planner that takes none."""
    if name not in PLANNERS:
        raise ValueError(f'unknown planner {name!r} (known: {", ".join(PLANNERS)})')
    planner = PLANNERS[name]
    if checkpoint is not None and not planner.takes_checkpoint:
        raise ValueError(f'planner {name!r} takes no checkpoint (got {str(checkpoint)!r})')
    return planner


def sees_ground_truth(name: str) -> bool:
    """Whether the planner called `name` plans from the ground truth (`planners.oracle`): it
    runs in-process only, never behind what the ego perceives (the ROS planner node)."""
    return issubclass(registered(name).factory, GroundTruthPlanner)


def describe_planners() -> str:
    """Every registered planner with its description, for help texts."""
    return '; '.join(f'{name}: {r.description}' for name, r in PLANNERS.items())


def checkpoint_or_shipped(name: str, checkpoint: str | None, scenario: str) -> str | None:
    """`checkpoint`, or for a planner that needs one and got none the shipped policy of the
    scenario called `scenario` (`padai.shipped`), as a path relative to the working directory
    where it lies below it; ValueError naming the models folder where there is none."""
    if checkpoint is not None or not registered(name).needs_checkpoint:
        return checkpoint
    from padai.shipped import models_dir, shipped_policy

    policy = shipped_policy(scenario)
    if policy is None:
        raise ValueError(f'planner {name!r}: no shipped policy for {scenario} in {models_dir()}; '
                         f'give --checkpoint PATH')
    try:
        return str(policy.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:  # not below the working directory
        return str(policy)


def make_planner(name: str, checkpoint: str | None = None) -> Planner:
    """A planner by its registered name.

    `checkpoint` (a path to learned weights) is passed as `checkpoint=` to a planner that takes
    one; it is refused by one that does not, and required by one that needs it.
    """
    planner = registered(name, checkpoint)
    if checkpoint is not None:
        return planner.factory(checkpoint=checkpoint)
    if planner.needs_checkpoint:
        raise ValueError(f'planner {name!r} needs a checkpoint (--checkpoint PATH)')
    return planner.factory()


__all__ = ['PLANNERS', 'Planner', 'ConstantSpeedPlanner', 'Registered', 'checkpoint_or_shipped',
           'describe_planners', 'make_planner', 'registered', 'sees_ground_truth']
