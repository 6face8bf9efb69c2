"""`padai train`: ablation switches reach EnvConfig, a short run on PadaiEnv writes what it
promises, and the checkpoint holds the settings to rebuild the environment."""

import argparse

import pytest
from policy_checkpoints import TINY_RUN, train_cli

from padai.config import from_plain
from padai.decision.policy_io import EnvConfig
from padai.learning.env import PadaiEnv
from padai.learning.ppo import stack_obs
from padai.learning.train import add_arguments, env_config, ppo_config
from padai.model import GridEncoder, obs_to_torch, VectorNetEncoder
from padai.model.checkpoint import load_checkpoint, policy_from_checkpoint
from padai.tools.cli import main


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(['--scenario', 'overtake', '--total-steps', '4096', '--out', 'x', *argv])


def test_ablation_switches_reach_the_env_config():
    default = env_config(parse())
    assert default == EnvConfig(scenario='overtake')
    cfg = env_config(parse('--no-visible-region', '--grid', '--t-exec', '0.5', '--no-safety',
                           '--modes', 'early', 'late', '--curriculum-start-bias', '0.5',
                           '--curriculum-episodes', '100'))
    assert cfg.observation.representation == 'grid'
    assert not cfg.observation.use_visible_region
    assert cfg.t_exec_s == 0.5 and not cfg.use_safety and cfg.modes == ('early', 'late')
    assert cfg.curriculum_start_bias == 0.5 and cfg.curriculum_episodes == 100
    reward = env_config(parse('--time-cost', '0.2', '--collision-reward', '-40')).reward
    assert reward.time_cost_per_s == 0.2 and reward.collision == -40.0
    assert reward.goal == default.reward.goal  # the terms not given keep their defaults
    assert env_config(parse('--phantoms', '1.15')).safety.phantom_speed_factor == 1.15
    assert default.safety.phantom_speed_factor == 0.0  # the paper's mechanism
    memory = env_config(parse('--phantoms', '1.15', '--phantom-memory')).safety
    assert memory.phantom_memory and not default.safety.phantom_memory
    ppo = ppo_config(parse('--num-envs', '4', '--lr', '1e-4', '--sync'))
    assert ppo.num_envs == 4 and ppo.learning_rate == 1e-4 and not ppo.async_envs
    assert ppo.num_steps == ppo_config(parse()).num_steps  # PPOConfig's default


def test_t_exec_is_one_of_the_paper_values(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(['train', '--scenario', 'overtake', '--total-steps', '10', '--out', 'x',
              '--t-exec', '0.3'])
    assert exit_.value.code == 2 and 'invalid choice' in capsys.readouterr().err


def test_bad_settings_fail_clearly(tmp_path, capsys):
    assert main(['train', '--scenario', 'overtake', '--total-steps', '64',
                 '--out', str(tmp_path)]) == 2
    assert 'less than one batch' in capsys.readouterr().err
    assert main(['train', '--scenario', 'motorway', '--total-steps', '64', '--num-envs', '1',
                 '--num-steps', '64', '--out', str(tmp_path)]) == 2
    assert 'unknown scenario' in capsys.readouterr().err


@pytest.mark.slow
def test_short_training_on_padai_env(tmp_path, capsys):
    out = tmp_path / 'run'
    assert train_cli('--scenario', 't_intersection', '--total-steps', '64', '--out', str(out),
                     '--num-envs', '2', '--num-steps', '32', '--sync', '--eval-episodes', '1',
                     '--update-epochs', '1', '--no-tensorboard', '--width', '16',
                     '--t-exec', '2.0') == 0
    out_text = capsys.readouterr().out
    assert 'step 64: eval return' in out_text and 'trained 64 steps' in out_text
    for name in ('last.pt', 'best.pt', 'scalars.csv', 'training_curve.png', 'config.json'):
        assert (out / name).exists(), name
    ckpt = load_checkpoint(out / 'last.pt')
    env_cfg = from_plain(EnvConfig, ckpt['env'])
    assert env_cfg == EnvConfig(scenario='t_intersection', t_exec_s=2.0)
    agent, norm = policy_from_checkpoint(ckpt)
    assert isinstance(agent.encoder, VectorNetEncoder)
    env = PadaiEnv(env_cfg)
    obs, _ = env.reset(seed=0)
    action = agent.act(norm(obs_to_torch(stack_obs([obs]))), deterministic=True).action
    assert action.shape == (1, 2)


def test_grid_ablation_trains_the_cnn(tmp_path):
    out = tmp_path / 'grid'
    assert train_cli('--scenario', 'crossroad', '--out', str(out), *TINY_RUN, '--grid',
                     '--no-safety', '--t-exec', '2.0') == 0
    agent, _ = policy_from_checkpoint(out / 'last.pt')
    assert isinstance(agent.encoder, GridEncoder)
