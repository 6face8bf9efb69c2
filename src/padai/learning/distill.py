"""One policy for several scenarios, distilled from one teacher policy per scenario.

The observation is scenario-agnostic (vectors in the ego frame, `padai.perception.vectors`), and
the shipped per-scenario policies share one network shape, so one student network can serve all
three scenarios. Policy distillation (Rusu et al., 2016) trains it without a new RL run: each
teacher drives its own scenario in `PadaiEnv` (its own env settings: T_exec, safety mechanism,
reward, sensor ranges), its executed action perturbed by Gaussian noise so that states off the
teacher's path get labels too (DART), every decision labelled with the teacher's clean,
deterministic action. The student's actor mean is fitted to all labels and its critic to the
discounted returns (`teacher.behaviour_clone`, as the scripted overtake teacher's kick-start).

    student = distill({'overtake': 'models/overtake/policy.pt', ...}, PretrainConfig(), out)

The collection and cloning settings are `teacher.PretrainConfig`'s (its `teacher`, a scripted
teacher's name, is not used: the labels come from the teacher policies).

The student's checkpoint is a normal policy checkpoint (`padai export`, `padai eval --planner
padai --checkpoint`, the ROS planner node); its env settings are the first teacher's, with the
other scenarios in `EnvConfig.also_scenarios`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from functools import partial
from pathlib import Path

import numpy as np
import torch

from padai.config import ConfigError, to_plain
from padai.decision.policy_io import env_config_of
from padai.learning.env import PadaiEnv
from padai.learning.teacher import (behaviour_clone, collect, Demonstrations, Labeler,
                                    PretrainConfig)
from padai.model import obs_to_torch
from padai.model.checkpoint import load_checkpoint, policy_from_checkpoint, save_checkpoint


def policy_labeler(checkpoint: Path) -> Labeler:
    """A trained policy's deterministic action on the policy observation (torch, batch 1)."""
    agent, normalizer = policy_from_checkpoint(Path(checkpoint))
    if normalizer.stats:
        raise ConfigError(f'{checkpoint}: a teacher with observation normalisation is not '
                          f'supported (the student sees raw observations)')

    def label(env: PadaiEnv, obs: dict) -> np.ndarray:
        with torch.no_grad():
            mean, _, _ = agent(obs_to_torch({k: v[None] for k, v in obs.items()}))
        return mean[0].double().numpy()

    return label


def _concat(demos: list[Demonstrations]) -> Demonstrations:
    return Demonstrations({k: np.concatenate([d.obs[k] for d in demos]) for k in demos[0].obs},
                          np.concatenate([d.actions for d in demos]),
                          np.concatenate([d.returns for d in demos]),
                          sum(d.successes for d in demos), sum(d.episodes for d in demos))


def distill(teachers: Mapping[str, Path], config: PretrainConfig, out: Path, seed: int = 1,
            gamma: float = 0.99, init: Path | None = None, log=print) -> dict[str, float]:
    """Collect each teacher's demonstrations on its scenario (the checkpoint's own env
    settings; scenario k from seed + k), clone them all into one student (initialised from
    `init`, else from the first teacher; critic on returns discounted by `gamma`) and write
    its checkpoint to `out`. Returns the cloning's scalars, with each scenario's teacher
    success rate under the noise and its number of samples."""
    if not teachers:
        raise ValueError('teachers: expected at least one scenario and checkpoint')
    ckpts = {name: load_checkpoint(Path(path)) for name, path in teachers.items()}
    (first_name, first_path), *others = teachers.items()
    first = ckpts[first_name]
    for name, ckpt in ckpts.items():
        for key in ('obs_shapes', 'policy_config', 'action_dim'):
            if ckpt[key] != first[key]:
                raise ConfigError(f"{teachers[name]}: {key}: differs from the first teacher's "
                                  f'({first_path}); one student needs one network shape')
    scalars, demos = {}, []
    for k, (name, path) in enumerate(teachers.items()):
        env_cfg = env_config_of(ckpts[name], path)
        if env_cfg.scenario != name:
            env_cfg = replace(env_cfg, scenario=name)
        t0 = time.perf_counter()
        got = collect(partial(PadaiEnv, env_cfg), config, seed + k, gamma,
                      label=policy_labeler(path))
        demos.append(got)
        scalars[f'distill/{name}/teacher_success_rate'] = got.successes / got.episodes
        scalars[f'distill/{name}/samples'] = float(len(got.actions))
        log(f'{name}: {len(got.actions)} decisions of {got.episodes} episodes, teacher success '
            f'{got.successes / got.episodes:.0%} under noise {config.action_noise} '
            f'({time.perf_counter() - t0:.0f} s)')
    student, _ = policy_from_checkpoint(Path(init or first_path))
    student.train()
    t0 = time.perf_counter()
    scalars |= behaviour_clone(student, _concat(demos), config, seed)
    log(f'cloned {len(demos)} scenarios into one student in {time.perf_counter() - t0:.0f} s: '
        f'actor MSE {scalars["pretrain/actor_mse"]:.4f}')
    env = to_plain(replace(env_config_of(first, first_path), scenario=first_name,
                           also_scenarios=tuple(name for name, _ in others)))
    ckpt = {k: v for k, v in first.items() if k not in ('format', 'code_version')}
    ckpt.update(model=student.state_dict(),
                optimizer=torch.optim.Adam(student.parameters()).state_dict(), env=env,
                global_step=0, update=0, eval={}, best_eval=None, seed=seed,
                distilled_from={name: str(path) for name, path in teachers.items()},
                distill_config=to_plain(config) | {'gamma': gamma}, distill_scalars=scalars)
    save_checkpoint(Path(out), **ckpt)
    return scalars
