"""Ray RLlib as the second training engine (`padai train --engine rllib`): the same PadaiEnv,
observation and VectorNet actor-critic, with RLlib's PPO loop, env runners as Ray actors and,
through `address`, any Ray cluster.

    padai train --engine rllib --scenario crossroad --total-steps 200000 --out runs/cr_rllib \\
        [--num-env-runners 2] [--address auto | ray://HOST:10001]

Only the loop is RLlib's. `padai.learning.rllib_module.PadaiRLModule` wraps
`padai.model.ActorCritic` as a `TorchRLModule` on RLlib's new API stack. After every
iteration the learner's weights are copied into an `ActorCritic` in this (the driver's)
process, which the local engine's bookkeeping (`ppo.RunRecord`) evaluates and checkpoints:
best.pt, last.pt and checkpoints/step_*.pt are the project's own, so `padai export`,
`padai eval --planner padai` and the ROS planner node serve an RLlib-trained policy unchanged.
`scalars.csv`, TensorBoard and the training curve are the local engine's, with RLlib's loss
names mapped onto them (`LOSS_NAMES`). RLlib's own checkpoint of the last state goes to
OUT/rllib/, and `convert_checkpoint` (`padai convert-rllib`) turns such a checkpoint into the
project's.

PPOConfig -> RLlib's PPOConfig (`rllib_config`). The same: learning rate (annealed linearly to 0
by a schedule), gamma, GAE lambda, the batch (num_envs * num_steps: num_envs environments,
split over the env runners, each sampling num_steps per rollout), minibatch size, epochs,
clipping range of the ratio, entropy and value-loss weights, global gradient-norm clipping,
the seed, a time-limit truncation bootstrapped from the value of the last observation, and
actions sampled from the unsquashed Gaussian and clipped for the environment. Different:
- value loss: RLlib clips the squared error at `vf_clip_param` instead of clipping the value
  change as PPO2 does (`clip_vloss`); set to VF_CLIP_PARAM, far above any squared error of
  these returns, so it does not act;
- advantages are standardised over the whole train batch, not per minibatch (`norm_adv`);
- no early stop of the epochs on the approximate KL (`target_kl`): RLlib's KL term is an
  adaptive penalty instead, switched off (`use_kl_loss=False`) as PPO's clipped objective has
  none;
- Adam's epsilon is torch's default 1e-8 (the local loop: 1e-5).
With L learners (`--num-learners`) each takes 1/L of the batch and of every minibatch.
Not supported (a ConfigError says so): running observation normalisation (`norm_obs`), the
teacher's behaviour cloning. `--resume` starts from a checkpoint's weights and step count with
a fresh optimizer (RLlib's optimizer state is not in the project's checkpoints).

Ray is imported only when this engine runs (`require_rllib` explains how to install it:
`make setup EXTRAS=rllib`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from padai.config import ConfigError, from_plain, to_plain
from padai.ray_cluster import require, start_ray

ENV_NAME = 'padai'
VF_CLIP_PARAM = 1e6  # RLlib's clip of the squared value error; see the module docstring
# RLlib's learner results (new API stack) -> the local engine's scalar names.
LOSS_NAMES = {'policy_loss': 'losses/policy_loss', 'vf_loss': 'losses/value_loss',
              'entropy': 'losses/entropy', 'vf_explained_var': 'losses/explained_variance'}


def require_rllib() -> None:
    """ConfigError with the install command unless ray[rllib] can be imported."""
    require('ray.rllib', '--engine rllib')


@dataclass(frozen=True)
class RayConfig:
    """Where and how wide the RLlib engine runs."""

    num_env_runners: int = 0
    """Env runners as Ray actors, each sampling num_envs / num_env_runners environments
    (0: sample in this process)."""
    address: str | None = None
    """Ray cluster to join ('auto': the one started on this machine with `ray start`,
    'ray://HOST:PORT': a remote one through Ray Client); None: a local Ray of this process."""
    num_learners: int = 0
    """Learners as Ray actors, each updating on a share of the batch with its gradients
    averaged (torch DDP); 0: one learner in this process."""
    gpus_per_learner: float = 0.0
    """GPUs per learner (with num_learners 0: whether this process's learner takes one)."""
    threads: int = 2
    """torch threads of this process (its learner, where num_learners is 0, and the
    evaluation)."""


def _env_creator(env_context: Mapping[str, Any]):
    from padai.learning.env import PadaiEnv

    return PadaiEnv(env_context['padai'])


def check_settings(cfg, ray_cfg: RayConfig) -> None:
    """ConfigError, naming the option, for settings this engine cannot run: negative counts,
    env runners that do not split --num-envs evenly, learners that do not divide the
    minibatch, observation normalisation."""
    runners = ray_cfg.num_env_runners
    if runners < 0:
        raise ConfigError(f'--num-env-runners: expected 0 or more, got {runners}')
    if ray_cfg.num_learners < 0:
        raise ConfigError(f'--num-learners: expected 0 or more, got {ray_cfg.num_learners}')
    if ray_cfg.gpus_per_learner < 0:
        raise ConfigError(f'--gpus-per-learner: expected 0 or more, got '
                          f'{ray_cfg.gpus_per_learner}')
    if cfg.num_envs % max(runners, 1):
        raise ConfigError(f'--num-envs {cfg.num_envs}: must split evenly over '
                          f'--num-env-runners {runners}')
    learners = max(ray_cfg.num_learners, 1)
    if cfg.minibatch_size % learners:
        raise ConfigError(f'--num-learners {ray_cfg.num_learners}: must divide the minibatch '
                          f'of {cfg.minibatch_size} samples (each learner takes an equal share '
                          'of every minibatch)')
    if cfg.norm_obs:
        raise ConfigError('--norm-obs: not with --engine rllib (the RLlib engine trains on '
                          'raw observations)')


def rllib_config(cfg, env_cfg, policy_cfg, ray_cfg: RayConfig,
                 initial_state: Mapping[str, Any] | None = None):
    """RLlib's PPOConfig for a `padai.learning.ppo.PPOConfig` (see the module docstring)."""
    from ray.rllib.algorithms.ppo import PPOConfig as RLlibPPOConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from padai.learning.rllib_module import PadaiMetrics, PadaiRLModule

    check_settings(cfg, ray_cfg)
    # RLlib's notes on its defaults (the new API stack, ...) are no news here.
    logging.getLogger('ray.rllib').setLevel(logging.ERROR)
    runners, learners = ray_cfg.num_env_runners, max(ray_cfg.num_learners, 1)
    lr = ([[0, cfg.learning_rate], [cfg.total_steps, 0.0]] if cfg.anneal_lr
          else cfg.learning_rate)
    model_config = {'policy': to_plain(asdict(policy_cfg)), 'env': to_plain(env_cfg)}
    if initial_state is not None:
        model_config['initial_state'] = dict(initial_state)
    return (RLlibPPOConfig()
            .api_stack(enable_rl_module_and_learner=True,
                       enable_env_runner_and_connector_v2=True)
            .environment(ENV_NAME, env_config={'padai': env_cfg}, clip_actions=True,
                         normalize_actions=False)
            .env_runners(num_env_runners=runners,
                         num_envs_per_env_runner=cfg.num_envs // max(runners, 1),
                         rollout_fragment_length=cfg.num_steps, num_cpus_per_env_runner=1)
            .learners(num_learners=ray_cfg.num_learners,
                      num_gpus_per_learner=ray_cfg.gpus_per_learner)
            .training(lr=lr, gamma=cfg.gamma, lambda_=cfg.gae_lambda,
                      train_batch_size_per_learner=cfg.batch_size // learners,
                      minibatch_size=cfg.minibatch_size // learners,
                      num_epochs=cfg.update_epochs,
                      clip_param=cfg.clip_coef, vf_clip_param=VF_CLIP_PARAM,
                      entropy_coeff=cfg.ent_coef, vf_loss_coeff=cfg.vf_coef,
                      grad_clip=cfg.max_grad_norm, grad_clip_by='global_norm',
                      use_kl_loss=False, kl_coeff=0.0)
            .rl_module(rl_module_spec=RLModuleSpec(module_class=PadaiRLModule,
                                                   model_config=model_config))
            .callbacks(PadaiMetrics)
            .debugging(seed=cfg.seed)
            .reporting(metrics_num_episodes_for_smoothing=1))


def check_resources(ray_cfg: RayConfig) -> None:
    """ConfigError unless the Ray cluster has the CPUs and GPUs the run asks for (one CPU per
    env runner and per learner actor without a GPU), which Ray would otherwise wait for
    without end."""
    import ray

    have = ray.cluster_resources()
    learner_gpus = ray_cfg.gpus_per_learner * max(ray_cfg.num_learners, 1)
    cpus = ray_cfg.num_env_runners + (ray_cfg.num_learners if ray_cfg.gpus_per_learner == 0
                                      else 0)
    for name, want in (('CPU', cpus), ('GPU', learner_gpus)):
        if want > have.get(name, 0.0):
            raise ConfigError(
                f'the Ray cluster has {have.get(name, 0.0):g} {name}s, the run asks for '
                f'{want:g} (--num-env-runners {ray_cfg.num_env_runners}, --num-learners '
                f'{ray_cfg.num_learners}, --gpus-per-learner {ray_cfg.gpus_per_learner:g})')


class _EpisodeCounts:
    """charts/* of the episodes finished since the last call, from the env runners' lifetime
    sums (PadaiMetrics)."""

    def __init__(self):
        from padai.learning.rllib_module import COUNTS

        self.seen = dict.fromkeys(COUNTS, 0.0)

    def scalars(self, runner_results: Mapping[str, Any]) -> dict[str, float]:
        from padai.learning.rllib_module import COUNTS, OUTCOMES

        now = {name: float(runner_results.get(f'padai/{name}', self.seen[name]))
               for name in COUNTS}
        new = {name: now[name] - self.seen[name] for name in COUNTS}
        self.seen = now
        if new['episodes'] <= 0:
            return {}
        n = new['episodes']
        out = {'charts/episodic_return': new['return'] / n,
               'charts/episodic_length': new['steps'] / n, 'charts/episodes': n,
               'charts/reward': new['return'] / max(new['steps'], 1.0),
               'charts/risky_step_rate': new['risky_steps'] / max(new['steps'], 1.0)}
        out.update({f'charts/{name}_rate': new[name] / n for name in OUTCOMES})
        return out


def learner_scalars(result: Mapping[str, Any]) -> dict[str, float]:
    """losses/* (LOSS_NAMES) from one `Algorithm.train()` result."""
    from ray.rllib.core import DEFAULT_MODULE_ID

    learner = result.get('learners', {}).get(DEFAULT_MODULE_ID, {})
    return {name: float(learner[key]) for key, name in LOSS_NAMES.items() if key in learner}


def train(cfg, env_cfg, out_dir: Path, policy_cfg, ray_cfg: RayConfig = RayConfig(),
          resume: Path | None = None, env_meta: Mapping[str, Any] | None = None,
          progress: Callable[[int, dict[str, float]], None] | None = None,
          on_step: Callable[[int], None] | None = None):
    """Train with RLlib's PPO as `padai.learning.ppo.train` does with its own loop: the same
    arguments (an EnvConfig instead of an env factory, and where Ray runs), the same files
    under `out_dir`, a `ppo.TrainResult`. `progress(global_step, scalars)` after every
    RLlib iteration (one batch); `on_step(global_step)` before the first and after every
    iteration (RLlib samples a batch in one call)."""
    require_rllib()
    import torch
    from ray.rllib.core import DEFAULT_MODULE_ID
    from ray.tune.registry import register_env

    from padai.learning.env import PadaiEnv
    from padai.learning.ppo import _check_resumable, RunRecord
    from padai.learning.run_folder import RLLIB_CHECKPOINT
    from padai.model import build_actor_critic, ObsNormalizer
    from padai.model.checkpoint import load_checkpoint

    out_dir = Path(out_dir)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(ray_cfg.threads)
    eval_env = PadaiEnv(env_cfg)
    obs_shapes = {k: tuple(s.shape) for k, s in eval_env.observation_space.spaces.items()}
    action_dim = int(np.prod(eval_env.action_space.shape))
    agent = build_actor_critic(obs_shapes, action_dim, policy_cfg)  # the evaluation's copy
    optimizer = torch.optim.Adam(agent.parameters(), lr=cfg.learning_rate)  # for checkpoints
    run = RunRecord(out_dir, cfg, policy_cfg, env_meta, obs_shapes, agent, optimizer,
                    ObsNormalizer(obs_shapes, keys=()), eval_env)
    initial_state = None
    if resume is not None:
        ckpt = load_checkpoint(resume)
        _check_resumable(ckpt, resume, obs_shapes, policy_cfg, [])
        initial_state = ckpt['model']
        run.resume(ckpt)
    # RLlib's schedule counts the steps of this run only: anneal over what is left.
    run_cfg = cfg if run.global_step == 0 else _remaining(cfg, run.global_step)
    config = rllib_config(run_cfg, env_cfg, policy_cfg, ray_cfg, initial_state)

    start_ray(ray_cfg.address)
    check_resources(ray_cfg)
    register_env(ENV_NAME, _env_creator)
    algo = config.build_algo()
    try:
        run.open_log()
        counts = _EpisodeCounts()
        start_time, start_step, sampled = time.monotonic(), run.global_step, 0
        if on_step is not None:
            on_step(run.global_step)
        # As many iterations as the local engine makes updates (RLlib's batch can be a few
        # steps more than num_envs * num_steps: it samples whole vector steps of each runner).
        while run.update < cfg.num_updates:
            result = algo.train()
            runners = result.get('env_runners', {})
            now = int(runners.get('num_env_steps_sampled_lifetime', sampled + cfg.batch_size))
            batch, sampled = now - sampled, now
            run.global_step += batch
            run.update += 1
            # The learner's weights, wherever it runs, into the evaluation's copy.
            state = algo.learner_group.get_weights([DEFAULT_MODULE_ID])[DEFAULT_MODULE_ID]
            agent.load_state_dict({k.removeprefix('agent.'): torch.as_tensor(v)
                                   for k, v in state.items()})
            sps = (run.global_step - start_step) / max(time.monotonic() - start_time, 1e-9)
            scalars = {**learner_scalars(result), **counts.scalars(runners),
                       'charts/learning_rate': cfg.learning_rate_at(run.global_step),
                       'charts/SPS': sps}
            if on_step is not None:
                on_step(run.global_step)
            run.record(batch, scalars, run.update == cfg.num_updates, progress)
        algo.save_to_path(str((out_dir / RLLIB_CHECKPOINT).resolve()))
        return run.finish()
    finally:
        run.close()
        algo.stop()
        eval_env.close()


def _remaining(cfg, done_steps: int):
    """The PPOConfig of a resumed run's rest: total_steps less what is done, the learning rate
    where the annealing had brought it."""
    from dataclasses import replace

    return replace(cfg, total_steps=max(cfg.total_steps - done_steps, cfg.batch_size),
                   learning_rate=cfg.learning_rate_at(done_steps))


# Where an RLlib checkpoint keeps the module's own files (Algorithm.save_to_path's layout).
MODULE_IN_ALGORITHM = ('learner_group', 'learner', 'rl_module', 'default_policy')


def convert_checkpoint(path: Path, out: Path) -> Path:
    """An RLlib checkpoint of a `PadaiRLModule` -> the project's policy checkpoint at `out`
    (weights, empty observation statistics, the policy and environment configs the module
    carries; no optimizer state, step 0). `path`: an algorithm checkpoint (what
    `Algorithm.save_to_path` writes, e.g. a run's `rllib/` folder) or the module's own folder
    in one. ConfigError naming the path for anything else. RLlib's checkpoints are pickles:
    convert only files you trust."""
    require_rllib()
    import torch
    from ray.rllib.core.rl_module.rl_module import RLModule

    from padai.learning.ppo import write_checkpoint, PPOConfig
    from padai.learning.rllib_module import PadaiRLModule
    from padai.model import ObsNormalizer, PolicyConfig

    path = Path(path)
    module_dir = path.joinpath(*MODULE_IN_ALGORITHM)
    if not module_dir.is_dir():
        module_dir = path
    if not (module_dir / 'class_and_ctor_args.pkl').is_file():
        raise ConfigError(f'{path}: not an RLlib checkpoint (expected a folder written by '
                          f'Algorithm.save_to_path, with {"/".join(MODULE_IN_ALGORITHM)}, or '
                          'an RLModule folder)')
    try:
        module = RLModule.from_checkpoint(str(module_dir.resolve()))
    except Exception as err:  # RLlib's loading fails in many ways on a broken folder
        raise ConfigError(f'{module_dir}: cannot be read as an RLlib checkpoint '
                          f'({type(err).__name__}: {str(err).splitlines()[0][:200]})') from None
    if not isinstance(module, PadaiRLModule):
        raise ConfigError(f'{module_dir}: an RLlib checkpoint of a {type(module).__name__}, not '
                          'of the Pad-AI policy (padai.learning.rllib_module.PadaiRLModule)')
    agent = module.agent.cpu().eval()
    policy_cfg = from_plain(PolicyConfig, module.model_config.get('policy', {}), 'policy')
    shapes = {k: tuple(s.shape) for k, s in module.observation_space.spaces.items()}
    return write_checkpoint(out, agent, torch.optim.Adam(agent.parameters()),
                            ObsNormalizer(shapes, keys=()), PPOConfig(), policy_cfg,
                            module.model_config.get('env', {}), shapes, 0, 0, {}, None)
