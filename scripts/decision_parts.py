"""Time the parts of the Pad-AI planner's decision, closed loop, with the shipped policies.

    python scripts/decision_parts.py [--episodes 16] [--scenarios overtake crossroad]

Per scenario, p50 / p90 / p99 [ms] of each part of `PadaiPlanner._decide` (the observation,
`policy_observation`; the ONNX policy call; the primitive, `action_primitive`; its first check
by the safety mechanism, `PrimitiveRunner`) and of the whole decision, over the decisions of
`--episodes` episodes (modes cycled, seeds from 0); then the policy call again, back to back on
the observations of one episode (warm caches), with their mean numbers of real polylines and
vectors. The parts are timed by wrapping the names `padai.planners.padai_planner` calls, so
the planner runs unchanged (the wrappers add a few microseconds each). Pin it to a core
(`taskset -c 1`) on an otherwise idle machine.
"""

import argparse
import time

import numpy as np

import padai.planners.padai_planner as planner_module
from padai.evaluation.evaluate import episode_jobs, run_one
from padai.shipped import shipped_policy
from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario

PARTS = {'observation': 'policy_observation', 'primitive': 'action_primitive',
         'safety check': 'PrimitiveRunner'}


def timed(fn, times: list[float]):
    def call(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        times.append(time.perf_counter() - t0)
        return out
    return call


def ms(times: list[float]) -> str:
    p50, p90, p99 = np.percentile(np.asarray(times) * 1e3, [50, 90, 99])
    return f'{p50:7.3f} {p90:7.3f} {p99:7.3f}'


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--episodes', type=int, default=16)
    p.add_argument('--scenarios', nargs='+', default=['overtake', 't_intersection', 'crossroad'])
    args = p.parse_args()
    print(f'{"scenario":<15} {"part":<13} {"n":>5} {"p50":>7} {"p90":>7} {"p99":>7}  [ms]')
    for name in args.scenarios:
        times = {part: [] for part in (*PARTS, 'policy', 'decision')}
        originals = {attr: getattr(planner_module, attr) for attr in PARTS.values()}
        for part, attr in PARTS.items():
            setattr(planner_module, attr, timed(originals[attr], times[part]))
        try:
            planner = planner_module.PadaiPlanner(str(shipped_policy(name)))
            policy = planner.policy
            planner.policy = timed(policy, times['policy'])
            sc = load_scenario(name)
            sim = Simulator(sc)
            for job in episode_jobs(sc.mode_names, args.episodes, 0):
                run_one(sim, planner, *job)
                times['decision'] += [d.compute_s for d in planner.decisions]
        finally:
            for attr, fn in originals.items():
                setattr(planner_module, attr, fn)
        for part, values in times.items():
            print(f'{name:<15} {part:<13} {len(values):>5} {ms(values)}')
        # The policy call back to back on one episode's observations (warm caches).
        planner.policy = policy
        seen = []
        decide = planner._decide

        def keep(obs, *proposal):
            decide(obs, *proposal)
            seen.append({k: v[None] for k, v in planner.last_input.items()})
        planner._decide = keep
        run_one(sim, planner, *episode_jobs(sc.mode_names, 1, 0)[0])
        warm = []
        for _ in range(5):
            for x in seen:
                t0 = time.perf_counter()
                policy(x)
                warm.append(time.perf_counter() - t0)
        polylines = np.mean([x['polyline_mask'].sum() for x in seen])
        vectors = np.mean([x['vector_mask'].sum() for x in seen])
        print(f'{name:<15} {"policy, warm":<13} {len(warm):>5} {ms(warm)}  ({polylines:.1f} '
              f'real polylines, {vectors:.0f} real vectors)')


if __name__ == '__main__':
    main()
