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

A file is untrusted input: `load_checkpoint` and `check_policy` turn whatever is wrong with one
(junk, a cut-off or empty file, a pickle that would run code, a missing key, a state dict that
does not fit the model its configs describe) into a one-line ConfigError naming the file.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import warnings
from pathlib import Path
from typing import Any

import torch

from padai.config import clip, ConfigError, from_plain, QUOTE_LIMIT, quote, to_plain
from padai.model import ActorCritic, build_actor_critic, ObsNormalizer, PolicyConfig
from padai.perception.observe import observation_shapes

FORMAT = 1
POLICY_KEYS = ('model', 'obs_norm', 'obs_norm_keys', 'policy_config', 'obs_shapes', 'action_dim')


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
    """Read a checkpoint with the weights-only unpickler (no code runs); check its format.
    ConfigError `<file>: cannot be read as a checkpoint (<why>)` or `<file>: not a padai
    checkpoint ...`."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # torch's notes on odd pickles; a refusal says more
            ckpt = torch.load(Path(path), map_location='cpu', weights_only=True)
    except OSError as err:
        raise ConfigError(f'{path}: cannot read: {err.strerror}') from None
    except Exception as err:  # junk fails in many ways: EOFError, UnpicklingError, RuntimeError
        raise ConfigError(f'{path}: cannot be read as a checkpoint ({_why_unreadable(err)})'
                          ) from None
    if not isinstance(ckpt, dict) or ckpt.get('format') != FORMAT:
        what = (f'a {type(ckpt).__name__}' if not isinstance(ckpt, dict) else
                'no format' if 'format' not in ckpt else f'format {quote(ckpt["format"])}')
        raise ConfigError(f'{path}: not a padai checkpoint of format {FORMAT} ({what})')
    return ckpt


def _why_unreadable(err: Exception) -> str:
    """torch.load's complaint about a file, in a few words."""
    if isinstance(err, EOFError):
        return 'empty or cut short'
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    if isinstance(err, pickle.UnpicklingError):
        # torch wraps the unpickler's reason in paragraphs of advice; the reason names what
        # it met ('Unsupported operand 171', 'Trying to load unsupported GLOBAL posix.system')
        reason = next((line for line in lines if line.startswith(('Unsupported', 'Trying'))),
                      None)
        return 'refused by the weights-only unpickler' + (f': {clip(reason)}' if reason else '')
    return clip(lines[0].split('. ')[0] if lines else type(err).__name__, 2 * QUOTE_LIMIT)


def policy_config_of(ckpt: dict) -> PolicyConfig:
    """The PolicyConfig a checkpoint was trained with; ValueError naming the field where its
    `policy_config` holds none."""
    return from_plain(PolicyConfig, ckpt['policy_config'], 'policy_config')


def check_policy(ckpt: dict, file: str | Path) -> None:
    """ConfigError, one line naming `file` and the key, unless the checkpoint holds a policy
    that `policy_from_checkpoint` builds: `POLICY_KEYS` of the right types, and state dicts
    with exactly the tensors, of the same shapes, that the model and normaliser built from its
    configs hold. The model is built on the meta device (shapes, no memory), so a checkpoint
    that describes a huge one costs nothing."""
    def fail(key: str, expected: str, got: Any) -> None:
        raise ConfigError(f'{file}: {key}: expected {expected}, got {quote(got)}')

    missing = [key for key in POLICY_KEYS if key not in ckpt]
    if missing:
        raise ConfigError(f'{file}: {missing[0]}: missing (a policy checkpoint holds '
                          f'{", ".join(POLICY_KEYS)})')
    shapes, action_dim = ckpt['obs_shapes'], ckpt['action_dim']
    if not isinstance(shapes, dict) or not shapes or not all(
            isinstance(k, str) and isinstance(v, (list, tuple)) and v and all(
                isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in v)
            for k, v in shapes.items()):
        fail('obs_shapes', 'observation keys and their shapes (lists of sizes)', shapes)
    if isinstance(action_dim, bool) or not isinstance(action_dim, int) or action_dim < 1:
        fail('action_dim', 'a positive integer', action_dim)
    names = ckpt['obs_norm_keys']
    if not isinstance(names, list) or not all(isinstance(k, str) for k in names):
        fail('obs_norm_keys', 'a list of observation keys', names)
    try:
        config = policy_config_of(ckpt)
    except ValueError as err:
        raise ConfigError(f'{file}: {err}') from None
    try:
        with torch.device('meta'):
            agent = build_actor_critic(shapes, action_dim, config)
            normalizer = ObsNormalizer(shapes, keys=names)
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise ConfigError(f'{file}: no policy can be built from its obs_shapes, policy_config '
                          f'and obs_norm_keys ({clip(err, 2 * QUOTE_LIMIT)})') from None
    for key, module in (('model', agent), ('obs_norm', normalizer)):
        state, expected = ckpt[key], module.state_dict()
        if not isinstance(state, dict):
            fail(key, 'a state dict (names and tensors)', state)
        for name in [n for n in expected if n not in state] + [n for n in state
                                                                if n not in expected]:
            what = 'missing' if name in expected else 'in no module of the policy'
            raise ConfigError(f'{file}: {key}.{clip(str(name))}: {what} (the model of its '
                              'obs_shapes, policy_config and obs_norm_keys)')
        for name, want in expected.items():
            got = state[name]
            if not isinstance(got, torch.Tensor):
                fail(f'{key}.{name}', 'a tensor', got)
            if got.shape != want.shape:
                fail(f'{key}.{name}', f'a tensor of shape {list(want.shape)}', list(got.shape))


def policy_from_checkpoint(ckpt: dict | Path, file: str | Path = 'checkpoint'
                           ) -> tuple[ActorCritic, ObsNormalizer]:
    """The trained actor-critic (in eval mode) and its observation normaliser. ConfigError
    naming `file` (the path, when `ckpt` is one) for a checkpoint without a policy
    (`check_policy`)."""
    if not isinstance(ckpt, dict):
        ckpt, file = load_checkpoint(ckpt), ckpt
    check_policy(ckpt, file)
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
