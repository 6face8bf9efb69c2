"""How a trained policy meets the world, the same in training and deployment: the settings it
carries (`EnvConfig`: observation, decision period T_exec, primitives, safety mechanism, reward,
perception), its input (`policy_observation`) and what its action stands for
(`action_primitive`, up to `route_speed_limit_mps`).

`padai.learning.env.PadaiEnv` trains on these and `padai.planners.padai_planner.PadaiPlanner`
deploys with them, so the deployed planner never imports the training environment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from padai.config import ConfigError, from_plain, quote
from padai.decision.primitives import EndConditions, frenet_state, generate, Primitive, SmpConfig
from padai.decision.safety import SafetyConfig
from padai.perception.observe import observe
from padai.perception.sensor import PerceptionConfig
from padai.perception.vectors import ObservationConfig
from padai.types import EgoState, Observation
from padai.world.road import RoadMap

REWARD_TERMS = ('collision', 'offroad', 'progress', 'goal', 'time')


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms (paper Sec. III.D)."""

    collision: float = -10.0
    """Reward of a step that ends in a collision."""
    offroad: float = -10.0
    """Reward of a step that ends off the drivable area."""
    progress_weight: float = 1.0
    """Weight of the progress of a step that was not risky: route metres gained divided by
    (route speed limit * t_exec_s), so 1 is a full step at the limit."""
    goal: float = 10.0
    """Bonus for reaching the goal."""
    time_cost_per_s: float = 0.0
    """Cost of each second of driving, charged on every step (0: none, the paper's reward).
    Without it a creeping policy earns the same total progress as a fast one (only the
    discount tells them apart), which is what the overtake policy learned; 0.1 makes a step
    at a third of the limit (following the truck) net 0.23 and creeping net negative."""


@dataclass(frozen=True)
class EnvConfig:
    """Settings of the environment."""

    scenario: str = 't_intersection'
    """A shipped scenario's name or a scenario YAML path."""
    modes: tuple[str, ...] = ()
    """Modes drawn from (uniformly) at reset when none is given; empty: all of the scenario's."""
    t_exec_s: float = 1.0
    """How long each primitive runs before the next decision [s] (paper ablation: 0.1 to 2)."""
    use_safety: bool = True
    """Run primitives under the safety interaction mechanism (False: ablation, none)."""
    safety: SafetyConfig = SafetyConfig()
    """Mechanism settings, RSS preset included (`safety.rss_preset`)."""
    reward: RewardConfig = RewardConfig()
    """Reward terms."""
    observation: ObservationConfig = ObservationConfig()
    """Observation layout, representation (vector or grid) and ablation switches."""
    smp: SmpConfig = SmpConfig()
    """Motion primitive settings."""
    perception: PerceptionConfig = PerceptionConfig()
    """The ego's perception: observed history, memory, visible-region approximation."""
    curriculum_start_bias: float = 0.0
    """Arrival bias of the first episode, in [0, 1] (see `Simulator.reset`)."""
    curriculum_episodes: int = 0
    """Episodes over which the bias falls linearly to 0 (per environment instance)."""
    sensor_ranges_m: tuple[float, ...] = ()
    """Sensor ranges drawn from (uniformly) at reset, one simulator each: training across
    sensors (docs/variants.md); empty: the scenario's own range only."""
    also_scenarios: tuple[str, ...] = ()
    """Further scenarios the policy is made for besides `scenario`: the learning environment
    draws one of all of them at each reset (one policy trained on several scenarios), and the
    planner does not warn in them (a student distilled from several scenarios' policies,
    `padai distill`)."""

    def __post_init__(self):
        if not 0.0 <= self.curriculum_start_bias <= 1.0:
            raise ValueError(f'curriculum_start_bias: expected a value in [0, 1], got '
                             f'{self.curriculum_start_bias}')
        if self.curriculum_episodes < 0:
            raise ValueError(f'curriculum_episodes: expected >= 0, got '
                             f'{self.curriculum_episodes}')
        if any(not 0.0 < r <= 1000.0 for r in self.sensor_ranges_m):
            raise ValueError(f'sensor_ranges_m: expected ranges in (0, 1000] m, got '
                             f'{self.sensor_ranges_m}')
        if not 0.0 < self.t_exec_s <= self.smp.horizon_s:
            raise ValueError(f't_exec_s: expected a value in (0, {self.smp.horizon_s}] (the '
                             f'primitive horizon), got {self.t_exec_s}')


FLOAT_BOUND = 1e4  # float observations are clipped to +-this (never reached in practice)


def policy_observation(obs: Observation, ego_history: Sequence[EgoState],
                       cfg: ObservationConfig) -> dict[str, np.ndarray]:
    """The policy's input: `observe` with float features clipped to +-FLOAT_BOUND. One function
    for PadaiEnv and the Pad-AI planner, so that deployment sees what training saw.

    ego_history: the ego's states at the simulation step, oldest first, ending at `obs.ego`
    (at least the last `cfg.ego_history_steps + 1` of them).
    """
    out = observe(obs, ego_history, cfg)
    for value in out.values():
        if value.dtype == np.float32:
            np.clip(value, -FLOAT_BOUND, FLOAT_BOUND, out=value)
    return out


def route_speed_limit_mps(road: RoadMap) -> float:
    """The highest speed limit along the ego route [m/s]: the top of the action's speed range
    (`EndConditions.of`)."""
    return max(road.lanes[i].speed_limit_mps for i in road.ego_route)


def action_primitive(obs: Observation, action: np.ndarray, end_conditions: EndConditions,
                     smp: SmpConfig) -> Primitive:
    """The primitive an action [2] in [-1, 1] (clipped) stands for, from the ego's current
    Frenet state on its route."""
    v_target, d_target = end_conditions.from_action(action)
    path = obs.road.route_path
    return generate(frenet_state(obs.ego, path), v_target, d_target, path, obs.t_s,
                    obs.scenario.ego.limits, smp)


def env_config_of(ckpt: dict, file: str | Path = 'checkpoint') -> EnvConfig:
    """The EnvConfig a checkpoint was trained with. Checkpoints written before the perception
    settings had one owner call them `sim` (same fields). ConfigError naming `file` and the
    field where its `env` is missing or holds no EnvConfig."""
    data = ckpt.get('env')
    if not isinstance(data, dict):
        what = 'missing' if data is None else f'expected a mapping, got {quote(data)}'
        raise ConfigError(f'{file}: env: {what} (the environment settings it was trained with)')
    data = dict(data)
    if 'sim' in data:
        data['perception'] = data.pop('sim')
    try:
        return from_plain(EnvConfig, data, 'env')
    except ValueError as err:
        raise ConfigError(f'{file}: {err}') from None
