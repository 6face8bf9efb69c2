"""Digest and warm timing of the decision's numpy parts: the primitive and the observation.

    taskset -c 1 python scripts/decision_digest.py [--episodes 4]
    PYTHONPATH=OTHER_CHECKOUT/src:$PYTHONPATH taskset -c 1 python scripts/decision_digest.py

Records every `generate` (the motion primitive) and `policy_observation` call of the shipped
Pad-AI policies' episodes (`--episodes` per scenario, modes cycled, seeds from 0), then replays
them: a SHA-256 over every output array (the primitive's samples and feasibility, the
observation's arrays), which must not change when these parts are made faster, and the warm
time per call, p50 / p90 / p99 [us], over five passes. Run it alternately with another
checkout's `src/` first on PYTHONPATH to compare two versions on the same minutes of this
machine, whose speed drifts (docs/training_speed.md).
"""

import argparse
import hashlib
import time

import numpy as np

import padai.decision.policy_io as policy_io
import padai.decision.primitives as primitives
import padai.planners.padai_planner as planner_module
from padai.evaluation.evaluate import episode_jobs, run_one
from padai.shipped import shipped_policy
from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario

PRIMITIVE_FIELDS = ('t_s', 's_m', 's_dot_mps', 'd_m', 'd_dot_mps', 'x_m', 'y_m', 'yaw_rad',
                    'v_mps', 'a_mps2')


def record(episodes: int) -> tuple[list, list]:
    """The (args, kwargs) of every generate and policy_observation call of the episodes."""
    prims, observations = [], []
    generate, observe = primitives.generate, planner_module.policy_observation

    def keep_generate(*args, **kwargs):
        prims.append((args, kwargs))
        return generate(*args, **kwargs)

    def keep_observation(obs, history, cfg):
        observations.append(((obs, list(history), cfg), {}))
        return observe(obs, history, cfg)
    policy_io.generate, planner_module.policy_observation = keep_generate, keep_observation
    try:
        for name in ('overtake', 't_intersection', 'crossroad'):
            planner = planner_module.PadaiPlanner(str(shipped_policy(name)))
            sc = load_scenario(name)
            sim = Simulator(sc)
            for job in episode_jobs(sc.mode_names, episodes, 0):
                run_one(sim, planner, *job)
    finally:
        policy_io.generate, planner_module.policy_observation = generate, observe
    return prims, observations


def digest_primitive(h, prim) -> None:
    for field in PRIMITIVE_FIELDS:
        h.update(np.ascontiguousarray(getattr(prim, field)).tobytes())
    h.update(np.abs(prim.curvature_1pm).tobytes())  # the sign of a zero curvature is no number
    h.update(str(prim.infeasible).encode())


def digest_observation(h, x: dict) -> None:
    for key in sorted(x):
        h.update(x[key].tobytes())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--episodes', type=int, default=4)
    args = p.parse_args()
    prims, observations = record(args.episodes)
    parts = (('primitive', primitives.generate, prims, digest_primitive),
             ('observation', planner_module.policy_observation, observations,
              digest_observation))
    for name, fn, calls, digest in parts:
        h = hashlib.sha256()
        for a, k in calls:
            digest(h, fn(*a, **k))
        times = []
        for _ in range(5):
            for a, k in calls:
                t0 = time.perf_counter()
                fn(*a, **k)
                times.append(time.perf_counter() - t0)
        p50, p90, p99 = np.percentile(np.asarray(times) * 1e6, [50, 90, 99])
        print(f'{name:<12} {len(calls):>4} calls  digest {h.hexdigest()[:16]}  warm '
              f'p50 / p90 / p99 {p50:.0f} / {p90:.0f} / {p99:.0f} us')


if __name__ == '__main__':
    main()
