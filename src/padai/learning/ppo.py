"""Proximal Policy Optimization for the Pad-AI actor-critic, in the style of CleanRL's
`ppo_continuous_action.py`: `train` reads top to bottom (rollout, GAE, minibatch epochs,
logging), with the parts it calls defined above it.

Taken from Stable-Baselines3 on top of CleanRL: the value is bootstrapped when an episode is
cut by a time limit (`truncated`), and checkpoints hold weights, optimizer state, observation
statistics, configs, seed and code version (`padai.model.checkpoint`).

Autoreset. gymnasium 1.x vector envs default to NEXT_STEP autoreset: the step after an
episode's end only resets that env (the action is ignored, reward 0), so that transition would
have to be masked out of the batch. We build them with `AutoresetMode.SAME_STEP` instead: a
step that ends an episode resets the env at once and returns the first observation of the next
episode, with the last observation of the ended one in `infos['final_obs'][i]` and that step's
own info in `infos['final_info']` (the top-level info of env i is then the reset's). So every
stored transition is real, and a truncated episode's bootstrap value is V(final_obs).

Buffers use the convention `dones[t] = 1` when the episode ended *at* step t (after action t);
`final_values[t]` is V(final_obs) for a truncation at t and 0 otherwise.
"""

from __future__ import annotations

import random
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from torch import nn

from padai.config import to_plain
from padai.learning.run_folder import BEST_CHECKPOINT, CURVE_PNG, LAST_CHECKPOINT, step_checkpoint
from padai.learning.train_log import EpisodeStats, outcome_name, plot_training_curve, ScalarLog
from padai.model import ActorCritic, build_actor_critic, obs_to_torch, ObsNormalizer, PolicyConfig
from padai.model.checkpoint import load_checkpoint, save_checkpoint

Obs = dict[str, torch.Tensor]


@dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters and run settings of PPO (defaults: CleanRL's for continuous actions,
    with episodes of tens of decisions)."""

    total_steps: int = 1_000_000
    """Environment steps (decisions) to train for, summed over the parallel environments;
    rounded down to whole batches."""
    num_envs: int = 8
    """Parallel environments."""
    num_steps: int = 128
    """Steps per environment per rollout; a batch is num_envs * num_steps transitions."""
    learning_rate: float = 3e-4
    """Adam learning rate (at the start, if annealed)."""
    anneal_lr: bool = True
    """Anneal the learning rate linearly to 0 over total_steps."""
    gamma: float = 0.99
    """Discount factor per decision."""
    gae_lambda: float = 0.95
    """Lambda of generalised advantage estimation."""
    num_minibatches: int = 4
    """Minibatches per epoch; must divide the batch size."""
    update_epochs: int = 10
    """Passes over the batch per update."""
    norm_adv: bool = True
    """Normalise advantages within each minibatch."""
    clip_coef: float = 0.2
    """Clipping range of the probability ratio (and of the value change, if clip_vloss)."""
    clip_vloss: bool = True
    """Clip the value loss as PPO's reference implementation does."""
    ent_coef: float = 0.0
    """Weight of the entropy bonus."""
    vf_coef: float = 0.5
    """Weight of the value loss."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clipping."""
    target_kl: float | None = None
    """Stop an update's epochs early once the approximate KL exceeds this (None: never)."""
    seed: int = 1
    """Seeds python, numpy, torch and (derived) every environment."""
    torch_deterministic: bool = True
    """torch.use_deterministic_algorithms during training."""
    norm_obs: bool = False
    """Normalise observations with running statistics (stored in checkpoints)."""
    norm_obs_keys: tuple[str, ...] = ('ego_state',)
    """Observation keys normalised when norm_obs (see padai.model.normalize.NORMALISABLE)."""
    async_envs: bool = True
    """Environments in subprocesses (AsyncVectorEnv, spawn) rather than in this process."""
    eval_every: int = 10_000
    """Environment steps between evaluations of the deterministic policy (0: only at the
    end). At the 40-70 steps/s of the shipped policies' runs on a CPU (models/*/TRAINING.md),
    every 2 to 4 minutes: a run of minutes is evaluated along the way, and an evaluation
    (eval_episodes episodes, seconds) costs a few percent of it."""
    eval_episodes: int = 10
    """Episodes per evaluation."""
    eval_seed: int = 1_000_000
    """Evaluation episode k is reset with seed eval_seed + k, apart from training's seeds."""
    checkpoint_every: int = 0
    """Environment steps between numbered checkpoints (0: at each evaluation); last.pt is
    always written at the end and best.pt at the best evaluation."""
    tensorboard: bool = True
    """Also write TensorBoard event files (the CSV is always written)."""
    device: str = 'cpu'
    """torch device of the learner."""

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.num_minibatches

    @property
    def num_updates(self) -> int:
        return self.total_steps // self.batch_size

    def learning_rate_at(self, step: int) -> float:
        """The learning rate after `step` environment steps: annealed linearly to 0 over
        total_steps where anneal_lr, else constant."""
        return self.learning_rate * (1.0 - step / self.total_steps if self.anneal_lr else 1.0)

    def __post_init__(self):
        if self.batch_size % self.num_minibatches:
            raise ValueError(f'num_minibatches ({self.num_minibatches}) must divide the batch '
                             f'size num_envs * num_steps ({self.batch_size})')
        if self.eval_episodes < 1:
            raise ValueError(f'eval_episodes: expected at least 1, got {self.eval_episodes}')
        if self.total_steps < self.batch_size:
            raise ValueError(f'total_steps ({self.total_steps}) is less than one batch '
                             f'({self.batch_size})')


# --- environments -------------------------------------------------------------------------

def make_vector_env(make_env: Callable[[], gym.Env], num_envs: int,
                    asynchronous: bool) -> gym.vector.VectorEnv:
    """`num_envs` copies with same-step autoreset (see the module docstring). `make_env` must
    be picklable for the asynchronous (spawned subprocesses) case."""
    fns = [make_env] * num_envs
    if asynchronous:
        return AsyncVectorEnv(fns, context='spawn', autoreset_mode=AutoresetMode.SAME_STEP)
    return SyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP)


def env_seeds(seed: int, start_step: int, n: int) -> list[int]:
    """Distinct reset seeds of the n training environments, from the run's seed and the step it
    starts (or resumes) at, so that a resumed run does not replay its first episodes."""
    return [int(s) for s in np.random.SeedSequence([seed, start_step]).generate_state(n)]


def stack_obs(items: list[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """A list of single observations -> one batched observation."""
    return {k: np.stack([o[k] for o in items]) for k in items[0]}


# --- rollout storage and GAE ------------------------------------------------------------------

class RolloutBuffer:
    """Preallocated storage of one rollout: T = num_steps by N = num_envs transitions."""

    def __init__(self, example_obs: Obs, num_steps: int, num_envs: int, action_dim: int,
                 device: str | torch.device):
        t, n = num_steps, num_envs

        def zeros(*shape, dtype=torch.float32):
            return torch.zeros((t, n) + shape, dtype=dtype, device=device)

        self.obs = {k: zeros(*v.shape[1:], dtype=v.dtype) for k, v in example_obs.items()}
        self.actions = zeros(action_dim)
        self.logprobs, self.rewards, self.values = zeros(), zeros(), zeros()
        self.dones, self.final_values = zeros(), zeros()

    def flat_obs(self) -> Obs:
        """Observations with time and env merged: [T * N, ...]."""
        return {k: v.reshape((-1,) + v.shape[2:]) for k, v in self.obs.items()}


def compute_gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor,
                final_values: torch.Tensor, next_value: torch.Tensor, gamma: float,
                gae_lambda: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a rollout.

    rewards, values, dones, final_values: [T, N]; next_value [N]: V of the observation after
    the last step. delta_t = r_t + gamma * (V(s_t+1) (1 - done_t) + final_value_t) - V(s_t),
    A_t = delta_t + gamma lambda (1 - done_t) A_t+1. Returns (advantages, returns), [T, N].
    """
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(rewards.shape[0])):
        following = next_value if t == rewards.shape[0] - 1 else values[t + 1]
        not_done = 1.0 - dones[t]
        delta = rewards[t] + gamma * (following * not_done + final_values[t]) - values[t]
        last = delta + gamma * gae_lambda * not_done * last
        advantages[t] = last
    return advantages, advantages + values


@torch.no_grad()
def collect_rollout(envs: gym.vector.VectorEnv, agent: ActorCritic, normalizer: ObsNormalizer,
                    buf: RolloutBuffer, next_obs: Obs, stats: EpisodeStats, update_norm: bool,
                    device: str | torch.device,
                    on_step: Callable[[int], None] | None = None) -> Obs:
    """Fill `buf` with num_steps steps of every env from `next_obs` (normalised); returns the
    (normalised) observation that follows the last step. `on_step(k)`: called after the k-th
    step (1-based) of the vector env."""
    for step in range(buf.rewards.shape[0]):
        for key, value in next_obs.items():
            buf.obs[key][step] = value
        out = agent.act(next_obs)
        buf.actions[step] = out.action
        buf.logprobs[step], buf.values[step] = out.logprob, out.value

        action = out.action.clamp(-1.0, 1.0).cpu().numpy()
        raw, reward, terminated, truncated, infos = envs.step(action)
        done = terminated | truncated
        buf.rewards[step] = torch.as_tensor(reward, dtype=torch.float32, device=device)
        buf.dones[step] = torch.as_tensor(done, dtype=torch.float32, device=device)

        # Time-limit truncation: bootstrap from the value of the episode's real last state.
        cut = np.flatnonzero(truncated & ~terminated)
        buf.final_values[step] = 0.0
        if cut.size:
            final = stack_obs([infos['final_obs'][i] for i in cut])
            buf.final_values[step, torch.as_tensor(cut)] = agent.value(
                normalizer(obs_to_torch(final, device)))

        stats.record(reward, terminated, truncated, infos)

        raw_t = obs_to_torch(raw, device)
        if update_norm:
            normalizer.update(raw_t)
        next_obs = normalizer(raw_t)
        if on_step is not None:
            on_step(step + 1)
    return next_obs


# --- the PPO update -----------------------------------------------------------------------------

def ppo_update(agent: ActorCritic, optimizer: torch.optim.Optimizer, buf: RolloutBuffer,
               advantages: torch.Tensor, returns: torch.Tensor, cfg: PPOConfig
               ) -> dict[str, float]:
    """update_epochs passes of clipped-surrogate minibatch SGD over the rollout; losses/*."""
    b_obs = buf.flat_obs()
    b_actions = buf.actions.reshape(-1, buf.actions.shape[-1])  # [T * N, A]
    b_logprobs, b_values = buf.logprobs.reshape(-1), buf.values.reshape(-1)  # [T * N]
    b_advantages, b_returns = advantages.reshape(-1), returns.reshape(-1)  # [T * N]

    clipfracs, approx_kl, old_approx_kl = [], torch.tensor(0.0), torch.tensor(0.0)
    for _ in range(cfg.update_epochs):
        order = torch.randperm(cfg.batch_size)
        for start in range(0, cfg.batch_size, cfg.minibatch_size):
            mb = order[start:start + cfg.minibatch_size]
            newlogprob, entropy, newvalue = agent.evaluate_actions(
                {k: v[mb] for k, v in b_obs.items()}, b_actions[mb])
            logratio = newlogprob - b_logprobs[mb]
            ratio = logratio.exp()
            with torch.no_grad():
                old_approx_kl = (-logratio).mean()
                approx_kl = ((ratio - 1) - logratio).mean()
                clipfracs.append(((ratio - 1.0).abs() > cfg.clip_coef).float().mean().item())

            mb_adv = b_advantages[mb]
            if cfg.norm_adv:
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
            pg_loss = torch.max(-mb_adv * ratio,
                                -mb_adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()

            if cfg.clip_vloss:
                v_clipped = b_values[mb] + (newvalue - b_values[mb]).clamp(-cfg.clip_coef,
                                                                           cfg.clip_coef)
                v_loss = 0.5 * torch.max((newvalue - b_returns[mb]) ** 2,
                                         (v_clipped - b_returns[mb]) ** 2).mean()
            else:
                v_loss = 0.5 * ((newvalue - b_returns[mb]) ** 2).mean()

            entropy_loss = entropy.mean()
            loss = pg_loss - cfg.ent_coef * entropy_loss + cfg.vf_coef * v_loss
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), cfg.max_grad_norm)
            optimizer.step()
        if cfg.target_kl is not None and approx_kl > cfg.target_kl:
            break

    var_y = b_returns.var()
    explained_var = float('nan') if var_y == 0 else float(1 - (b_returns - b_values).var() / var_y)
    return {'losses/value_loss': v_loss.item(), 'losses/policy_loss': pg_loss.item(),
            'losses/entropy': entropy_loss.item(), 'losses/old_approx_kl': old_approx_kl.item(),
            'losses/approx_kl': approx_kl.item(), 'losses/clipfrac': float(np.mean(clipfracs)),
            'losses/explained_variance': explained_var}


# --- evaluation ---------------------------------------------------------------------------------

@torch.no_grad()
def evaluate_policy(agent: ActorCritic, normalizer: ObsNormalizer, env: gym.Env,
                    seeds: list[int], device: str | torch.device = 'cpu') -> dict[str, float]:
    """Episodes of the deterministic policy (the Gaussian's mean), one per seed; eval/*."""
    returns, lengths, outcomes = [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, steps, done, info = 0.0, 0, False, {}
        while not done:
            x = normalizer(obs_to_torch(stack_obs([obs]), device))
            action = agent.act(x, deterministic=True).action[0].clamp(-1.0, 1.0).cpu().numpy()
            obs, reward, terminated, truncated, info = env.step(action)
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
        outcomes.append(outcome_name(info.get('outcome', 'timeout' if truncated else '')))
    n = len(seeds)
    return {'eval/return': float(np.mean(returns)), 'eval/length': float(np.mean(lengths)),
            'eval/success_rate': outcomes.count('success') / n,
            'eval/collision_rate': outcomes.count('collision') / n}


# --- training -----------------------------------------------------------------------------------

@dataclass
class TrainResult:
    """Where a training run left its files, and how it ended."""

    global_step: int
    last_checkpoint: Path
    best_checkpoint: Path | None
    scalars_csv: Path
    curve_png: Path
    last_eval: dict[str, float]


def _crossed(every: int, step: int, batch: int) -> bool:
    """Did the last batch carry the step count past a multiple of `every` (0: never)?"""
    return every > 0 and step // every > (step - batch) // every


# What `train` reads from the checkpoint it resumes.
RESUME_KEYS = ('model', 'optimizer', 'obs_norm', 'obs_norm_keys', 'obs_shapes', 'policy_config',
               'global_step', 'update', 'torch_rng_state', 'eval', 'best_eval')


def _check_resumable(ckpt: dict, path: Path, obs_shapes: dict, policy_cfg: PolicyConfig,
                     norm_keys: list[str]) -> None:
    """A checkpoint can be resumed only into the same model, observation and normalisation."""
    missing = [key for key in RESUME_KEYS if key not in ckpt]
    if missing:
        raise ValueError(f'{path}: a checkpoint without {", ".join(missing)}, which resuming '
                         'needs')
    if {k: tuple(v) for k, v in ckpt['obs_shapes'].items()} != obs_shapes:
        raise ValueError(f'{path}: trained on observation shapes {ckpt["obs_shapes"]}, the '
                         f'environment gives {obs_shapes}')
    if ckpt['policy_config'] != to_plain(asdict(policy_cfg)):
        raise ValueError(f'{path}: trained with {ckpt["policy_config"]}, asked to resume with '
                         f'{to_plain(asdict(policy_cfg))}')
    if list(ckpt['obs_norm_keys']) != norm_keys:
        raise ValueError(f'{path}: observation normalisation of {ckpt["obs_norm_keys"]}, asked '
                         f'to resume with {norm_keys}')


def write_checkpoint(path: Path, agent: ActorCritic, optimizer: torch.optim.Optimizer,
                     normalizer: ObsNormalizer, cfg: PPOConfig, policy_cfg: PolicyConfig,
                     env_meta: Mapping[str, Any] | None, obs_shapes: Mapping[str, tuple],
                     global_step: int, update: int, last_eval: Mapping[str, float],
                     best_eval: tuple[float, float] | None) -> Path:
    """A training checkpoint (`padai.model.checkpoint`) of this state of a run, whichever
    engine trained it (this loop, or RLlib's in `padai.learning.rllib_engine`)."""
    return save_checkpoint(
        path, model=agent.state_dict(), optimizer=optimizer.state_dict(),
        obs_norm=normalizer.state_dict(), obs_norm_keys=list(normalizer.stats.keys()),
        ppo_config=to_plain(asdict(cfg)), policy_config=to_plain(asdict(policy_cfg)),
        env=to_plain(dict(env_meta or {})), obs_shapes=to_plain(dict(obs_shapes)),
        action_dim=agent.action_dim, seed=cfg.seed, global_step=global_step, update=update,
        torch_rng_state=torch.get_rng_state(), eval=dict(last_eval),
        best_eval=None if best_eval is None else list(best_eval))


class RunRecord:
    """What both engines keep of a run under `out_dir` (this loop, and RLlib's in
    `padai.learning.rllib_engine`): evaluations of the deterministic policy on `eval_env`
    with best.pt at the best (success rate, then return), numbered checkpoints at their
    cadence, last.pt, the scalar log (CSV and TensorBoard) and the training curve. The step and
    update counts, and the last and best evaluations, are kept here; `agent`, `optimizer` and
    `normalizer` are saved as they are when a checkpoint is written."""

    def __init__(self, out_dir: Path, cfg: PPOConfig, policy_cfg: PolicyConfig,
                 env_meta: Mapping[str, Any] | None, obs_shapes: Mapping[str, tuple],
                 agent: ActorCritic, optimizer: torch.optim.Optimizer,
                 normalizer: ObsNormalizer, eval_env: gym.Env,
                 device: str | torch.device = 'cpu'):
        self.out_dir, self.cfg, self.policy_cfg = Path(out_dir), cfg, policy_cfg
        self.env_meta, self.obs_shapes = env_meta, obs_shapes
        self.agent, self.optimizer, self.normalizer = agent, optimizer, normalizer
        self.eval_env, self.device = eval_env, device
        self.global_step, self.update = 0, 0
        self.best_eval: tuple[float, float] | None = None
        self.last_eval: dict[str, float] = {}
        self.log: ScalarLog | None = None

    def resume(self, ckpt: Mapping[str, Any]) -> None:
        """Continue the counts and evaluations of a checkpoint's run."""
        self.global_step, self.update = int(ckpt['global_step']), int(ckpt['update'])
        self.last_eval = dict(ckpt['eval'])
        self.best_eval = None if ckpt['best_eval'] is None else tuple(ckpt['best_eval'])

    def open_log(self) -> ScalarLog:
        self.log = ScalarLog(self.out_dir, tensorboard=self.cfg.tensorboard)
        return self.log

    def checkpoint(self, path: Path) -> Path:
        return write_checkpoint(path, self.agent, self.optimizer, self.normalizer, self.cfg,
                                self.policy_cfg, self.env_meta, self.obs_shapes,
                                self.global_step, self.update, self.last_eval, self.best_eval)

    def evaluate(self) -> dict[str, float]:
        """eval/* of the deterministic policy now; best.pt if it is the best so far."""
        cfg = self.cfg
        self.agent.eval()
        self.last_eval = evaluate_policy(self.agent, self.normalizer, self.eval_env, [
            cfg.eval_seed + k for k in range(cfg.eval_episodes)], self.device)
        self.agent.train()
        key = (self.last_eval['eval/success_rate'], self.last_eval['eval/return'])
        if self.best_eval is None or key > self.best_eval:
            self.best_eval = key
            self.checkpoint(self.out_dir / BEST_CHECKPOINT)
        return self.last_eval

    def record(self, batch: int, scalars: dict[str, float], at_end: bool,
               progress: Callable[[int, dict[str, float]], None] | None) -> None:
        """After an update that brought `batch` steps (the counts already moved on): an
        evaluation where one is due (or `at_end`), checkpoints at their cadence, the scalars
        logged and passed to `progress`."""
        cfg, step = self.cfg, self.global_step
        if _crossed(cfg.eval_every, step, batch) or at_end:
            scalars.update(self.evaluate())
            if cfg.checkpoint_every == 0:
                self.checkpoint(step_checkpoint(self.out_dir, step))
        if _crossed(cfg.checkpoint_every, step, batch):
            self.checkpoint(step_checkpoint(self.out_dir, step))
        self.log.add(step, scalars)
        if progress is not None:
            progress(step, scalars)

    def finish(self) -> TrainResult:
        """last.pt, the log closed and the curve drawn."""
        last = self.checkpoint(self.out_dir / LAST_CHECKPOINT)
        self.log.close()
        png = plot_training_curve(self.log.csv_path, self.out_dir / CURVE_PNG)
        best = self.out_dir / BEST_CHECKPOINT
        return TrainResult(self.global_step, last, best if best.exists() else None,
                           self.log.csv_path, png, self.last_eval)

    def close(self) -> None:
        if self.log is not None:
            self.log.close()


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def train(cfg: PPOConfig, make_env: Callable[[], gym.Env], out_dir: Path,
          policy_cfg: PolicyConfig = PolicyConfig(), resume: Path | None = None,
          env_meta: Mapping[str, Any] | None = None,
          progress: Callable[[int, dict[str, float]], None] | None = None,
          pretrain: Callable[[ActorCritic], dict[str, float]] | None = None,
          on_step: Callable[[int], None] | None = None) -> TrainResult:
    """Train the actor-critic with PPO on environments from `make_env` (a picklable zero-
    argument factory); write scalars, checkpoints and the training curve under `out_dir`.

    `resume`: a checkpoint to continue from (weights, optimizer, normaliser, step and torch RNG;
    the environments start fresh episodes, so a resumed run is not bit-identical to an
    uninterrupted one). `env_meta`: environment settings stored in checkpoints. `progress`:
    called after every update with (global_step, scalars), eval/* included after an
    evaluation. `pretrain`: called with the fresh actor-critic before the first rollout (not on
    resume), e.g. behaviour cloning (`padai.learning.teacher.kickstart`); its scalars are logged at
    step 0. `on_step`: called after every step of the vector env with the environment steps
    so far (the rollout's included), e.g. to move a progress bar between updates.
    """
    if pretrain is not None and resume is None and cfg.norm_obs:
        raise ValueError('pretrain: not with norm_obs (the cloning sees raw observations)')
    out_dir = Path(out_dir)
    _seed_everything(cfg.seed)
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(cfg.torch_deterministic)
    device = torch.device(cfg.device)

    envs = make_vector_env(make_env, cfg.num_envs, cfg.async_envs)
    eval_env = make_env()
    run: RunRecord | None = None
    try:
        obs_space = envs.single_observation_space
        obs_shapes = {k: tuple(s.shape) for k, s in obs_space.spaces.items()}
        action_dim = int(np.prod(envs.single_action_space.shape))
        agent = build_actor_critic(obs_shapes, action_dim, policy_cfg).to(device)
        optimizer = torch.optim.Adam(agent.parameters(), lr=cfg.learning_rate, eps=1e-5)
        normalizer = ObsNormalizer(obs_shapes, cfg.norm_obs_keys if cfg.norm_obs else ())
        normalizer.to(device)
        run = RunRecord(out_dir, cfg, policy_cfg, env_meta, obs_shapes, agent, optimizer,
                        normalizer, eval_env, device)

        if resume is not None:
            ckpt = load_checkpoint(resume)
            _check_resumable(ckpt, resume, obs_shapes, policy_cfg, list(normalizer.stats))
            agent.load_state_dict(ckpt['model'])
            optimizer.load_state_dict(ckpt['optimizer'])
            normalizer.load_state_dict(ckpt['obs_norm'])
            torch.set_rng_state(ckpt['torch_rng_state'])
            run.resume(ckpt)

        log = run.open_log()
        if pretrain is not None and resume is None:
            log.add(run.global_step, {**pretrain(agent), **run.evaluate()})

        raw, _ = envs.reset(seed=env_seeds(cfg.seed, run.global_step, cfg.num_envs))
        raw_t = obs_to_torch(raw, device)
        if cfg.norm_obs:
            normalizer.update(raw_t)
        next_obs = normalizer(raw_t)
        buf = RolloutBuffer(next_obs, cfg.num_steps, cfg.num_envs, action_dim, device)
        stats = EpisodeStats(cfg.num_envs)
        start_time, start_step = time.monotonic(), run.global_step

        def rollout_step(k: int) -> None:  # after the k-th vector step of this rollout
            on_step(run.global_step + k * cfg.num_envs)

        while run.global_step + cfg.batch_size <= cfg.total_steps:
            lr = cfg.learning_rate_at(run.global_step)
            optimizer.param_groups[0]['lr'] = lr

            next_obs = collect_rollout(envs, agent, normalizer, buf, next_obs, stats,
                                       cfg.norm_obs, device,
                                       None if on_step is None else rollout_step)
            with torch.no_grad():
                next_value = agent.value(next_obs)
            advantages, returns = compute_gae(buf.rewards, buf.values, buf.dones,
                                              buf.final_values, next_value, cfg.gamma,
                                              cfg.gae_lambda)
            scalars = ppo_update(agent, optimizer, buf, advantages, returns, cfg)
            run.global_step += cfg.batch_size
            run.update += 1

            sps = (run.global_step - start_step) / max(time.monotonic() - start_time, 1e-9)
            scalars.update(stats.scalars())
            scalars.update({'charts/learning_rate': lr, 'charts/SPS': sps})
            run.record(cfg.batch_size, scalars,
                       run.global_step + cfg.batch_size > cfg.total_steps, progress)
        return run.finish()
    finally:
        if run is not None:
            run.close()
        envs.close()
        eval_env.close()
        torch.use_deterministic_algorithms(was_deterministic)
