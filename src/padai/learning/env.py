"""The learning environment (paper Sec. III.D): a `gymnasium.Env` over the simulator.

One step is one decision: the action (a normalised end condition in [-1, 1]^2, see
`padai.decision.primitives.EndConditions`) becomes a semantic motion primitive from the ego's
current Frenet state, which runs for `t_exec_s` under the safety interaction mechanism
(`execute`; the settings and the action mapping are `padai.decision.policy_io`'s). Rewards
follow the paper: a collision (or leaving the road) is penalised, a risky step (terminated by
the mechanism, or an infeasible primitive) earns nothing, a step that ran without termination
earns its progress along the route, and reaching the goal earns a bonus; the named terms are in
`info['reward_terms']` and sum to the reward. Goal, collision and off-road terminate; the
scenario's timeout truncates (so PPO can bootstrap).

    env = PadaiEnv(EnvConfig(scenario='t_intersection'))
    obs, info = env.reset(seed=0)                  # or options={'mode': 'late'}
    obs, reward, terminated, truncated, info = env.step(np.array([0.2, 0.0]))

Everything random comes from the gymnasium seed: `reset(seed=)` seeds `self.np_random`, which
draws the simulator's seed and the mode (uniformly over `EnvConfig.modes`) for each episode.
The config is a frozen, picklable dataclass, so vectorised or distributed runners (RLlib) can
build one environment per worker from it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from padai.decision.policy_io import (action_primitive, EnvConfig, FLOAT_BOUND, policy_observation,
                                      REWARD_TERMS, route_speed_limit_mps)
from padai.decision.primitives import EndConditions, Primitive
from padai.decision.safety import PrimitiveRunner, SafetyMechanism, SafetyVerdict
from padai.perception.observe import observation_shapes
from padai.perception.vectors import PolylineType
from padai.prediction.predictor import ConstantVelocityPredictor, Predictor
from padai.sim.simulator import Simulator, StepResult
from padai.types import Observation, Outcome
from padai.world.scenario import load_scenario, Scenario


def _space(shape: tuple[int, ...], dtype: type) -> spaces.Box:
    if dtype is np.bool_:
        return spaces.Box(0, 1, shape, dtype=np.bool_)
    if dtype is np.int64:
        return spaces.Box(0, int(max(PolylineType)), shape, dtype=np.int64)
    return spaces.Box(-FLOAT_BOUND, FLOAT_BOUND, shape, dtype=np.float32)


@dataclass(frozen=True)
class Execution:
    """What happened while one decision ran."""

    result: StepResult  # the last step
    steps: int
    risky: bool  # the primitive was refused or terminated by the mechanism
    fully_executed: bool  # ran for its whole T_exec without termination
    verdict: SafetyVerdict  # the verdict that terminated it (or the last safe one)
    reason: str  # '' or why it was not executed (infeasible, RSS)


def execute(sim: Simulator, obs: Observation, primitive: Primitive, t_exec_s: float,
            mechanism: SafetyMechanism | None) -> Execution:
    """Run `primitive` for t_exec_s under the mechanism (None: no safety mechanism)."""
    n_steps = max(1, int(round(t_exec_s / sim.scenario.dt_s)))
    runner = PrimitiveRunner(obs, primitive, mechanism, sim.scenario.ego)
    res = None
    for k in range(n_steps):
        res = sim.step(runner.trajectory)
        if res.outcome is not Outcome.RUNNING:
            break
        if k + 1 < n_steps:
            runner.update(res.observation)
    return Execution(res, k + 1, runner.risky, not runner.risky and k + 1 == n_steps,
                     runner.verdict, runner.reason)


@dataclass(frozen=True)
class _World:
    """One scenario of an environment: its simulators (one per sensor range), modes and the
    settings its actions and rewards are scaled by."""

    scenario: Scenario
    modes: tuple[str, ...]
    sims: tuple[Simulator, ...]
    speed_limit_mps: float
    end_conditions: EndConditions


def _world(name: str, config: EnvConfig) -> _World:
    scenario = load_scenario(name)
    modes = config.modes or scenario.mode_names
    unknown = [m for m in modes if m not in scenario.modes]
    if unknown:
        raise ValueError(f'modes: unknown in {scenario.name}: {", ".join(unknown)}')
    # One simulator per sensor range (the first: the scenario's own where none is given).
    sims = tuple(Simulator(scenario if r == scenario.sensor.range_m else
                           replace(scenario, sensor=replace(scenario.sensor, range_m=r)),
                           config.perception)
                 for r in config.sensor_ranges_m or (scenario.sensor.range_m,))
    limit = route_speed_limit_mps(sims[0].road)
    return _World(scenario, tuple(modes), sims, limit, EndConditions.of(scenario, limit))


class PadaiEnv(gym.Env):
    """One scenario as a gymnasium environment (see the module docstring), or several: with
    `EnvConfig.also_scenarios`, each reset draws one of them (uniformly, then its mode and
    sensor range), so that one policy trains on all; `scenario`, `sim`, `modes` and
    `end_conditions` are then the drawn one's."""

    metadata = {'render_modes': []}

    def __init__(self, config: EnvConfig = EnvConfig(), predictor: Predictor | None = None):
        self.config = config
        if config.modes and config.also_scenarios:
            raise ValueError('modes: modes belong to one scenario; not with several scenarios '
                             '(also_scenarios)')
        self.worlds = tuple(_world(name, config)
                            for name in (config.scenario, *config.also_scenarios))
        self.world, self.sim = self.worlds[0], self.worlds[0].sims[0]
        self.mechanism = (SafetyMechanism(predictor or ConstantVelocityPredictor(),
                                          config.safety) if config.use_safety else None)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {name: _space(shape, dtype)
             for name, (shape, dtype) in observation_shapes(config.observation).items()})
        self.episode_count = 0  # episodes started, for the curriculum
        self._obs: Observation | None = None

    @property
    def scenario(self) -> Scenario:
        return self.world.scenario

    @property
    def modes(self) -> tuple[str, ...]:
        return self.world.modes

    @property
    def sims(self) -> tuple[Simulator, ...]:
        return self.world.sims

    @property
    def speed_limit_mps(self) -> float:
        return self.world.speed_limit_mps

    @property
    def end_conditions(self) -> EndConditions:
        return self.world.end_conditions

    @property
    def last_observation(self) -> Observation:
        """What the ego perceived after the last reset or step (the simulator's view, before
        it is vectorised), e.g. for a scripted teacher (`padai.learning.teacher`)."""
        if self._obs is None:
            raise RuntimeError('call reset() before last_observation')
        return self._obs

    def curriculum_bias(self) -> float:
        """Arrival bias of the next episode: linear from the start value to 0."""
        c = self.config
        if c.curriculum_episodes == 0:
            return 0.0
        return c.curriculum_start_bias * max(0.0, 1.0 - self.episode_count / c.curriculum_episodes)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode. options: 'mode' (else drawn), 'sim_seed' (replay one simulator
        episode, e.g. one of `padai eval`), 'arrival_bias' (override the curriculum)."""
        super().reset(seed=seed)
        options = options or {}
        # Always the same draws, so the stream does not depend on the options; a scenario is
        # drawn only where there are several, a sensor range likewise, so that the stream of
        # a one-scenario, one-sensor run is the same as it was before either existed.
        sim_seed = int(self.np_random.integers(2 ** 31 - 1))
        world = self.worlds[0]
        if len(self.worlds) > 1:
            world = self.worlds[int(self.np_random.integers(len(self.worlds)))]
        mode = world.modes[int(self.np_random.integers(len(world.modes)))]
        mode = options.get('mode', mode)
        sim_seed = int(options.get('sim_seed', sim_seed))
        bias = float(options.get('arrival_bias', self.curriculum_bias()))
        self.world, self.sim = world, world.sims[0]
        if len(world.sims) > 1:
            self.sim = world.sims[int(self.np_random.integers(len(world.sims)))]
        self.episode_count += 1
        if self.mechanism is not None:
            self.mechanism.reset()
        self._obs = self.sim.reset(mode, sim_seed, arrival_bias=bias)
        return self._observe(), {'mode': mode, 'sim_seed': sim_seed, 'arrival_bias': bias,
                                 'scenario': world.scenario.name}

    def step(self, action: np.ndarray
             ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Run one primitive for t_exec_s; returns (observation, reward, terminated,
        truncated, info) with info['reward_terms'] the named terms of the reward."""
        if self._obs is None:
            raise RuntimeError('call reset() before step()')
        c, obs = self.config, self._obs
        prim = action_primitive(obs, action, self.end_conditions, c.smp)
        v_target, d_target = prim.v_target_mps, prim.d_target_m
        s_before, t_before = obs.ego.s_m, obs.t_s
        ex = execute(self.sim, obs, prim, c.t_exec_s, self.mechanism)
        res = ex.result
        self._obs = res.observation
        terms = dict.fromkeys(REWARD_TERMS, 0.0)
        if res.outcome is Outcome.COLLISION:
            terms['collision'] = c.reward.collision
        elif res.outcome is Outcome.OFFROAD:
            terms['offroad'] = c.reward.offroad
        else:
            if not ex.risky:
                gained = self._obs.ego.s_m - s_before
                terms['progress'] = (c.reward.progress_weight * gained
                                     / (self.speed_limit_mps * c.t_exec_s))
            if res.outcome is Outcome.SUCCESS:
                terms['goal'] = c.reward.goal
        terms['time'] = -c.reward.time_cost_per_s * (self._obs.t_s - t_before)
        reward = float(sum(terms.values()))
        terminated = res.outcome in (Outcome.SUCCESS, Outcome.COLLISION, Outcome.OFFROAD)
        truncated = res.outcome is Outcome.TIMEOUT
        info = {'reward_terms': terms, 'outcome': res.outcome.name.lower(),
                'reason': res.reason, 'risky': ex.risky, 'fully_executed': ex.fully_executed,
                'refusal': ex.reason, 'rss_rule': ex.verdict.rule, 'v_target_mps': v_target,
                'd_target_m': d_target, 'sim_steps': ex.steps, 't_s': self._obs.t_s}
        return self._observe(), reward, terminated, truncated, info

    def _observe(self) -> dict[str, np.ndarray]:
        n = self.config.observation.ego_history_steps + 1
        history = [st.ego for st in self.sim.record.steps[-n:]]
        return policy_observation(self._obs, history, self.config.observation)


def make_env(config: dict[str, Any] | None = None) -> PadaiEnv:
    """An environment from a plain dict of EnvConfig fields (an RLlib-style env creator)."""
    return PadaiEnv(EnvConfig(**(config or {})))
