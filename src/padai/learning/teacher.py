"""Kick-starting PPO from a scripted teacher: behaviour cloning before the first update.

Why: in the overtake, PPO from scratch (or from a truck follower) settles on following the truck
at 5 m/s (models/overtake/TRAINING.md). Overtaking pays only after a sequence the mechanism
punishes when it is half done: fall back to see past the truck, move out, commit, return; a
random pull-out gets terminated by RSS (zero reward, braking), and one that meets an oncoming car
can stop the ego in the opposing lane until the timeout. So exploration never finds the payoff.
A teacher that does the sequence gives the policy a starting point; PPO then keeps what pays
under the same reward and mechanism, and unlearns the teacher's mistakes.

The teacher sees only what the policy sees (the perceived `Observation`), and its actions are
end conditions (v_xe, d_ye) like the policy's. Demonstrations are collected with the teacher's
action perturbed by Gaussian noise (states off the teacher's own path get labels, as in DART),
labelled with the clean action. The actor's mean is fitted to the labels and the critic to the
discounted returns of the demonstrations, so the first PPO advantages are not noise; the
action's log-std is then set to `PretrainConfig.logstd` for fine-tuning.

    pre = PretrainConfig(teacher='overtake', episodes=300)
    scalars = kickstart(agent, partial(PadaiEnv, env_cfg), pre, seed=1, gamma=0.99)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
import torch

from padai.decision.policy_io import EnvConfig, route_speed_limit_mps
from padai.decision.primitives import frenet_state, generate, SmpConfig
from padai.decision.safety import PrimitiveRunner, SafetyConfig, SafetyMechanism
from padai.learning.env import PadaiEnv
from padai.learning.ppo import stack_obs
from padai.model import ActorCritic, obs_to_torch
from padai.prediction.predictor import ConstantVelocityPredictor
from padai.types import Observation


@dataclass(frozen=True)
class OvertakeTeacher:
    """Probe, commit, return (the overtake): keep a gap behind the truck with the ego nudged out
    by `probe_offset_m` (it sees the opposing lane past the truck from there); commit when the
    opposing lane is seen clear for `clear_m` and the gap is about right; return once past.
    Tuned with a handful of seeds per mode; it still gets stuck now and then (an oncoming car
    that appears after the commit), which is what PPO is for."""

    gap_m: float = 18.0
    """Bumper gap kept behind the truck while probing [m]."""
    gap_band_m: float = 6.0
    """Commit only with the gap within gap_m +- this [m]."""
    clear_m: float = 95.0
    """Opposing lane seen free of hidden space and cars this far ahead to commit [m]."""
    probe_offset_m: float = 0.8
    """Lateral offset while probing [m] (the ego stays inside its lane)."""
    return_margin_m: float = 11.0
    """Return to the own lane once this far ahead of the truck's centre [m]."""
    sample_m: float = 2.0
    """Spacing of the visibility samples along the opposing lane [m]."""
    gain: float = 0.5
    """Speed correction per metre of gap error [1/s]."""
    speed_step_mps: float = 6.0
    """Largest speed increase asked for in one decision [m/s] (a 3 s primitive accelerating
    by more is infeasible at the ego's 3.5 m/s^2)."""

    def __call__(self, obs: Observation) -> tuple[float, float]:
        """(v_xe, d_ye) for this observation: the wanted end conditions, or the same speed at
        the current lateral offset when the wanted primitive is not feasible (from standstill
        no lateral change is, and asking for one again and again would park the ego)."""
        v, d = self.wanted(obs)
        path = obs.road.route_path
        prim = generate(frenet_state(obs.ego, path), v, d, path, obs.t_s,
                        obs.scenario.ego.limits)
        return (v, d) if prim.infeasible is None else (v, float(obs.ego.d_m))

    def wanted(self, obs: Observation) -> tuple[float, float]:
        """The end conditions the rules ask for (see the class docstring)."""
        ego, path = obs.ego, obs.road.route_path
        faster = min(ego.v_mps + self.speed_step_mps, route_speed_limit_mps(obs.road))
        d_opposing = obs.scenario.ego.lateral_offset_range_m[1]
        trucks = [a for a in obs.agents if a.agent_class == 'truck']
        if not trucks:
            return faster, 0.0
        truck = trucks[0]
        s_truck = float(path.project_point(truck.x_m, truck.y_m, ego.s_m)[0])
        if ego.s_m > s_truck + self.return_margin_m:
            return faster, 0.0
        committed = ego.d_m > 0.5 * d_opposing + 0.25 or ego.s_m > s_truck - 8.0
        if committed:
            return faster, d_opposing
        gap = s_truck - ego.s_m - 0.5 * (truck.length_m + obs.scenario.ego.length_m)
        if (self.opposing_clear_m(obs, d_opposing) >= self.clear_m
                and abs(gap - self.gap_m) < self.gap_band_m and ego.v_mps > 3.0):
            return faster, d_opposing
        v = truck.v_mps + self.gain * (gap - self.gap_m)
        return float(np.clip(v, 0.0, faster)), self.probe_offset_m

    def opposing_clear_m(self, obs: Observation, d_opposing: float) -> float:
        """How far ahead the opposing lane is seen with nobody on it [m] (up to sensor range)."""
        ego, path = obs.ego, obs.road.route_path
        reach = obs.scenario.sensor.range_m
        ahead = np.arange(0.0, reach + 1e-9, self.sample_m)  # [M]
        xy = path.position(ego.s_m + ahead, np.full_like(ahead, d_opposing))  # [M, 2]
        seen = shapely.contains_xy(shapely.Polygon(obs.visible_region), xy[:, 0], xy[:, 1])
        hidden = np.flatnonzero(~seen)
        clear = reach if len(hidden) == 0 else float(ahead[hidden[0]])
        for a in obs.agents:
            s, d, _ = path.project_point(a.x_m, a.y_m, ego.s_m)
            if a.agent_class != 'truck' and d > 0.5 * d_opposing and s > ego.s_m - 3.0:
                clear = min(clear, float(s - ego.s_m))
        return clear


class SoapTeacher:
    """SOAP (`soap_fast`) as a teacher through the primitives, for the junctions: at each
    decision it plans from the perceived observation as the planner does and asks for the
    speed its plan reaches at the primitive's horizon, at the lateral offset of the planned
    pose there; where the safety mechanism (constant-velocity predictions, the default
    settings, as in training) would refuse that primitive, the highest speed below it in
    steps of `speed_step_mps` that it accepts (SOAP replans every 0.1 s and keeps a plan for
    at most 0.5 s, while a primitive runs for T_exec under the mechanism's check). The
    planner is reset when a new episode begins (the simulation time goes back) or the
    scenario changes.

    SOAP plans here once per decision (every T_exec), not every 0.1 s step as `padai eval`
    runs it: its shadows of hidden space are stepped over the decision interval, so space
    seen in between and hidden again counts as possibly occupied (more cautious than the
    planner itself, never less)."""

    def __init__(self, horizon_s: float = SmpConfig().horizon_s, speed_step_mps: float = 1.0):
        from padai.planners.soap_fast import SoapFastPlanner

        self.planner = SoapFastPlanner()
        self.mechanism = SafetyMechanism(ConstantVelocityPredictor(), SafetyConfig())
        self.horizon_s = horizon_s
        self.speed_step_mps = speed_step_mps
        self._last: tuple[str, float] | None = None  # (scenario file, time) of the last call
        self.plan_speed_mps = 0.0  # the last plan's speed at the horizon, before the cap

    def __call__(self, obs: Observation) -> tuple[float, float]:
        """(v_xe, d_ye): SOAP's plan's, or the highest speed below it the mechanism accepts
        (0 at the current lateral offset when none is)."""
        if self._last is None or obs.scenario.file != self._last[0] or obs.t_s < self._last[1]:
            self.planner.reset(obs.scenario)
        self._last = (obs.scenario.file, obs.t_s)
        traj = self.planner.plan(obs)
        x, y, _, v_plan = traj.sample(obs.t_s + self.horizon_s)
        self.plan_speed_mps = v_plan
        path = obs.road.route_path
        d = float(path.project_point(x, y, obs.ego.s_m + obs.ego.v_mps * self.horizon_s)[1])
        state = frenet_state(obs.ego, path)
        for v in np.arange(v_plan, 0.0, -self.speed_step_mps):
            prim = generate(state, float(v), d, path, obs.t_s, obs.scenario.ego.limits)
            if prim.infeasible is None and not PrimitiveRunner(
                    obs, prim, self.mechanism, obs.scenario.ego).risky:
                return float(v), d
        return 0.0, float(obs.ego.d_m)


TEACHERS: dict[str, Callable[[], Callable[[Observation], tuple[float, float]]]] = {
    'overtake': OvertakeTeacher,
    'soap': SoapTeacher,
}


@dataclass(frozen=True)
class PretrainConfig:
    """Behaviour cloning before PPO."""

    teacher: str = 'overtake'
    """A name in TEACHERS."""
    episodes: int = 300
    """Demonstration episodes (modes drawn as in training)."""
    action_noise: float = 0.15
    """Std of the Gaussian noise on the executed (normalised) teacher action."""
    epochs: int = 30
    """Passes over the demonstrations."""
    minibatch: int = 256
    """Samples per gradient step."""
    learning_rate: float = 1e-3
    """Adam learning rate of the cloning."""
    logstd: float = -1.2
    """The actor's log-std after cloning (the spread PPO fine-tunes with)."""

    def __post_init__(self):
        if self.teacher not in TEACHERS:
            raise ValueError(f'teacher: unknown {self.teacher!r} (known: {", ".join(TEACHERS)})')
        if self.episodes < 1 or self.epochs < 1 or self.minibatch < 1:
            raise ValueError('episodes, epochs and minibatch: expected at least 1')


@dataclass
class Demonstrations:
    """N labelled decisions."""

    obs: dict[str, np.ndarray]  # key -> [N, ...]
    actions: np.ndarray  # [N, 2] the teacher's clean actions in [-1, 1]
    returns: np.ndarray  # [N] discounted return from each decision on
    successes: int  # episodes that reached the goal
    episodes: int


# What labels a decision: (the env, its policy observation) -> the clean action in [-1, 1].
Labeler = Callable[[PadaiEnv, dict], np.ndarray]


def scripted_labeler(name: str) -> Labeler:
    """The scripted teacher called `name` (TEACHERS), on the perceived observation."""
    teacher = TEACHERS[name]()
    return lambda env, obs: env.end_conditions.to_action(*teacher(env.last_observation))


def collect(make_env: Callable[[], PadaiEnv], config: PretrainConfig, seed: int,
            gamma: float, label: Labeler | None = None) -> Demonstrations:
    """Roll a teacher out (noisy) for config.episodes episodes from `seed`: `label` (another
    policy, `padai.learning.distill`), or else the scripted teacher config.teacher."""
    env = make_env()
    label = label or scripted_labeler(config.teacher)
    rng = np.random.default_rng(seed)
    obs_list, actions, returns, successes = [], [], [], 0
    try:
        for k in range(config.episodes):
            obs, _ = env.reset(seed=seed * 100_003 + k)
            rewards, done, info = [], False, {}
            while not done:
                clean = np.asarray(label(env, obs), dtype=np.float64)
                act = np.clip(clean + rng.normal(0.0, config.action_noise, 2), -1.0, 1.0)
                obs_list.append(obs)
                actions.append(clean)
                obs, reward, terminated, truncated, info = env.step(act)
                rewards.append(float(reward))
                done = terminated or truncated
            successes += info['outcome'] == 'success'
            ret, out = 0.0, []
            for r in reversed(rewards):
                ret = r + gamma * ret
                out.append(ret)
            returns.extend(reversed(out))
    finally:
        env.close()
    return Demonstrations(stack_obs(obs_list), np.array(actions, dtype=np.float32),
                          np.array(returns, dtype=np.float32), successes, config.episodes)


def behaviour_clone(agent: ActorCritic, demos: Demonstrations, config: PretrainConfig,
                    seed: int) -> dict[str, float]:
    """Fit the actor's mean to the teacher's actions and the critic to the returns (MSE);
    then set the action log-std. Returns pretrain/* scalars (losses of the last epoch)."""
    gen = torch.Generator().manual_seed(seed)
    obs = obs_to_torch(demos.obs)
    # tanh never reaches +-1: aim a little inside, where the gradient is alive.
    target = torch.as_tensor(demos.actions).clamp(-0.97, 0.97)
    returns = torch.as_tensor(demos.returns)
    optimizer = torch.optim.Adam(agent.parameters(), lr=config.learning_rate)
    n = len(target)
    for _ in range(config.epochs):
        order = torch.randperm(n, generator=gen)
        actor_sum, critic_sum = 0.0, 0.0
        for start in range(0, n, config.minibatch):
            idx = order[start:start + config.minibatch]
            mean, _, value = agent({k: v[idx] for k, v in obs.items()})
            actor_loss = ((mean - target[idx]) ** 2).sum(-1).mean()
            critic_loss = ((value - returns[idx]) ** 2).mean()
            optimizer.zero_grad()
            (actor_loss + 0.5 * critic_loss).backward()
            optimizer.step()
            actor_sum += actor_loss.item() * len(idx)
            critic_sum += critic_loss.item() * len(idx)
    if agent.state_dependent_std:
        with torch.no_grad():
            agent.actor.out.bias[agent.action_dim:] = config.logstd
    else:
        with torch.no_grad():
            agent.action_logstd.fill_(config.logstd)
    return {'pretrain/actor_mse': actor_sum / n, 'pretrain/critic_mse': critic_sum / n,
            'pretrain/samples': float(n),
            'pretrain/teacher_success_rate': demos.successes / demos.episodes}


def kickstart(agent: ActorCritic, make_env: Callable[[], PadaiEnv], config: PretrainConfig,
              seed: int, gamma: float) -> dict[str, float]:
    """Collect demonstrations and clone them into `agent` (see the module docstring)."""
    return behaviour_clone(agent, collect(make_env, config, seed, gamma), config, seed)


def evaluate_teacher(config: EnvConfig, teacher: str, episodes: int, seed: int
                     ) -> dict[str, float | None]:
    """The clean teacher on `padai eval`'s episodes (`evaluate.episode_jobs`: the same modes and
    simulator seeds), driven through PadaiEnv: success, collision and timeout rates and the
    mean speed of the successful episodes (`rollout.mean_speed`, as `padai eval`). A teacher
    that caps its speed by the safety mechanism (`SoapTeacher`) uses the environment's, with
    `config.safety`."""
    from padai.evaluation.evaluate import episode_jobs
    from padai.evaluation.rollout import mean_speed

    if teacher not in TEACHERS:
        raise ValueError(f'teacher: unknown {teacher!r} (known: {", ".join(TEACHERS)})')
    env, policy = PadaiEnv(config), TEACHERS[teacher]()
    if env.mechanism is not None and hasattr(policy, 'mechanism'):
        policy.mechanism = env.mechanism  # its cap agrees with the check that runs it
    outcomes, speeds = [], []
    for _, mode, sim_seed in episode_jobs(env.scenario.mode_names, episodes, seed):
        env.reset(options={'mode': mode, 'sim_seed': sim_seed})
        done, info = False, {}
        while not done:
            action = env.end_conditions.to_action(*policy(env.last_observation))
            _, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        outcomes.append(info['outcome'])
        if info['outcome'] == 'success':
            speeds.append(mean_speed(env.sim.record))
    n = len(outcomes)
    return {'success_rate': outcomes.count('success') / n,
            'collision_rate': outcomes.count('collision') / n,
            'timeout_rate': outcomes.count('timeout') / n,
            'mean_speed_mps': float(np.mean(speeds)) if speeds else None}
