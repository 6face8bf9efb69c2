"""Where an RLlib iteration's time goes (issue 18, docs/distributed.md): for 1 and 2 env runners,
the crossroad with the shipped PPO configuration (8 environments, batch 1024, 4 minibatches,
10 epochs), the wall time of `Algorithm.train()` split into the learner's update (timed
around `LearnerGroup.update`) and the rest (sampling by the env runners, the weight sync and
RLlib's bookkeeping). One warm-up iteration is left out of the means.

    python scripts/rllib_costs.py [--iterations 3] [--runners 1 2] \
        [--json results/engines/costs.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def measure(runners: int, iterations: int) -> dict:
    from ray.tune.registry import register_env

    from padai.decision.policy_io import EnvConfig
    from padai.learning import rllib_engine
    from padai.learning.ppo import PPOConfig
    from padai.model import PolicyConfig

    cfg = PPOConfig(total_steps=1024 * (iterations + 1))
    ray_cfg = rllib_engine.RayConfig(num_env_runners=runners)
    register_env(rllib_engine.ENV_NAME, rllib_engine._env_creator)
    algo = rllib_engine.rllib_config(cfg, EnvConfig(scenario='crossroad'), PolicyConfig(),
                                     ray_cfg).build_algo()
    learn_s: list[float] = []
    update = algo.learner_group.update

    def timed_update(*args, **kwargs):
        t0 = time.perf_counter()
        out = update(*args, **kwargs)
        learn_s.append(time.perf_counter() - t0)
        return out

    algo.learner_group.update = timed_update
    iteration_s, steps = [], []
    try:
        for _ in range(iterations + 1):
            before = len(learn_s)
            t0 = time.perf_counter()
            result = algo.train()
            iteration_s.append(time.perf_counter() - t0)
            steps.append(int(result['env_runners']['num_env_steps_sampled']))
            assert len(learn_s) == before + 1
    finally:
        algo.stop()
    it, learn = np.array(iteration_s[1:]), np.array(learn_s[1:])
    batch = float(np.mean(steps[1:]))
    rest = it - learn
    return {'env_runners': runners, 'batch': batch, 'iteration_s': float(it.mean()),
            'learner_s': float(learn.mean()), 'sampling_and_rest_s': float(rest.mean()),
            'env_steps_per_s': batch / float(it.mean()),
            'sampling_steps_per_s': batch / float(rest.mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--iterations', type=int, default=3, help='measured iterations per setting')
    p.add_argument('--runners', type=int, nargs='+', default=[1, 2])
    p.add_argument('--json', type=Path, default=None, help='write the figures here')
    args = p.parse_args()
    from padai.ray_cluster import start_ray

    start_ray()
    rows = [measure(n, args.iterations) for n in args.runners]
    print(f'{"runners":>7} {"batch":>6} {"iteration":>10} {"learner":>8} {"sampling+rest":>14} '
          f'{"steps/s":>8} {"sampling steps/s":>17}')
    for r in rows:
        print(f'{r["env_runners"]:>7} {r["batch"]:>6.0f} {r["iteration_s"]:>9.2f}s '
              f'{r["learner_s"]:>7.2f}s {r["sampling_and_rest_s"]:>13.2f}s '
              f'{r["env_steps_per_s"]:>8.1f} {r["sampling_steps_per_s"]:>17.1f}')
    if args.json is not None:
        machine = {'processor': platform.processor() or platform.machine(),
                   'cores': os.cpu_count(), 'python': platform.python_version()}
        args.json.write_text(json.dumps({'machine': machine, 'rows': rows}, indent=2) + '\n')
        print(f'wrote {args.json}')


if __name__ == '__main__':
    main()
