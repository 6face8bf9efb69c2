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
import sys
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

from padai.config import ConfigError

T_EXEC_CHOICES_S = (0.1, 0.5, 1.0, 2.0)  # the paper's T_exec ablation (Sec. IV-D)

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
    """The options of `padai train` (shared by `padai train` and
    `python -m padai.learning.train`)."""
    p.add_argument('--scenario', required=True, help='shipped name or path to a YAML file')
    p.add_argument('--total-steps', type=int, required=True, help='environment steps (decisions)')
    p.add_argument('--out', type=Path, required=True, help='output folder, e.g. runs/NAME')
    p.add_argument('--resume', type=Path, default=None, help='checkpoint to continue from')
    # Left out: PPOConfig's default (the dest is the field name).
    for flag, dest, kind, text in PPO_OPTIONS:
        p.add_argument(flag, dest=dest, type=kind, default=None, help=text)
    p.add_argument('--norm-obs', action='store_true', help='running observation normalisation')
    p.add_argument('--sync', action='store_true', help='environments in this process')
    p.add_argument('--no-tensorboard', action='store_true', help='CSV scalars only')
    p.add_argument('--threads', type=int, default=1, help='torch threads of the learner')
    p.add_argument('--width', type=int, default=None, help='encoder width (PolicyConfig)')
    p.add_argument('--modes', nargs='+', default=None, help='train on these modes only')
    p.add_argument('--curriculum-start-bias', type=float, default=None,
                   help='arrival bias of hidden agents towards the ego, falling to 0')
    p.add_argument('--curriculum-episodes', type=int, default=None,
                   help='episodes (per environment) over which the bias falls to 0')
    p.add_argument('--time-cost', type=float, default=None,
                   help='reward cost per second of driving (RewardConfig.time_cost_per_s)')
    t = p.add_argument_group('kick-start from a scripted teacher (padai.learning.teacher)')
    t.add_argument('--teacher', default=None,
                   help='behaviour-clone this teacher before PPO (known: overtake)')
    t.add_argument('--teacher-episodes', type=int, default=None,
                   help='demonstration episodes (PretrainConfig.episodes)')
    t.add_argument('--teacher-epochs', type=int, default=None,
                   help='passes over the demonstrations (PretrainConfig.epochs)')
    g = p.add_argument_group('ablations (paper Sec. IV-D)')
    g.add_argument('--no-visible-region', action='store_true',
                   help='drop the visible-region polylines from the observation')
    g.add_argument('--grid', action='store_true',
                   help='grid observation and CNN encoder instead of vectors and VectorNet')
    g.add_argument('--t-exec', type=float, default=None, choices=T_EXEC_CHOICES_S,
                   help="primitive execution time per decision [s] (default: EnvConfig's)")
    g.add_argument('--no-safety', action='store_true', help='no safety interaction mechanism')


def env_config(args: argparse.Namespace):
    """EnvConfig (with its ObservationConfig) from the options."""
    from padai.decision.policy_io import EnvConfig

    base = EnvConfig()
    obs = replace(base.observation, representation='grid' if args.grid else 'vector',
                  use_visible_region=not args.no_visible_region)
    given = {'t_exec_s': args.t_exec, 'curriculum_start_bias': args.curriculum_start_bias,
             'curriculum_episodes': args.curriculum_episodes}
    reward = base.reward
    if args.time_cost is not None:
        reward = replace(reward, time_cost_per_s=args.time_cost)
    return replace(base, scenario=args.scenario, modes=tuple(args.modes or ()),
                   use_safety=not args.no_safety, observation=obs, reward=reward,
                   **{k: v for k, v in given.items() if v is not None})


def ppo_config(args: argparse.Namespace):
    """PPOConfig from the options."""
    from padai.learning.ppo import PPOConfig

    given = {dest: getattr(args, dest) for _, dest, _, _ in PPO_OPTIONS}
    return PPOConfig(total_steps=args.total_steps, norm_obs=args.norm_obs,
                     async_envs=not args.sync, tensorboard=not args.no_tensorboard,
                     **{k: v for k, v in given.items() if v is not None})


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

        given = {'episodes': args.teacher_episodes, 'epochs': args.teacher_epochs}
        pre = PretrainConfig(teacher=args.teacher,
                             **{k: v for k, v in given.items() if v is not None})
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


def main(argv: list[str] | None = None) -> int:
    """`python -m padai.learning.train ...`: the same as `padai train ...`."""
    parser = argparse.ArgumentParser(prog='padai train', description=__doc__.split('\n')[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (ConfigError, ValueError) as err:
        print(f'padai train: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
