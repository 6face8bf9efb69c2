"""`padai train`: PPO on one scenario's PadaiEnv (or on several at once), with the paper's
ablation switches.

    padai train --scenario overtake --total-steps 200000 --out runs/overtake [--num-envs 4]
        [--seed 1] [--resume runs/overtake/last.pt | --overwrite] [--no-visible-region]
        [--grid] [--t-exec 0.5] [--no-safety] ...

Writes under --out: scalars.csv and tb/ (charts/*, losses/*, eval/*), checkpoints/, best.pt
(best evaluation), last.pt, training_curve.png and config.json (the resolved settings).
PPO's and the policy's defaults live in `PPOConfig` and `PolicyConfig` (and the environment's
in `EnvConfig`): an option left out keeps that default. This module imports torch only when it
runs, so that registering the subcommand costs `padai`'s other commands nothing.

DESCRIPTION below is what `padai train --help` says about the progress output and a folder
that already holds a run.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

from padai.config import ConfigError
from padai.learning.run_folder import CONFIG_JSON, LAST_CHECKPOINT, run_files
from padai.options import field_option, given, value_text

T_EXEC_CHOICES_S = (0.1, 0.5, 1.0, 2.0)  # the paper's T_exec ablation (Sec. IV-D)
LOG_EVERY_S = 10.0  # off a terminal, the least time between two progress lines [s]

DESCRIPTION = """\
Train the Pad-AI policy with PPO on one scenario (or on several: --scenario A B C).

While it runs, on a terminal, a progress bar on stderr: environment steps, steps/s,
elapsed and remaining time, episodes finished, and the success rate, collision rate
and mean return of the last ~100 episodes. Off a terminal (a log file, a pipe),
plain lines on stderr instead, after a PPO update and at most one per --log-every
seconds (the first update and the end always write one), each one line:

  train overtake: 2048/200000 steps (1%), 55.3 steps/s, 0:00:37 elapsed, 0:59:40
  left; 45 episodes, success 31%, collision 12%, return -0.42

Each evaluation prints 'step N: eval return R, success S%, collision C%' on stdout.

An --out folder that already holds a run (scalars.csv, TensorBoard event files,
checkpoints, config.json) is refused unless --resume continues that run (its
scalars.csv grows, tb/ gets one more event file) or --overwrite deletes those
files first (only the files the trainer writes; others stay)."""

# The dataclasses whose fields the options set (their defaults are the options').
_PPO = 'padai.learning.ppo:PPOConfig'
_ENV = 'padai.decision.policy_io:EnvConfig'
_PRETRAIN = 'padai.learning.teacher:PretrainConfig'
_OBS = 'padai.perception.vectors:ObservationConfig'
_RAY = 'padai.learning.rllib_engine:RayConfig'
ENGINES = ('local', 'rllib')
RLLIB_OPTIONS = ('num_env_runners', 'num_learners', 'gpus_per_learner', 'address')

# Options that set a PPOConfig field: (flag, field, type, help).
PPO_OPTIONS = (
    ('--num-envs', 'num_envs', int, 'parallel environments'),
    ('--num-steps', 'num_steps', int, 'steps per environment per rollout'),
    ('--seed', 'seed', int, 'seeds everything'),
    ('--lr', 'learning_rate', float, 'Adam learning rate'),
    ('--ent-coef', 'ent_coef', float, 'entropy bonus weight'),
    ('--update-epochs', 'update_epochs', int, 'passes over each batch'),
    ('--num-minibatches', 'num_minibatches', int, 'minibatches per pass'),
    ('--eval-every', 'eval_every', int, 'environment steps between evaluations of the '
     'deterministic policy, 0: only at the end; the default comes every 2-4 minutes at the '
     '40-70 steps/s of a run on a CPU, a few percent of its time'),
    ('--eval-episodes', 'eval_episodes', int, 'episodes per evaluation'),
    ('--checkpoint-every', 'checkpoint_every', int, 'steps between numbered checkpoints, 0: '
     'one at each evaluation'),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `padai train`, and its help text (DESCRIPTION)."""
    p.description = DESCRIPTION
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument('--scenario', required=True, nargs='+', metavar='SCENARIO',
                   help='shipped name or path to a YAML file; several: one drawn at each '
                   'reset, one policy trained on all (EnvConfig.also_scenarios)')
    p.add_argument('--total-steps', type=int, required=True, help='environment steps (decisions)')
    p.add_argument('--out', type=Path, required=True, help='output folder, e.g. runs/NAME')
    p.add_argument('--resume', type=Path, default=None, metavar='CHECKPOINT',
                   help='continue from this checkpoint, e.g. OUT/last.pt (default: none, a '
                   'fresh run)')
    p.add_argument('--overwrite', action='store_true', help='delete the run files in --out '
                   '(scalars.csv, tb/ event files, checkpoints, the curve, config.json) first '
                   '(default: refuse a folder that holds a run)')
    e = p.add_argument_group('engine (padai.learning.rllib_engine)')
    e.add_argument('--engine', choices=ENGINES, default='local',
                   help="local: the project's own PPO loop; rllib: Ray RLlib's PPO (an optional "
                   'extra: make setup EXTRAS=rllib), the same environment, policy, files and '
                   'checkpoints (default: %(default)s)')
    field_option(e, '--num-env-runners', type=int, owner=f'{_RAY}.num_env_runners',
                 help='rllib: env runners as Ray actors, --num-envs split over them, 0: '
                 'sampling in this process')
    field_option(e, '--num-learners', type=int, owner=f'{_RAY}.num_learners',
                 help='rllib: learners as Ray actors sharing each batch (torch DDP), 0: one in '
                 'this process')
    field_option(e, '--gpus-per-learner', type=float, owner=f'{_RAY}.gpus_per_learner',
                 help='rllib: GPUs per learner')
    field_option(e, '--address', owner=f'{_RAY}.address',
                 help="rllib: the Ray cluster to join, 'auto' (one started with ray start) or "
                 'ray://HOST:PORT', show=lambda default: 'a local Ray')
    p.add_argument('--log-every', dest='log_every_s', type=float, default=LOG_EVERY_S,
                   metavar='SECONDS', help='off a terminal: the least time between two '
                   'progress lines, 0: one per PPO update (default: %(default)s)')
    # Left out, an option keeps its dataclass field's default (the dest is the field's name);
    # a switch sets its field to the opposite of that default.
    for flag, dest, kind, text in PPO_OPTIONS:
        field_option(p, flag, dest=dest, type=kind, help=text, owner=f'{_PPO}.{dest}')
    _switch(p, '--norm-obs', f'{_PPO}.norm_obs', True, 'running observation normalisation')
    _switch(p, '--sync', f'{_PPO}.async_envs', False, 'environments in this process')
    _switch(p, '--no-tensorboard', f'{_PPO}.tensorboard', False, 'CSV scalars only')
    p.add_argument('--threads', type=int, default=2,
                   help='torch threads of the learner: 2 uses both cores of a 2-core machine '
                   'during the PPO update, while the environment processes wait (1.33x the '
                   'steps/s of 1 thread there); a run is deterministic for a given count, '
                   'not across counts (default: %(default)s)')
    field_option(p, '--width', type=int, help="encoder width (with --resume: the checkpoint's)",
                 owner='padai.model.policy:PolicyConfig.width')
    p.add_argument('--modes', nargs='+', default=None, help='train on these modes only '
                   "(default: all of the scenario's)")
    field_option(p, '--curriculum-start-bias', type=float, owner=f'{_ENV}.curriculum_start_bias',
                 help='arrival bias of hidden agents towards the ego, falling to 0')
    field_option(p, '--curriculum-episodes', type=int, owner=f'{_ENV}.curriculum_episodes',
                 help='episodes (per environment) over which the bias falls to 0')
    field_option(p, '--sensor-ranges', dest='sensor_ranges_m', metavar='RANGE_M', type=float,
                 nargs='+', owner=f'{_ENV}.sensor_ranges_m',
                 help='sensor ranges [m] drawn from at each reset, one simulator each '
                 '(training across sensors)', show=lambda default: "the scenario's own")
    field_option(p, '--time-cost', dest='time_cost_per_s', metavar='TIME_COST', type=float,
                 owner='padai.decision.policy_io:RewardConfig.time_cost_per_s',
                 help='reward cost per second of driving')
    field_option(p, '--collision-reward', dest='collision', metavar='REWARD', type=float,
                 owner='padai.decision.policy_io:RewardConfig.collision',
                 help='reward of a step that ends in a collision')
    field_option(p, '--phantoms', dest='phantom_speed_factor', metavar='SPEED_FACTOR',
                 type=float, owner='padai.decision.safety:SafetyConfig.phantom_speed_factor',
                 help='safety mechanism: phantom vehicles where a route that crosses the ego '
                 'route is hidden, at this multiple of its speed limit (1.15: up to 16 m/s on '
                 "a 13.9 m/s road), 0: none (the paper's mechanism)")
    field_option(p, '--phantom-memory', action='store_const', const=True,
                 owner='padai.decision.safety:SafetyConfig.phantom_memory',
                 help="with --phantoms: track the hidden space over the episode (SOAP's "
                 'shadows) and put phantoms only where a car could still be')
    t = p.add_argument_group('kick-start from a scripted teacher (padai.learning.teacher)')
    t.add_argument('--teacher', default=None,
                   help='behaviour-clone this teacher before PPO (known: overtake, soap: '
                   'SOAP through the primitives, for the junctions; default: none)')
    field_option(t, '--teacher-episodes', type=int,
                 help='demonstration episodes', owner=f'{_PRETRAIN}.episodes')
    field_option(t, '--teacher-epochs', type=int,
                 help='passes over the demonstrations', owner=f'{_PRETRAIN}.epochs')
    g = p.add_argument_group('ablations (paper Sec. IV-D)')
    _switch(g, '--no-visible-region', f'{_OBS}.use_visible_region', False,
            'drop the visible-region polylines from the observation')
    _switch(g, '--grid', f'{_OBS}.representation', 'grid',
            'grid observation and CNN encoder instead of vectors and VectorNet')
    field_option(g, '--t-exec', dest='t_exec_s', type=float, choices=T_EXEC_CHOICES_S,
                 owner=f'{_ENV}.t_exec_s', help='primitive execution time per decision [s]')
    _switch(g, '--no-safety', f'{_ENV}.use_safety', False, 'no safety interaction mechanism')


def _switch(p, flag: str, owner: str, value, text: str) -> None:
    """A flag that sets the dataclass field `owner` ('package.module:Class.field') to `value`;
    left out, None (`given` leaves it out and the field keeps its default, which the help
    shows as 'field=default')."""
    name = owner.rpartition('.')[2]
    field_option(p, flag, dest=name, action='store_const', const=value, owner=owner, help=text,
                 show=lambda default: f'{name}={value_text(default)}')


def env_config(args: argparse.Namespace):
    """EnvConfig (with its ObservationConfig and RewardConfig) from the options."""
    from padai.decision.policy_io import EnvConfig

    base = EnvConfig()
    obs = replace(base.observation, **given(args, 'representation', 'use_visible_region'))
    reward = replace(base.reward, **given(args, 'time_cost_per_s', 'collision'))
    safety = replace(base.safety, **given(args, 'phantom_speed_factor', 'phantom_memory'))
    modes = {} if args.modes is None else {'modes': tuple(args.modes)}
    if args.sensor_ranges_m is not None:
        modes['sensor_ranges_m'] = tuple(args.sensor_ranges_m)
    first, *also = args.scenario
    return replace(base, scenario=first, also_scenarios=tuple(also), observation=obs,
                   reward=reward, safety=safety, **modes,
                   **given(args, 't_exec_s', 'use_safety', 'curriculum_start_bias',
                           'curriculum_episodes'))


def ppo_config(args: argparse.Namespace):
    """PPOConfig from the options."""
    from padai.learning.ppo import PPOConfig

    return PPOConfig(total_steps=args.total_steps,
                     **given(args, *(dest for _, dest, _, _ in PPO_OPTIONS), 'norm_obs',
                             'async_envs', 'tensorboard'))


RESUME_EXPECTED = 'a checkpoint written by padai train (OUT/last.pt, best.pt or checkpoints/*.pt)'


def resume_checkpoint(path: Path) -> dict:
    """The checkpoint that --resume names, read. ConfigError, one line naming the path and what
    was expected, if it is missing or no checkpoint of `padai train`."""
    from padai.learning.ppo import RESUME_KEYS
    from padai.model.checkpoint import load_checkpoint

    if not path.is_file():
        what = 'a folder' if path.is_dir() else 'no such file'
        raise ConfigError(f'--resume {path}: {what}; expected {RESUME_EXPECTED}')
    try:
        ckpt = load_checkpoint(path)
    except ConfigError as err:  # `<path>: what is wrong`, in one line
        raise ConfigError(f'--resume {err}; expected {RESUME_EXPECTED}') from None
    missing = [key for key in RESUME_KEYS if key not in ckpt]
    if missing:
        raise ConfigError(f'--resume {path}: a checkpoint without {", ".join(missing)}; '
                          f'expected {RESUME_EXPECTED}')
    return ckpt


def files_to_clear(out: Path, resume: Path | None, overwrite: bool) -> list[Path]:
    """The run files that --overwrite deletes before training (none without it). ConfigError
    if `out` is no folder, or holds a run and neither --resume nor --overwrite is given, or
    --overwrite would delete the checkpoint --resume names."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f'--out {out}: not a folder')
    files = run_files(out) if out.is_dir() else []
    if not files:
        return []
    if overwrite:
        if resume is not None and resume.resolve() in {f.resolve() for f in files}:
            raise ConfigError(f'--overwrite would delete {resume}, the checkpoint --resume '
                              'names')
        return files
    if resume is None:
        last = out / LAST_CHECKPOINT
        hint = last if last in files else 'CHECKPOINT'
        names = ', '.join(f.relative_to(out).as_posix() for f in files[:3])
        raise ConfigError(f'--out {out} already holds a training run ({names}'
                          f'{", ..." if len(files) > 3 else ""}): use --resume {hint} to '
                          'continue it or --overwrite to replace it')
    return []


def clear_run(out: Path, files: list[Path]) -> None:
    """Delete `files` (from `files_to_clear`), then the folders they leave empty in `out`."""
    for f in files:
        f.unlink()
    for folder in sorted({p for f in files for p in f.parents if out in p.parents},
                         reverse=True):  # every folder below out that held one, deepest first
        if not any(folder.iterdir()):
            folder.rmdir()


def run(args: argparse.Namespace) -> int:
    """Train as the parsed options say; report progress (DESCRIPTION) and where the results
    went."""
    import torch

    try:
        from padai.learning.env import PadaiEnv
    except ImportError as err:
        raise ConfigError(f'the learning environment padai.learning.env is not available ({err})')
    from padai.config import to_plain
    from padai.learning.ppo import train
    from padai.learning.train_log import RecentEpisodes
    from padai.model import PolicyConfig
    from padai.model.checkpoint import policy_config_of
    from padai.progress import Progress

    env_cfg = env_config(args)
    cfg = ppo_config(args)
    if args.engine == 'rllib':
        from padai.learning import rllib_engine

        rllib_engine.require_rllib()
        ray_cfg = rllib_engine.RayConfig(threads=args.threads, **given(
            args, 'num_env_runners', 'num_learners', 'gpus_per_learner', 'address'))
        rllib_engine.check_settings(cfg, ray_cfg)
        if args.teacher is not None:
            raise ConfigError('--teacher: not with --engine rllib (behaviour cloning is the '
                              "local engine's)")
        if args.async_envs is not None:
            raise ConfigError('--sync: not with --engine rllib (--num-env-runners 0 samples in '
                              'this process)')
    elif any(getattr(args, name) is not None for name in RLLIB_OPTIONS):
        raise ConfigError('--num-env-runners, --num-learners, --gpus-per-learner and --address '
                          'are options of --engine rllib')
    resumed = None if args.resume is None else resume_checkpoint(args.resume)
    stale = files_to_clear(args.out, args.resume, args.overwrite)
    if args.width is not None:
        policy_cfg = PolicyConfig(width=args.width)
    elif resumed is not None:  # the checkpoint's model
        policy_cfg = policy_config_of(resumed)
    else:
        policy_cfg = PolicyConfig()
    PadaiEnv(env_cfg).close()  # fail here, in this process, on a bad scenario or mode
    if args.engine == 'rllib':  # Ray up, and enough of it, before a file is touched
        rllib_engine.start_ray(ray_cfg.address)
        rllib_engine.check_resources(ray_cfg)
    torch.set_num_threads(args.threads)
    clear_run(args.out, stale)  # only once every setting has been checked
    args.out.mkdir(parents=True, exist_ok=True)
    pretrain = None
    if args.teacher is not None:
        from padai.learning.teacher import kickstart, PretrainConfig

        pre = PretrainConfig(teacher=args.teacher, **given(args, episodes='teacher_episodes',
                                                               epochs='teacher_epochs'))
        pretrain = partial(kickstart, make_env=partial(PadaiEnv, env_cfg), config=pre,
                           seed=cfg.seed, gamma=cfg.gamma)
    settings = {'engine': args.engine, 'env': to_plain(env_cfg), 'ppo': to_plain(asdict(cfg)),
                'policy': to_plain(asdict(policy_cfg)),
                'resume': None if args.resume is None else str(args.resume),
                'pretrain': None if pretrain is None else to_plain(pre)}
    (args.out / CONFIG_JSON).write_text(json.dumps(settings, indent=2) + '\n')

    start_step = 0 if resumed is None else int(resumed['global_step'])
    recent = RecentEpisodes()
    bar: Progress | None = None

    def progress_bar() -> Progress:
        # Built at the first step, so that its rate leaves out starting the environments and
        # any behaviour cloning.
        nonlocal bar
        if bar is None:
            bar = Progress(cfg.total_steps, f'train {"+".join(args.scenario)}', 'step',
                           log_every_s=args.log_every_s, initial=start_step)
        return bar

    def on_update(step: int, scalars: dict[str, float]) -> None:
        recent.add(scalars)
        if 'eval/return' in scalars:
            progress_bar().write(f'step {step}: eval return {scalars["eval/return"]:.3f}, '
                                 f'success {scalars["eval/success_rate"]:.0%}, collision '
                                 f'{scalars["eval/collision_rate"]:.0%}')
        progress_bar().update(step, recent.text())

    if pretrain is not None:
        print(f'behaviour cloning the {pre.teacher} teacher ({pre.episodes} episodes) first',
              flush=True)
    try:
        if args.engine == 'rllib':
            result = rllib_engine.train(cfg, env_cfg, args.out, policy_cfg, ray_cfg,
                                        resume=args.resume, env_meta=to_plain(env_cfg),
                                        progress=on_update,
                                        on_step=lambda step: progress_bar().tick(step))
        else:
            result = train(cfg, partial(PadaiEnv, env_cfg), args.out, policy_cfg,
                           resume=args.resume, env_meta=to_plain(env_cfg),
                           progress=on_update, pretrain=pretrain,
                           on_step=lambda step: progress_bar().tick(step))
    finally:
        if bar is not None:
            bar.close()
    print(f'trained {result.global_step} steps; wrote {result.last_checkpoint}, '
          f'{result.scalars_csv}, {result.curve_png}'
          + ('' if result.best_checkpoint is None else f', {result.best_checkpoint}'))
    return 0
