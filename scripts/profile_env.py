"""Profile the learning environment with random actions (a `check_env`-style loop, one env).

    python scripts/profile_env.py --scenario crossroad [--steps 300] [--seed 0] [--lines 45]

Prints env steps (decisions) per second of an unprofiled loop, then the cProfile of a second
loop of the same length (docs/training_speed.md's environment breakdown came from this).
"""

import argparse
import cProfile
import pstats
import time

import numpy as np

from padai.decision.policy_io import EnvConfig
from padai.learning.env import PadaiEnv
from padai.tools.bench import random_decisions as run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--scenario', default='crossroad')
    p.add_argument('--steps', type=int, default=300)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--sort', default='cumulative', help='pstats sort key')
    p.add_argument('--lines', type=int, default=45, help='profile rows to print')
    args = p.parse_args()
    env = PadaiEnv(EnvConfig(scenario=args.scenario))
    rng = np.random.default_rng(args.seed)
    run(env, rng, 20)  # warm-up
    t0 = time.perf_counter()
    run(env, rng, args.steps)
    print(f'{args.scenario}: {args.steps / (time.perf_counter() - t0):.1f} env steps/s '
          '(random actions, unprofiled)')
    prof = cProfile.Profile()
    prof.runcall(run, env, rng, args.steps)
    pstats.Stats(prof).sort_stats(args.sort).print_stats(args.lines)


if __name__ == '__main__':
    main()
