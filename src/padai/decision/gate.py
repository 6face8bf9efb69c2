"""The safety gate: the safety interaction mechanism in front of any planner's plans.

    gate = SafetyGate(ConstantVelocityPredictor())
    gate.reset(scenario)
    out = gate.step(observation, plan)       # every simulation step, with the newest plan
    out.trajectory                           # what the ego follows: the plan or its replacement

`SafetyMechanism` guards Pad-AI's own primitives; the gate offers the same check to a plan of any
origin (a trajectory with arbitrary time samples: EMP's, an outside stack's over ROS). At every
step it takes the newest plan and

- passes it on when it may be followed at all (`check_trajectory`, the simulator's own check:
  no teleport, no reversing, within the ego's limits) and, over the mechanism's horizon, is
  RSS-safe against the predicted motion of every observed agent (`SafetyMechanism.check`);
- otherwise replaces it by the RSS proper response (`safety.proper_response`, the mechanism's
  own), with the reason: no plan, a malformed plan, or the agent, rule and time of the first
  violation. The replacement is held (rebuilt only when it runs out) until a plan that is new
  (not the one refused) passes: a plan the gate refused is never followed later.
- When the situation is already dangerous (RSS is violated now, at the ego's present state, so
  no braking at RSS's b_min can restore it: an agent appeared close), the replacement brakes at
  the ego's limit instead, and one exception holds, the last resort: when, over
  `contact_horizon_s`, the predicted motion of the agents touches the braking ego but not the
  plan's, the plan is passed (with that reason). RSS assumes the other brakes too; the hidden
  cars of these scenarios need not, and braking in the oncoming lane can turn an overtake that
  would have finished into a head-on collision.

The gate passes nothing it did not check at this step: a plan that keeps coming (an outside
planner at 1 Hz, a primitive) is checked again at every step against fresh predictions, as the
mechanism checks a running primitive. It sees what the ego sees: an agent that appears inside the
ego's stopping distance is seen too late by the gate as by any planner (docs/safety_gate.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from padai.decision.safety import (ConflictZone, proper_response, SafetyConfig, SafetyMechanism,
                                   SafetyVerdict)
from padai.decision.trajectory import check_trajectory, step_reach_m, Trajectory
from padai.prediction.predictor import Prediction, Predictor
from padai.types import Observation
from padai.world.geometry import box_corners, pairwise_overlap
from padai.world.scenario import Scenario

# A held replacement is rebuilt from the ego's state when less than this is left of it [s].
_REBUILD_LEFT_S = 0.5


def first_contact_s(traj: Trajectory, preds: list[Prediction], t0_s: float, horizon_s: float,
                    dt_s: float, length_m: float, width_m: float) -> float:
    """The first time after `t0_s` [s, relative] at which the ego following `traj` touches an
    agent moving as predicted (continued at its last speed and heading past the prediction's
    end), within `horizon_s`; inf when it does not."""
    taus = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)
    ego = np.array([traj.sample(t0_s + float(t))[:3] for t in taus])  # [T, 3]: x, y, yaw
    ego_boxes = box_corners(ego[:, 0], ego[:, 1], ego[:, 2], length_m, width_m)  # [T, 4, 2]
    first = np.inf
    for p in preds:
        k = np.minimum(np.searchsorted(p.t_s, t0_s + taus - 1e-9), len(p.t_s) - 1)
        beyond = np.maximum(t0_s + taus - p.t_s[k], 0.0)  # past the prediction's end [s]
        x = p.x_m[k] + np.cos(p.yaw_rad[k]) * p.v_mps[k] * beyond
        y = p.y_m[k] + np.sin(p.yaw_rad[k]) * p.v_mps[k] * beyond
        # Only the instants whose bounding circles meet need the separating-axis test.
        reach = 0.5 * (np.hypot(length_m, width_m) + np.hypot(p.length_m, p.width_m))
        near = np.flatnonzero(np.hypot(x - ego[:, 0], y - ego[:, 1]) <= reach)
        if not len(near) or taus[near[0]] >= first:
            continue
        boxes = box_corners(x[near], y[near], p.yaw_rad[k][near], p.length_m, p.width_m)
        touch = near[pairwise_overlap(ego_boxes[near], boxes)]
        if len(touch):
            first = min(first, float(taus[touch[0]]))
    return first


@dataclass(frozen=True)
class GateVerdict:
    """What the gate did at one step."""

    passed: bool  # the plan goes on to the ego (else the replacement does)
    reason: str = ''  # '' when passed; why it was replaced (no plan, malformed, RSS)
    safety: SafetyVerdict = SafetyVerdict(True)  # the RSS check (agent, rule, time), if it ran
    checked: bool = False  # the plan went through the RSS check at this step
    replaced_since_s: float | None = None  # when the running replacement began [s]


@dataclass(frozen=True)
class GateStep:
    trajectory: Trajectory  # what the ego follows from now
    verdict: GateVerdict


class SafetyGate:
    """Passes a plan on, or the RSS proper response with the reason (the module docstring)."""

    def __init__(self, predictor: Predictor, config: SafetyConfig = SafetyConfig(),
                 contact_horizon_s: float = 3.0):
        self.mechanism = SafetyMechanism(predictor, config)
        self.contact_horizon_s = contact_horizon_s  # the last resort's look ahead [s]
        self.scenario: Scenario | None = None
        self.replacement: Trajectory | None = None  # the proper response held now
        self.replacement_decel = 0.0  # its deceleration [m/s^2]
        self.replaced_since_s: float | None = None
        self.refused: Trajectory | None = None  # the newest plan refused (never followed later)
        self._zones: tuple[Observation | None, tuple[ConflictZone, ...]] = (None, ())

    def reset(self, scenario: Scenario) -> None:
        """Forget the previous episode."""
        self.scenario = scenario
        self.replacement = self.replaced_since_s = self.refused = None
        self.replacement_decel = 0.0

    @property
    def decel_mps2(self) -> float:
        """The proper response's deceleration: RSS's b_min, as the mechanism's."""
        return self.mechanism.params.brake_min_mps2

    def step(self, obs: Observation, plan: Trajectory | None,
             missing: str = 'no plan') -> GateStep:
        """Gate the newest plan (None: there is none, for the reason `missing`) at `obs`."""
        if self.scenario is None:
            raise RuntimeError('SafetyGate.step before reset(scenario)')
        if plan is None:
            return self._replace(obs, missing)
        if plan is self.refused:
            return self._replace(obs, 'held: the plan was refused and no new one came')
        why = self.problem(plan, obs)
        if why is not None:
            self.refused = plan
            return self._replace(obs, f'malformed plan: {why}')
        ego = self.scenario.ego
        verdict = self.mechanism.check(plan, obs, ego.length_m, ego.width_m)
        why = ''
        if not verdict.safe:
            why = (f'RSS {verdict.rule} with agent {verdict.agent_id} at '
                   f'+{verdict.t_s - obs.t_s:.1f} s')
            decel = self._response_decel(obs, verdict)
            kept = (self._last_resort(obs, plan, decel)
                    if decel > self.decel_mps2 else None)
            if kept is None:
                self.refused = plan
                if decel > self.decel_mps2:
                    why += f' (emergency braking at {decel:g} m/s^2)'
                return self._replace(obs, why, verdict, decel)
            why = f'{why}, but {kept}'
        self.replacement = self.replaced_since_s = None
        self.replacement_decel = 0.0
        return GateStep(plan, GateVerdict(True, why, verdict, checked=True))

    def _response_decel(self, obs: Observation, verdict: SafetyVerdict) -> float:
        """The replacement's deceleration [m/s^2]: RSS's b_min, or the ego's brake limit when
        the plan's `verdict` found the violation now (every plan starts at the ego's state, so
        no braking at b_min can restore RSS: the situation is already dangerous)."""
        if verdict.t_s is not None and verdict.t_s <= obs.t_s + 1e-9:
            return max(self.decel_mps2, self.scenario.ego.limits.brake_max_mps2)
        return self.decel_mps2

    def _last_resort(self, obs: Observation, plan: Trajectory, decel_mps2: float) -> str | None:
        """Why the unsafe `plan` is kept rather than braking at `decel_mps2` (the module
        docstring), or None."""
        ego, cfg = self.scenario.ego, self.mechanism.config
        zones = self._conflict_zones(obs)
        preds = self.mechanism.predictor.predict(obs.agents, obs.t_s, cfg.horizon_s, cfg.dt_s,
                                                 observation=obs)
        brake, keep = (first_contact_s(traj, preds, obs.t_s, self.contact_horizon_s, cfg.dt_s,
                                       ego.length_m, ego.width_m)
                       for traj in (proper_response(obs, decel_mps2, zones=zones,
                                                    limits=ego.limits), plan))
        if math.isinf(keep) and not math.isinf(brake):
            return (f'braking cannot restore it and would touch an agent at +{brake:.1f} s, '
                    f'the plan does not')
        return None

    def _conflict_zones(self, obs: Observation) -> tuple[ConflictZone, ...]:
        """`SafetyMechanism.conflict_zones` at `obs`, computed once per observation (an
        emergency step asks for them twice: the last resort, then the replacement)."""
        seen, zones = self._zones
        if seen is not obs:
            ego = self.scenario.ego
            zones = self.mechanism.conflict_zones(obs, ego.length_m, ego.width_m)
            self._zones = (obs, zones)
        return zones

    def problem(self, plan: Trajectory, obs: Observation) -> str | None:
        """Why the ego could not follow `plan` from now (the simulator's check), or None."""
        ego, sc = obs.ego, self.scenario
        limits = sc.ego.limits
        return check_trajectory(plan, obs.t_s, sc.dt_s, np.array([ego.x_m, ego.y_m]), limits,
                                reach_m=step_reach_m(ego.v_mps, sc.dt_s, limits))

    def _response(self, obs: Observation, decel_mps2: float) -> Trajectory:
        """The proper response at `decel_mps2`, never stopping inside a conflict zone
        (`safety.response_plan`); where its settling lateral motion is more than the ego may
        follow (`problem`: at a crawl its heading turns faster than the curvature limit
        allows), the same motion in lane at the ego's lateral offset, which is what the
        simulator itself does with a plan it refuses."""
        ego = self.scenario.ego
        zones = self._conflict_zones(obs)
        response = proper_response(obs, decel_mps2, zones=zones, limits=ego.limits)
        if self.problem(response, obs) is None:
            return response
        return proper_response(obs, decel_mps2, zones=zones, limits=ego.limits, in_lane=True)

    def _replace(self, obs: Observation, reason: str, verdict: SafetyVerdict | None = None,
                 decel_mps2: float | None = None) -> GateStep:
        """Follow the proper response: the one held, rebuilt from the ego's state when it runs
        out or when a harder braking is asked for (`decel_mps2`, default b_min)."""
        decel = max(decel_mps2 or self.decel_mps2, self.replacement_decel)
        held = self.replacement
        if (held is None or held.t_s[-1] - obs.t_s < _REBUILD_LEFT_S
                or decel > self.replacement_decel):
            self.replacement, self.replacement_decel = self._response(obs, decel), decel
        if self.replaced_since_s is None:
            self.replaced_since_s = obs.t_s
        return GateStep(self.replacement, GateVerdict(
            False, reason, verdict or SafetyVerdict(True), verdict is not None,
            self.replaced_since_s))
