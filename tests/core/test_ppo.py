"""PPO: GAE against known returns, time-limit bootstrapping through the vector env's autoreset,
same-seed determinism, sync/async equality, checkpoints and resume."""

from functools import partial

import numpy as np
import pytest
import torch
from rl_toys import ChainEnv, make_fake_drive

from padai.learning.ppo import (collect_rollout, compute_gae, make_vector_env, PPOConfig,
                                RolloutBuffer, train)
from padai.learning.train_log import EpisodeStats, read_scalars
from padai.model import ActOutput, obs_to_torch, ObsNormalizer, PolicyConfig
from padai.model.checkpoint import load_checkpoint, policy_from_checkpoint

GAMMA = 0.9


pytestmark = pytest.mark.usefixtures('one_thread')


def discounted(rewards, gamma=GAMMA):
    out, acc = [], 0.0
    for r in reversed(rewards):
        acc = r + gamma * acc
        out.append(acc)
    return out[::-1]


def test_gae_with_lambda_one_and_zero_values_is_the_discounted_return():
    # One env, a 4-step episode that terminates, then 2 steps of the next one.
    rewards = torch.tensor([[1.0], [2.0], [3.0], [4.0], [1.0], [1.0]])
    dones = torch.tensor([[0.0], [0.0], [0.0], [1.0], [0.0], [0.0]])
    zeros = torch.zeros_like(rewards)
    adv, ret = compute_gae(rewards, zeros, dones, zeros, torch.tensor([0.0]), GAMMA, 1.0)
    expected = discounted([1, 2, 3, 4]) + discounted([1, 1])
    torch.testing.assert_close(adv.flatten(), torch.tensor(expected))
    torch.testing.assert_close(ret, adv)


def test_gae_lambda_zero_is_the_td_error_and_next_value_bootstraps():
    rewards = torch.tensor([[1.0], [1.0]])
    values = torch.tensor([[0.5], [2.0]])
    zeros = torch.zeros_like(rewards)
    adv, _ = compute_gae(rewards, values, zeros, zeros, torch.tensor([3.0]), GAMMA, 0.0)
    torch.testing.assert_close(adv.flatten(), torch.tensor([1 + GAMMA * 2.0 - 0.5,
                                                            1 + GAMMA * 3.0 - 2.0]))


def test_gae_truncation_bootstraps_from_the_final_value():
    # An episode cut by the time limit at step 1; the next observation belongs to a new episode.
    rewards = torch.tensor([[1.0], [1.0], [1.0]])
    values = torch.tensor([[4.0], [4.0], [9.0]])
    dones = torch.tensor([[0.0], [1.0], [0.0]])
    final = torch.tensor([[0.0], [5.0], [0.0]])
    nxt = torch.tensor([9.0])
    adv, _ = compute_gae(rewards, values, dones, final, nxt, GAMMA, 0.95)
    a1 = 1 + GAMMA * 5.0 - 4.0  # bootstrapped from V(final obs), not V(next episode) = 9
    a2 = 1 + GAMMA * 9.0 - 9.0
    torch.testing.assert_close(adv[1:, 0], torch.tensor([a1, a2]))
    torch.testing.assert_close(adv[0, 0], torch.tensor(1 + GAMMA * 4.0 - 4.0 + GAMMA * 0.95 * a1))
    # Treating the truncation as termination (no bootstrap) changes the advantage.
    adv_term, _ = compute_gae(rewards, values, dones, torch.zeros_like(final), nxt, GAMMA, 0.95)
    assert adv_term[1, 0] == pytest.approx(1 - 4.0)


class ChainValueAgent:
    """A stand-in policy whose critic is the chain's exact value V(k) = (1 - g^(L-k)) / (1 - g)
    (position k in ego_state[0]), which ignores the time limit as a bootstrapped value must."""

    def __init__(self, length: int):
        self.length = length

    def value(self, obs):
        k = obs['ego_state'][:, 0]
        return (1 - GAMMA ** (self.length - k)) / (1 - GAMMA)

    def act(self, obs, deterministic=False):
        b = obs['ego_state'].shape[0]
        return ActOutput(torch.zeros(b, 2), torch.zeros(b), torch.zeros(b), self.value(obs))


@pytest.mark.parametrize('length, time_limit', [(3, 100), (10, 4), (5, 5)])
def test_rollout_with_the_exact_value_has_zero_advantage(length, time_limit):
    """Through SyncVectorEnv's same-step autoreset: terminations are not bootstrapped,
    truncations are, from the final observation (not the reset one), so the exact value
    function gives zero advantage everywhere."""
    envs = make_vector_env(partial(ChainEnv, length, time_limit), 2, asynchronous=False)
    raw, _ = envs.reset(seed=[0, 1])
    obs = obs_to_torch(raw)
    agent = ChainValueAgent(length)
    norm = ObsNormalizer({k: v.shape[1:] for k, v in obs.items()}, keys=())
    buf = RolloutBuffer(obs, 12, 2, 2, 'cpu')
    stats = EpisodeStats(2)
    nxt = collect_rollout(envs, agent, norm, buf, obs, stats, False, 'cpu')
    envs.close()
    adv, ret = compute_gae(buf.rewards, buf.values, buf.dones, buf.final_values,
                           agent.value(nxt), GAMMA, 0.95)
    torch.testing.assert_close(adv, torch.zeros_like(adv), atol=1e-5, rtol=0)
    episode = min(length, time_limit)
    assert buf.dones.sum() == 2 * (12 // episode)
    truncated = time_limit < length
    assert (buf.final_values > 0).any() == truncated
    expected = 'timeout' if truncated else 'success'
    assert [o for _, _, o in stats.finished] == [expected] * int(buf.dones.sum())
    assert all(r == episode and n == episode for r, n, _ in stats.finished)


def small_config(**overrides) -> PPOConfig:
    base = dict(total_steps=512, num_envs=2, num_steps=64, num_minibatches=2, update_epochs=2,
                seed=3, async_envs=False, eval_every=256, eval_episodes=2, tensorboard=False)
    return PPOConfig(**(base | overrides))


SMALL_POLICY = PolicyConfig(width=16, heads=2, head_hidden=16)


def run(tmp_path, name, **overrides):
    return train(small_config(**overrides), partial(make_fake_drive, 6, 4), tmp_path / name,
                 SMALL_POLICY, env_meta={'scenario': 'fake'})


def losses(csv):
    return {tag: v for tag, (_, v) in read_scalars(csv).items()
            if tag.startswith(('losses/', 'eval/', 'charts/episodic'))}


@pytest.mark.slow
def test_same_seed_same_training(tmp_path):
    a = run(tmp_path, 'a', norm_obs=True)
    b = run(tmp_path, 'b', norm_obs=True)
    assert losses(a.scalars_csv) == losses(b.scalars_csv)
    wa, wb = load_checkpoint(a.last_checkpoint), load_checkpoint(b.last_checkpoint)
    for key, value in wa['model'].items():
        assert torch.equal(value, wb['model'][key]), key
    for key, value in wa['obs_norm'].items():
        assert torch.equal(value, wb['obs_norm'][key]), key
    c = run(tmp_path, 'c', seed=4, norm_obs=True)
    assert losses(c.scalars_csv) != losses(a.scalars_csv)


@pytest.mark.slow
def test_async_envs_give_the_same_run_as_sync(tmp_path):
    a = run(tmp_path, 'sync', total_steps=256, eval_episodes=1)
    b = run(tmp_path, 'async', total_steps=256, eval_episodes=1, async_envs=True)
    assert losses(a.scalars_csv) == losses(b.scalars_csv)


@pytest.mark.slow
def test_outputs_checkpoint_and_resume(tmp_path):
    res = run(tmp_path, 'run', tensorboard=True, checkpoint_every=256)
    out = tmp_path / 'run'
    assert res.global_step == 512
    assert res.curve_png.stat().st_size > 10_000
    assert list((out / 'tb').glob('events.out.tfevents.*'))
    assert sorted(p.name for p in (out / 'checkpoints').glob('*.pt')) == [
        'step_000000256.pt', 'step_000000512.pt']
    tags = read_scalars(res.scalars_csv)
    for tag in ('charts/episodic_return', 'charts/success_rate', 'charts/collision_rate',
                'charts/risky_step_rate', 'charts/SPS', 'losses/approx_kl', 'losses/clipfrac',
                'losses/value_loss', 'losses/policy_loss', 'losses/entropy', 'eval/return'):
        assert tag in tags, tag

    # Weights-only loading: nothing but tensors and plain containers inside.
    ckpt = torch.load(res.last_checkpoint, weights_only=True)
    assert ckpt['global_step'] == 512 and ckpt['seed'] == 3 and ckpt['env'] == {
        'scenario': 'fake'}
    assert ckpt['ppo_config']['num_envs'] == 2 and ckpt['policy_config']['width'] == 16
    assert isinstance(ckpt['code_version'], str) and ckpt['code_version']
    assert ckpt['optimizer']['state'], 'optimizer moments are saved'

    agent, norm = policy_from_checkpoint(res.last_checkpoint)
    env = make_fake_drive(6, 4)
    obs, _ = env.reset(seed=0)
    x = norm(obs_to_torch({k: v[None] for k, v in obs.items()}))
    action = agent.act(x, deterministic=True).action
    assert action.shape == (1, 2) and torch.all(action.abs() < 1)

    resumed = train(small_config(total_steps=1024), partial(make_fake_drive, 6, 4),
                    tmp_path / 'resumed', SMALL_POLICY, resume=res.last_checkpoint)
    assert resumed.global_step == 1024
    later = load_checkpoint(resumed.last_checkpoint)
    assert later['update'] == 8
    step = next(iter(later['optimizer']['state'].values()))['step']
    assert float(step) == 2 * 2 * 8  # Adam steps continued from the checkpoint's

    with pytest.raises(ValueError, match='asked to resume with'):
        train(small_config(total_steps=1024), partial(make_fake_drive, 6, 4), tmp_path / 'bad',
              PolicyConfig(width=32), resume=res.last_checkpoint)
    with pytest.raises(ValueError, match='observation shapes'):
        train(small_config(total_steps=1024), partial(make_fake_drive, 7, 4), tmp_path / 'bad',
              SMALL_POLICY, resume=res.last_checkpoint)


def test_config_checks():
    with pytest.raises(ValueError, match='num_minibatches'):
        PPOConfig(num_envs=3, num_steps=5, num_minibatches=4)
    with pytest.raises(ValueError, match='total_steps'):
        PPOConfig(total_steps=10)
    assert np.isclose(PPOConfig().minibatch_size * 4, PPOConfig().batch_size)
