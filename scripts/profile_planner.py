"""Profile one closed-loop episode of a registered planner with cProfile.

    python scripts/profile_planner.py --planner soap --scenario overtake --mode none --seed 1000
        [--sort cumulative] [--lines 45]

Prints the episode's outcome, wall time and plan calls, then the profile (the figures of
docs/soap.md's "Planning time" section came from this with the defaults below).
"""

import argparse
import cProfile
import pstats
import time

from padai.evaluation.evaluate import run_one
from padai.planners import make_planner
from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--planner', default='soap')
    p.add_argument('--checkpoint', default=None, help='for planners that take one (padai)')
    p.add_argument('--scenario', default='overtake')
    p.add_argument('--mode', default='none')
    p.add_argument('--seed', type=int, default=1000)
    p.add_argument('--sort', default='cumulative', help='pstats sort key')
    p.add_argument('--lines', type=int, default=45, help='profile rows to print')
    args = p.parse_args()
    planner = make_planner(args.planner, args.checkpoint)
    sim = Simulator(load_scenario(args.scenario))
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    run, plan_times = run_one(sim, planner, 0, args.mode, args.seed)
    profile.disable()
    print(f'{args.planner} / {args.scenario} / {args.mode} / seed {args.seed}: {run}')
    print(f'{time.perf_counter() - start:.1f} s under the profiler, {len(plan_times)} plan calls')
    pstats.Stats(profile).sort_stats(args.sort).print_stats(args.lines)


if __name__ == '__main__':
    main()
