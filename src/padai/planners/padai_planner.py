"""The Pad-AI planner: the trained policy's decision loop behind the `Planner` interface.

    planner = PadaiPlanner('runs/overtake/best.pt')           # backend='onnx', CV predictor
    padai eval --scenario overtake --planner padai --checkpoint runs/overtake/best.pt

It runs exactly what `PadaiEnv` trained it on, with the settings rebuilt from the checkpoint's
`EnvConfig` (observation layout, T_exec, motion primitives, safety mechanism):

- every T_exec (`round(t_exec_s / dt)` plan calls; the harness calls `plan` every simulation
  step) it decides: the observation (`env.policy_observation`, from its own history of the ego
  states it was given, the same states the environment takes from the simulator's record), the
  policy's mean action on it (normalised with the checkpoint's statistics; the deterministic
  evaluation), the end conditions (`EndConditions`, up to the route's speed limit), the
  primitive from the ego's current Frenet state (`env.action_primitive`), and its check by the
  safety interaction mechanism (`safety.PrimitiveRunner`, which also turns an infeasible
  primitive into the proper response);
- at every call in between it re-checks the running primitive against fresh predictions and,
  once it stops satisfying RSS, follows the proper response until the next decision.

`PadaiEnv.step` runs the same `PrimitiveRunner` through `safety.execute`, so a planner episode
is the environment's episode with the same policy (tested, outcome by outcome).

Backends: 'onnx' (default) runs the graph `padai export` wrote next to the checkpoint (same
name, .onnx) in onnxruntime on one thread; without it (or when it is stale) the policy is
exported on the fly into a temporary folder, and without onnxruntime it runs in torch, with a
warning either way (`policy_export.load_policy`). 'torch' runs the checkpoint's modules.

Predictor of the mechanism: 'constant_velocity' (as in training), 'learned' (the learned
predictor's checkpoint `models/predictor.pt`, falling back to constant velocity with a warning
while there is none) or a path to such a checkpoint.
"""

from __future__ import annotations

import time
import warnings
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from padai.config import ConfigError
from padai.onnx_policy import fresh_onnx_policy
from padai.decision.policy_io import (action_primitive, env_config_of, EnvConfig,
                                      policy_observation, route_speed_limit_mps)
from padai.decision.primitives import EndConditions, Primitive
from padai.decision.safety import PrimitiveRunner, SafetyMechanism
from padai.decision.trajectory import Trajectory
from padai.perception.observe import observation_shapes
from padai.perception.sensor import PerceptionConfig
from padai.planners.base import StepSummary
from padai.prediction.predictor import ConstantVelocityPredictor, Predictor
from padai.shipped import models_dir, shipped_predictor
from padai.types import EgoState, Observation
from padai.world.scenario import Scenario


def make_predictor(spec: str | Predictor) -> Predictor:
    """'constant_velocity', 'learned' (the shipped one, `padai.shipped.shipped_predictor`;
    constant velocity with a warning while there is none), the path of a learned-predictor
    checkpoint, or a predictor."""
    if not isinstance(spec, str):
        return spec
    if spec == 'constant_velocity':
        return ConstantVelocityPredictor()
    if spec == 'learned':
        path = shipped_predictor()
        if path is None:
            warnings.warn(f'no learned predictor in {models_dir()} (padai train-predictor '
                          f'writes it); using constant velocity', stacklevel=3)
            return ConstantVelocityPredictor()
    else:
        path = Path(spec)
        if not path.exists():
            raise ValueError(f'predictor: expected constant_velocity, learned or a checkpoint '
                             f'path, got {spec!r} (no such file)')
    from padai.prediction.learned import LearnedPredictor
    return LearnedPredictor.load(path)


@dataclass(frozen=True)
class Decision:
    """One decision of the planner (the content of a `padai_msgs/Decision`)."""

    t_s: float  # simulation time [s]
    action: np.ndarray  # [2] the policy's mean action in (-1, 1)
    value: float  # the critic's value of the observation
    v_target_mps: float  # end condition v_xe [m/s]
    d_target_m: float  # end condition d_ye [m]
    infeasible: str | None  # why the primitive is not dynamically feasible, or None
    safe: bool  # the primitive passed the mechanism's first check (and was feasible)
    policy_s: float  # wall time of the policy call [s]
    compute_s: float  # wall time of the whole decision: observation, policy, primitive, check


class PadaiPlanner:
    """The trained Pad-AI policy under the safety mechanism (see the module docstring)."""

    name = 'padai'

    def __init__(self, checkpoint: str, predictor: str | Predictor = 'constant_velocity',
                 backend: str = 'onnx'):
        path = Path(checkpoint)
        if not path.is_file():
            raise ValueError(f'{path}: no such checkpoint')
        # A fresh ONNX graph beside the checkpoint carries what is needed: no torch at all.
        fresh = fresh_onnx_policy(path) if backend == 'onnx' else None
        if fresh is not None:
            policy, ckpt = fresh
        else:  # torch only now, so that registering the planner costs the others nothing
            from padai.model.checkpoint import check_policy, load_checkpoint

            ckpt = load_checkpoint(path)
            check_policy(ckpt, path)
        self.checkpoint = path
        self.config: EnvConfig = env_config_of(ckpt, path)
        # The policy sees what its env settings observe: the same keys of the same shapes.
        want = {k: list(shape) for k, (shape, _) in
                observation_shapes(self.config.observation).items()}
        got = {k: list(v) for k, v in ckpt['obs_shapes'].items()}
        for key in sorted(set(want) | set(got)):
            if want.get(key) != got.get(key):
                raise ConfigError(f'{path}: obs_shapes.{key}: expected {want.get(key)} (what its '
                                  f'env.observation settings observe), got {got.get(key)}')
        if self.config.perception != PerceptionConfig():
            warnings.warn(f'{path}: trained with perception settings {self.config.perception}; '
                          f'the observation matches training only on a simulator with them',
                          stacklevel=2)
        if fresh is None:
            from padai.model.export import load_policy

            policy = load_policy(path, backend, ckpt)
        self.policy = policy
        self.backend = self.policy.backend  # what runs (a fallback may differ from the ask)
        self.predictor = make_predictor(predictor)
        self.mechanism = (SafetyMechanism(self.predictor, self.config.safety)
                          if self.config.use_safety else None)
        self.decisions: list[Decision] = []  # this episode's, in order
        self.runner: PrimitiveRunner | None = None  # the primitive running now
        self.last_input: dict[str, np.ndarray] | None = None  # the last decision's observation
        self._history: deque[EgoState] = deque(
            maxlen=self.config.observation.ego_history_steps + 1)
        self._end: EndConditions | None = None
        self._every_s = 0.0
        self._next_s = 0.0
        self._proposal: tuple | None = None  # `propose`'s work for the next `plan`

    def reset(self, scenario: Scenario) -> None:
        """Forget the previous episode."""
        made_for = (self.config.scenario, *self.config.also_scenarios)
        if scenario.name not in made_for and scenario.file not in made_for:
            warnings.warn(f'{self.checkpoint}: trained on {self.config.scenario}, planning in '
                          f'{scenario.name}', stacklevel=2)
        self.decisions = []
        self.runner = self.last_input = self._proposal = None
        if self.mechanism is not None:
            self.mechanism.reset()
        self._history.clear()
        self._end = None
        n_steps = max(1, int(round(self.config.t_exec_s / scenario.dt_s)))
        self._every_s = n_steps * scenario.dt_s

    def plan(self, observation: Observation) -> Trajectory:
        """The trajectory to follow from now: a new decision every T_exec, otherwise the running
        primitive re-checked (or the proper response it was replaced by)."""
        obs = observation
        self._remember(obs.ego)
        if self._due(obs):
            proposal = self._proposal
            if proposal is None or proposal[0] is not obs:
                proposal = self._propose(obs)
            self._decide(obs, *proposal[1:])
            self._next_s = round(obs.t_s + self._every_s, 9)
            return self.runner.trajectory
        return self.runner.update(obs)

    def propose(self, observation: Observation) -> None:
        """Where `plan(observation)` will decide, do now the part of its decision that needs no
        prediction (the observation, the policy call and the primitive), so that `plan` on the
        very same object only adds the safety check. A ROS node calls it while the prediction
        node is still predicting; `plan` gives the same trajectory either way (tested)."""
        self._remember(observation.ego)
        self._proposal = self._propose(observation) if self._due(observation) else None

    def _remember(self, ego: EgoState) -> None:
        if self._history and self._history[-1].t_s >= ego.t_s - 1e-9:
            self._history.pop()  # the same instant again: keep the newer state
        self._history.append(ego)

    def _due(self, obs: Observation) -> bool:
        return self.runner is None or obs.t_s >= self._next_s - 1e-6

    def summary(self, trajectory: Trajectory) -> StepSummary:
        """The running decision: its end conditions, the mechanism's verdict on it, and the
        primitive the policy proposed (the one candidate) with that verdict."""
        if self.runner is None:
            return StepSummary(float(trajectory.v_mps[-1]), 0.0, None, False, '')
        last, run = self.decisions[-1], self.runner
        safe = None if self.mechanism is None else bool(run.verdict.safe)
        return StepSummary(float(last.v_target_mps), float(last.d_target_m), safe,
                           bool(run.risky), run.reason, ((run.proposed, not run.risky),))

    def _propose(self, obs: Observation) -> tuple:
        """(obs, the policy's input and outputs, the primitive, policy and total wall time [s])
        of a decision on `obs`, before the safety check."""
        t0 = time.perf_counter()
        if self._end is None:
            self._end = EndConditions.of(obs.scenario, route_speed_limit_mps(obs.road))
        x = policy_observation(obs, self._history, self.config.observation)
        t1 = time.perf_counter()
        mean, value = self.policy({k: v[None] for k, v in x.items()})
        policy_s = time.perf_counter() - t1
        action = np.asarray(mean[0], dtype=np.float64)
        prim = action_primitive(obs, action, self._end, self.config.smp)
        return obs, x, action, float(value[0]), prim, policy_s, time.perf_counter() - t0

    def _decide(self, obs: Observation, x: dict, action: np.ndarray, value: float,
                prim: Primitive, policy_s: float, proposed_s: float) -> None:
        t0 = time.perf_counter()
        self.last_input, self._proposal = x, None
        self.runner = PrimitiveRunner(obs, prim, self.mechanism, obs.scenario.ego)
        self.decisions.append(Decision(
            obs.t_s, action, value, prim.v_target_mps, prim.d_target_m,
            prim.infeasible, not self.runner.risky, policy_s,
            proposed_s + time.perf_counter() - t0))
