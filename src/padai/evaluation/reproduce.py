"""Re-run recorded evaluations and compare them episode by episode.

    padai reproduce results/baselines/*.json [--workers N]

Every results file of `padai eval` holds what made it (scenario, planner, checkpoint, episodes,
base seed) and every episode's outcome, steps and mean speed. This runs the same evaluation
again and reports each episode whose mode, seed, outcome, reason, step count or refused steps
differ, or whose mean speed differs by more than `SPEED_TOL_MPS`; plan times are never
compared. It is how a change that must not alter what is simulated shows that it did not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from padai.evaluation.evaluate import EvalConfig, evaluate, load_results
from padai.world.scenario import SCENARIO_DIR

SPEED_TOL_MPS = 1e-9
EXACT_KEYS = ('mode', 'seed', 'outcome', 'reason', 'steps', 'refused_steps')


@dataclass(frozen=True)
class Comparison:
    """One recorded file against its re-run."""

    path: Path
    episodes: int
    differences: tuple[str, ...]  # one line per differing episode field, empty when equal


def recorded_scenario(results: dict) -> str:
    """The scenario file that made `results`: the recorded path where it exists, else the
    shipped file at the same place under a `scenarios/` folder (the recorded path may be
    another checkout's: `.../scenarios/v1/crossroad.yaml` is the shipped `v1/crossroad`)."""
    path = Path(results['scenario_file'])
    if path.is_file():
        return str(path)
    parts = path.parts
    if 'scenarios' in parts:
        tail = Path(*parts[len(parts) - parts[::-1].index('scenarios'):])
        if (SCENARIO_DIR / tail).is_file():
            return str(SCENARIO_DIR / tail)
    raise ValueError(f'{results["scenario_file"]}: no such scenario file here')


def recorded_config(results: dict, workers: int = 1) -> EvalConfig:
    """The evaluation that made `results`."""
    return EvalConfig(recorded_scenario(results), results['planner'], results['checkpoint'],
                      results['episodes'], results['seed'], workers,
                      bool(results.get('gate', False)))


def compare_runs(recorded: list[dict], rerun: list[dict]) -> list[str]:
    """Lines naming each episode field that differs between two `runs` lists."""
    if len(recorded) != len(rerun):
        return [f'{len(recorded)} episodes recorded, {len(rerun)} re-run']
    out = []
    for old, new in zip(recorded, rerun):
        for key in EXACT_KEYS:
            if old.get(key) != new.get(key):
                out.append(f'episode {old["index"]}: {key} {old.get(key)!r} -> {new.get(key)!r}')
        a, b = old['mean_speed_mps'], new['mean_speed_mps']
        if not (a == b or (a is not None and b is not None and math.isclose(
                a, b, rel_tol=0.0, abs_tol=SPEED_TOL_MPS))):
            out.append(f'episode {old["index"]}: mean_speed_mps {a!r} -> {b!r}')
    return out


def reproduce(path: Path, workers: int = 1) -> Comparison:
    """Re-run the evaluation recorded in `path` and compare it with the record."""
    recorded = load_results(path)
    rerun = evaluate(recorded_config(recorded, workers))
    return Comparison(Path(path), len(recorded['runs']),
                      tuple(compare_runs(recorded['runs'], rerun['runs'])))
