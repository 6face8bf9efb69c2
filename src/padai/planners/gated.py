"""Any planner behind the safety gate (`padai.decision.gate`): `padai eval --gate`.

    planner = GatedPlanner(make_planner('emp'))          # its name: 'emp' (results: gate true)

Every step the inner planner plans as it would alone (it is not told about the gate) and the gate
passes its plan on or replaces it by the proper response. `steps` keeps what the gate did at
each step of the episode (the results' replaced steps and replacements); `summary` describes the
step as the inner planner's own summary would, with the gate's verdict on it.
"""

from __future__ import annotations

import time
from dataclasses import replace

from padai.decision.gate import GateVerdict, SafetyGate
from padai.decision.trajectory import Trajectory
from padai.planners.base import Planner, StepSummary, summarize
from padai.prediction.predictor import ConstantVelocityPredictor, Predictor
from padai.types import Observation
from padai.world.scenario import Scenario


class GatedPlanner:
    """`inner`'s plans through a `SafetyGate` (constant-velocity predictions by default, as the
    prediction node's)."""

    def __init__(self, inner: Planner, predictor: Predictor | None = None, **gate_options):
        self.inner = inner
        self.name = inner.name
        self.gate = SafetyGate(predictor or ConstantVelocityPredictor(), **gate_options)
        self.verdicts: list[GateVerdict] = []  # this episode's, one per step
        self.gate_s: list[float] = []  # wall time of the gate at each step [s] (make bench)
        self._plan: Trajectory | None = None  # the inner planner's newest plan

    def reset(self, scenario: Scenario) -> None:
        self.inner.reset(scenario)
        self.gate.reset(scenario)
        self.verdicts, self.gate_s = [], []

    def plan(self, observation: Observation) -> Trajectory:
        self._plan = self.inner.plan(observation)
        t0 = time.perf_counter()
        out = self.gate.step(observation, self._plan)
        self.gate_s.append(time.perf_counter() - t0)
        self.verdicts.append(out.verdict)
        return out.trajectory

    def summary(self, trajectory: Trajectory) -> StepSummary:
        """The inner planner's summary of its own plan; when the gate replaced it, marked risky
        with the gate's reason."""
        own = summarize(self.inner, self._plan if self._plan is not None else trajectory)
        verdict = self.verdicts[-1] if self.verdicts else None
        if verdict is None:
            return own
        if verdict.passed:
            return replace(own, safe=True)
        return replace(own, safe=False, risky=True, trigger=f'gate: {verdict.reason}')
