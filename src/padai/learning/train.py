"""`padai train`: PPO on one scenario's PadaiEnv, with the paper's ablation switches.

    padai train --scenario overtake --total-steps 200000 --out runs/overtake [--num-envs 4]
        [--seed 1] [--resume runs/overtake/last.pt] [--no-visible-region] [--grid]
        [--t-exec 0.5] [--no-safety] ...

Writes under --out: scalars.csv and tb/ (charts/*, losses/*, eval/*), checkpoints/, best.pt
(best evaluation), last.pt, training_curve.png and config.json (the resolved settings).
PPO's and the policy's defaults live in `PPOConfig` and `PolicyConfig` (and the environment's
in `EnvConfig`): an option left out keeps that default. This module imports torch only when it
runs, so that registering the subcommand costs `padai`'s other commands nothing.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

from padai.config import ConfigError
from padai.options import field_option, given

T_EXEC_CHOICES_S = (0.1, 0.5, 1.0, 2.0)  # the paper's T_exec ablation (Sec. IV-D)

# The dataclasses whose fields the options set (their defaults are the options').
_PPO = 'padai.learning.ppo:PPOConfig'
_ENV = 'padai.decision.policy_io:EnvConfig'
_PRETRAIN = 'padai.learning.teacher:PretrainConfig'

# Options that set a PPOConfig field: (flag, field, type, help).
PPO_OPTIONS = (
    ('--num-envs', 'num_envs', int, 'parallel environments'),
    ('--num-steps', 'num_steps', int, 'steps per environment per rollout'),
    ('--seed', 'seed', int, 'seeds everything'),
    ('--lr', 'learning_rate', float, 'Adam learning rate'),
    ('--ent-coef', 'ent_coef', float, 'entropy bonus weight'),
    ('--update-epochs', 'update_epochs', int, 'passes over each batch'),
    ('--num-minibatches', 'num_minibatches', int, 'minibatches per pass'),
    ('--eval-every', 'eval_every', int, 'environment steps between evaluations'),
    ('--eval-episodes', 'eval_episodes', int, 'episodes per evaluation'),
    ('--checkpoint-every', 'checkpoint_every', int, 'steps between numbered checkpoints'),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `padai train`."""
    p.add_argument('--scenario', required=True, help='shipped name or path to a YAML file')
    p.add_argument('--total-steps', type=int, required=True, help='environment steps (decisions)')
    p.add_argument('--out', type=Path, required=True, help='output folder, e.g. runs/NAME')
    p.add_argument('--resume', type=Path, default=None, help='checkpoint to continue from')
    # Left out, an option keeps its dataclass field's default (the dest is the field's name);
    # a switch sets its field to the opposite of that default.
    for flag, dest, kind, text in PPO_OPTIONS:
        field_option(p, flag, dest=dest, type=kind, help=text, owner=f'{_PPO}.{dest}')
    _switch(p, '--norm-obs', 'norm_obs', True, 'running observation normalisation')
    _switch(p, '--sync', 'async_envs', False, 'environments in this process')
    _switch(p, '--no-tensorboard', 'tensorboard', False, 'CSV scalars only')
    p.add_argument('--threads', type=int, default=1, help='torch threads of the learner')
    field_option(p, '--width', type=int, help='encoder width',
                 owner='padai.model.policy:PolicyConfig.width')
    p.add_argument('--modes', nargs='+', default=None, help='train on these modes only '
                   "(default: all of the scenario's)")
    field_option(p, '--curriculum-start-bias', type=float, owner=f'{_ENV}.curriculum_start_bias',
                 help='arrival bias of hidden agents towards the ego, falling to 0')
    field_option(p, '--curriculum-episodes', type=int, owner=f'{_ENV}.curriculum_episodes',
                 help='episodes (per environment) over which the bias falls to 0')
    field_option(p, '--time-cost', dest='time_cost_per_s', metavar='TIME_COST', type=float,
                 owner='padai.decision.policy_io:RewardConfig.time_cost_per_s',
                 help='reward cost per second of driving')
    t = p.add_argument_group('kick-start from a scripted teacher (padai.learning.teacher)')
    t.add_argument('--teacher', default=None,
                   help='behaviour-clone this teacher before PPO (known: overtake)')
    field_option(t, '--teacher-episodes', type=int,
                 help='demonstration episodes', owner=f'{_PRETRAIN}.episodes')
    field_option(t, '--teacher-epochs', type=int,
                 help='passes over the demonstrations', owner=f'{_PRETRAIN}.epochs')
    g = p.add_argument_group('ablations (paper Sec. IV-D)')
    _switch(g, '--no-visible-region', 'use_visible_region', False,
            'drop the visible-region polylines from the observation')
    _switch(g, '--grid', 'representation', 'grid',
            'grid observation and CNN encoder instead of vectors and VectorNet')
    field_option(g, '--t-exec', dest='t_exec_s', type=float, choices=T_EXEC_CHOICES_S,
                 owner=f'{_ENV}.t_exec_s', help='primitive execution time per decision [s]')
    _switch(g, '--no-safety', 'use_safety', False, 'no safety interaction mechanism')


def _switch(p, flag: str, field: str, value, text: str) -> None:
    """A flag that sets the dataclass field `field` to `value`; left out, None (`given` leaves
    it out and the field keeps its default)."""
    p.add_argument(flag, dest=field, action='store_const', const=value, default=None, help=text)


def env_config(args: argparse.Namespace):
    """EnvConfig (with its ObservationConfig and RewardConfig) from the options."""
    from padai.decision.policy_io import EnvConfig

    base = EnvConfig()
    obs = replace(base.observation, **given(args, 'representation', 'use_visible_region'))
    reward = replace(base.reward, **given(args, 'time_cost_per_s'))
    modes = {} if args.modes is None else {'modes': tuple(args.modes)}
    return replace(base, scenario=args.scenario, observation=obs, reward=reward, **modes,
                   **given(args, 't_exec_s', 'use_safety', 'curriculum_start_bias',
                           'curriculum_episodes'))


def ppo_config(args: argparse.Namespace):
    """PPOConfig from the options."""
    from padai.learning.ppo import PPOConfig

    return PPOConfig(total_steps=args.total_steps,
                     **given(args, *(dest for _, dest, _, _ in PPO_OPTIONS), 'norm_obs',
                             'async_envs', 'tensorboard'))


def run(args: argparse.Namespace) -> int:
    """Train as the parsed options say; print where the results went."""
    import torch

    try:
        from padai.learning.env import PadaiEnv
    except ImportError as err:
        raise ConfigError(f'the learning environment padai.learning.env is not available ({err})')
    from padai.config import to_plain
    from padai.evaluation.evaluate import Progress
    from padai.learning.ppo import train
    from padai.model import PolicyConfig
    from padai.model.checkpoint import load_checkpoint, policy_config_of

    env_cfg = env_config(args)
    cfg = ppo_config(args)
    if args.width is not None:
        policy_cfg = PolicyConfig(width=args.width)
    elif args.resume is not None:  # the checkpoint's model
        policy_cfg = policy_config_of(load_checkpoint(args.resume))
    else:
        policy_cfg = PolicyConfig()
    PadaiEnv(env_cfg).close()  # fail here, in this process, on a bad scenario or mode
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    pretrain = None
    if args.teacher is not None:
        from padai.learning.teacher import kickstart, PretrainConfig

        pre = PretrainConfig(teacher=args.teacher, **given(args, episodes='teacher_episodes',
                                                               epochs='teacher_epochs'))
        pretrain = partial(kickstart, make_env=partial(PadaiEnv, env_cfg), config=pre,
                           seed=cfg.seed, gamma=cfg.gamma)
    settings = {'env': to_plain(env_cfg), 'ppo': to_plain(asdict(cfg)),
                'policy': to_plain(asdict(policy_cfg)),
                'resume': None if args.resume is None else str(args.resume),
                'pretrain': None if pretrain is None else to_plain(pre)}
    (args.out / 'config.json').write_text(json.dumps(settings, indent=2) + '\n')

    bar = Progress(cfg.total_steps, f'train {args.scenario}')

    def progress(step: int, scalars: dict[str, float]) -> None:
        if 'eval/return' in scalars:
            bar.close()
            print(f'step {step}: eval return {scalars["eval/return"]:.3f}, success '
                  f'{scalars["eval/success_rate"]:.0%}, collision '
                  f'{scalars["eval/collision_rate"]:.0%}', flush=True)
        ret = scalars.get('charts/episodic_return')
        bar.label = (f'train {args.scenario} {scalars["charts/SPS"]:.0f} SPS'
                     + ('' if ret is None else f' return {ret:.2f}'))
        bar.update(step)

    if pretrain is not None:
        print(f'behaviour cloning the {pre.teacher} teacher ({pre.episodes} episodes) first',
              flush=True)
    try:
        result = train(cfg, partial(PadaiEnv, env_cfg), args.out, policy_cfg,
                       resume=args.resume, env_meta=to_plain(env_cfg), progress=progress,
                       pretrain=pretrain)
    finally:
        bar.close()
    print(f'trained {result.global_step} steps; wrote {result.last_checkpoint}, '
          f'{result.scalars_csv}, {result.curve_png}'
          + ('' if result.best_checkpoint is None else f', {result.best_checkpoint}'))
    return 0
