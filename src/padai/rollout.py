"""Closed-loop episodes: a planner drives the ego through a scenario; results are scored."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from padai.planners.base import Planner
from padai.sim import EpisodeRecord, Outcome, Simulator


def run_episode(sim: Simulator, planner: Planner, mode: str | None, seed: int,
                until_s: float | None = None) -> EpisodeRecord:
    """Run one episode to its end (or to simulation time `until_s`); returns its record."""
    planner.reset(sim.scenario)
    obs = sim.reset(mode, seed)
    while until_s is None or obs.t_s < until_s - 1e-9:
        res = sim.step(planner.plan(obs))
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
        n = len(records)
        counts = Counter(r.outcome for r in records)
        speeds = [mean_speed(r) for r in records if r.outcome is Outcome.SUCCESS]
        return Summary(n, counts[Outcome.SUCCESS] / n, counts[Outcome.COLLISION] / n,
                       counts[Outcome.TIMEOUT] / n, counts[Outcome.OFFROAD] / n,
                       float(np.mean(speeds)) if speeds else float('nan'))
