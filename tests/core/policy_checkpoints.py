"""Small policy checkpoints for the tests of the Pad-AI planner and the ONNX export, and the
reference they are checked against: PadaiEnv stepped with the same policy."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import torch

from padai.config import from_plain, to_plain
from padai.decision.policy_io import EnvConfig
from padai.learning.env import PadaiEnv
from padai.learning.ppo import PPOConfig, stack_obs, train
from padai.model import obs_to_torch, PolicyConfig
from padai.model.checkpoint import load_checkpoint, policy_from_checkpoint


def briefly_trained(out_dir: Path, scenario: str = 't_intersection', t_exec_s: float = 0.5,
                    seed: int = 0) -> Path:
    """One PPO update (64 steps, width 16) with running normalisation of `ego_state` and
    `vectors`, then the actor's output layer re-initialised with gain 1 (PPO starts it at 0.01,
    which makes every action about 0), so that the action depends visibly on the observation
    and episodes mix speeds, lateral moves, infeasible primitives and RSS terminations."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env_cfg = EnvConfig(scenario=scenario, t_exec_s=t_exec_s)
        cfg = PPOConfig(total_steps=64, num_envs=2, num_steps=32, num_minibatches=2,
                        update_epochs=1, seed=seed, norm_obs=True,
                        norm_obs_keys=('ego_state', 'vectors'), async_envs=False, eval_every=0,
                        eval_episodes=1, tensorboard=False)
        res = train(cfg, partial(PadaiEnv, env_cfg), out_dir, PolicyConfig(width=16),
                    env_meta=to_plain(env_cfg))
    finally:
        torch.set_num_threads(threads)
    ckpt = load_checkpoint(res.last_checkpoint)
    torch.manual_seed(seed)
    weight = torch.empty_like(ckpt['model']['actor.out.weight'])
    ckpt['model']['actor.out.weight'] = torch.nn.init.orthogonal_(weight, 1.0)
    path = Path(out_dir) / 'policy.pt'
    torch.save(ckpt, path)
    return path


def env_episode(env: PadaiEnv, agent, normalizer, mode: str, sim_seed: int) -> dict:
    """One episode of PadaiEnv with the deterministic policy: outcome, simulator steps, mean
    speed [m/s], and the observation and action [2] of every decision."""
    obs, _ = env.reset(options={'mode': mode, 'sim_seed': sim_seed})
    observations, actions = [], []
    while True:
        observations.append(obs)
        with torch.no_grad():
            x = normalizer(obs_to_torch(stack_obs([obs])))
            action = agent.act(x, deterministic=True).action[0].clamp(-1.0, 1.0).numpy()
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    steps = env.sim.record.steps
    return {'outcome': info['outcome'], 'steps': len(steps) - 1,
            'mean_speed_mps': sum(st.ego.v_mps for st in steps) / len(steps),
            'observations': observations, 'actions': actions}


def reference_env(checkpoint: Path) -> tuple[PadaiEnv, object, object]:
    """PadaiEnv with the checkpoint's settings, and its actor-critic and normaliser."""
    ckpt = load_checkpoint(checkpoint)
    agent, normalizer = policy_from_checkpoint(ckpt)
    return PadaiEnv(from_plain(EnvConfig, ckpt['env'])), agent, normalizer


# The smallest `padai train` run: one rollout of 32 steps in one in-process env, one epoch.
TINY_RUN = ('--total-steps', '32', '--num-envs', '1', '--num-steps', '32', '--sync',
            '--eval-every', '0', '--eval-episodes', '1', '--update-epochs', '1',
            '--no-tensorboard')


def train_cli(*argv: str) -> int:
    """`padai train ARGV` through the CLI, restoring torch's thread count afterwards (the
    command sets it for the learner)."""
    from padai.tools.cli import main

    threads = torch.get_num_threads()
    try:
        return main(['train', *argv])
    finally:
        torch.set_num_threads(threads)
