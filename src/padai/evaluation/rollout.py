"""Closed-loop episodes: a planner drives the ego through a scenario; results are scored."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from padai.planners.base import Planner
from padai.planners.oracle import GroundTruthPlanner
from padai.sim.simulator import EpisodeRecord, Simulator
from padai.types import Outcome


def run_episode(sim: Simulator, planner: Planner, mode: str | None, seed: int,
                until_s: float | None = None,
                plan_times: list[float] | None = None) -> EpisodeRecord:
    """Run one episode to its end (or to simulation time `until_s`); returns its record.

    If `plan_times` is given, the wall time of each `planner.plan` call [s] is appended to it
    (for the full-information reference, `planners.oracle`, the ground truth's making too).
    """
    planner.reset(sim.scenario)
    obs = sim.reset(mode, seed)
    # Only the full-information reference is handed the ground truth (planners.oracle).
    truth = isinstance(planner, GroundTruthPlanner)
    while until_s is None or obs.t_s < until_s - 1e-9:
        t0 = time.perf_counter()
        traj = planner.plan_from_truth(sim.ground_truth(obs)) if truth else planner.plan(obs)
        if plan_times is not None:
            plan_times.append(time.perf_counter() - t0)
        res = sim.step(traj)
        obs = res.observation
        if res.outcome is not Outcome.RUNNING:
            break
    return sim.record


def mean_speed(record: EpisodeRecord) -> float:
    """Mean ego speed over an episode [m/s]."""
    return float(np.mean([st.ego.v_mps for st in record.steps]))


@dataclass(frozen=True)
class Summary:
    """Outcome shares over a set of episodes (the paper's Table II metrics)."""

    episodes: int
    success_rate: float
    collision_rate: float
    timeout_rate: float
    offroad_rate: float
    speed_mps: float  # mean speed of the successful episodes (nan if none)

    @staticmethod
    def of(records: list[EpisodeRecord]) -> 'Summary':
        return Summary.of_outcomes((r.outcome, mean_speed(r)) for r in records)

    @staticmethod
    def of_outcomes(runs: Iterable[tuple[Outcome, float]]) -> 'Summary':
        """From (outcome, mean ego speed [m/s]) per episode."""
        runs = list(runs)
        n = len(runs)
        counts = Counter(outcome for outcome, _ in runs)
        speeds = [v for outcome, v in runs if outcome is Outcome.SUCCESS]
        return Summary(n, counts[Outcome.SUCCESS] / n, counts[Outcome.COLLISION] / n,
                       counts[Outcome.TIMEOUT] / n, counts[Outcome.OFFROAD] / n,
                       float(np.mean(speeds)) if speeds else float('nan'))
