"""Training checkpoints: everything needed to resume training or to run the policy, stored so
that `torch.load(path, weights_only=True)` reads it (tensors and plain Python containers only).

Contents (format 1):
- `format`: 1; `code_version`: `git describe` of the source tree, or the package version;
- `model`, `optimizer`, `obs_norm`: state dicts of the actor-critic, its Adam optimizer and the
  observation normaliser (empty when normalisation is off), `obs_norm_keys` (list of the
  normalised observation keys);
- `ppo_config`, `policy_config`: the two configs as plain dicts; `env`: the environment's
  settings as plain data (whatever the trainer passed, e.g. scenario and ablation switches);
- `obs_shapes` (key -> shape without batch), `action_dim`: what the model was built for;
- `seed`, `global_step` (environment steps so far), `update` (PPO updates so far),
  `torch_rng_state` (a uint8 tensor), `eval` (the last evaluation's scalars, may be empty),
  `best_eval` ([success rate, return] of the best evaluation so far, or None).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import Any

import torch

from padai.config import to_plain
from padai.model import ActorCritic, build_actor_critic, ObsNormalizer, PolicyConfig
from padai.perception.observe import observation_shapes

FORMAT = 1


def code_version() -> str:
    """`git describe --always --dirty` of the tree this module lies in, else the package
    version, else 'unknown'."""
    try:
        out = subprocess.run(['git', 'describe', '--always', '--dirty', '--tags'],
                             cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version('padai')
    except PackageNotFoundError:
        return 'unknown'


def save_checkpoint(path: Path, **contents: Any) -> Path:
    """Write a checkpoint atomically (a temporary file, then a rename). `contents` are the
    fields of the module docstring; `format` and `code_version` are added here."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ckpt = {'format': FORMAT, 'code_version': code_version(), **contents}
    tmp = path.with_name(path.name + '.tmp')
    torch.save(ckpt, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: Path) -> dict:
    """Read a checkpoint with the weights-only unpickler (no code runs); check its format."""
    ckpt = torch.load(Path(path), map_location='cpu', weights_only=True)
    if not isinstance(ckpt, dict) or ckpt.get('format') != FORMAT:
        raise ValueError(f'{path}: not a padai checkpoint of format {FORMAT}')
    return ckpt


def policy_config_of(ckpt: dict) -> PolicyConfig:
    """The PolicyConfig a checkpoint was trained with."""
    return PolicyConfig(**ckpt['policy_config'])


def policy_from_checkpoint(ckpt: dict | Path) -> tuple[ActorCritic, ObsNormalizer]:
    """The trained actor-critic (in eval mode) and its observation normaliser."""
    if not isinstance(ckpt, dict):
        ckpt = load_checkpoint(ckpt)
    shapes = {k: tuple(v) for k, v in ckpt['obs_shapes'].items()}
    agent = build_actor_critic(shapes, ckpt['action_dim'], policy_config_of(ckpt))
    agent.load_state_dict(ckpt['model'])
    normalizer = ObsNormalizer(shapes, keys=ckpt['obs_norm_keys'])
    normalizer.load_state_dict(ckpt['obs_norm'])
    return agent.eval(), normalizer.eval()


def initial_checkpoint(path: Path, env: Any, policy_config: PolicyConfig = PolicyConfig(),
                       seed: int = 0) -> Path:
    """A checkpoint of a freshly initialised, untrained policy (torch seeded with `seed`) for
    the environment settings `env` (an `EnvConfig`), without observation normalisation: for
    benchmarks and tests of the machinery around a policy before a trained one exists."""
    shapes = {k: shape for k, (shape, _) in observation_shapes(env.observation).items()}
    action_dim = 2  # (v_xe, d_ye), smp.EndConditions
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        agent = build_actor_critic(shapes, action_dim, policy_config)
    optimizer = torch.optim.Adam(agent.parameters())
    normalizer = ObsNormalizer(shapes, keys=())
    return save_checkpoint(
        path, model=agent.state_dict(), optimizer=optimizer.state_dict(),
        obs_norm=normalizer.state_dict(), obs_norm_keys=[], ppo_config={},
        policy_config=to_plain(policy_config), env=to_plain(env), obs_shapes=to_plain(shapes),
        action_dim=action_dim, seed=seed, global_step=0, update=0,
        torch_rng_state=torch.get_rng_state(), eval={}, best_eval=None)
