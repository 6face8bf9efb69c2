"""How fast a scripted teacher drives through the primitives under a safety mechanism setting.

    python scripts/teacher_speed.py --scenario t_intersection --phantoms 1.15 [--phantom-memory]
        [--teacher soap] [--episodes 40] [--seed 2000] [--t-exec 1.0] [--horizon 1.0]

`padai.learning.teacher.evaluate_teacher` on `padai eval`'s episodes (modes cycled, seeds from
--seed; keep to validation seeds): success / collision / timeout rates and the mean speed of the
successes, one JSON line. It bounds what a policy trained under that mechanism can reach by
imitation: the teacher plans as the baseline would and the mechanism caps and terminates its
primitives as in training (docs/method.md, "Phantom vehicles in the hidden space").

The line also counts the mechanism's terminations of running primitives (`terminations`: by
reason, and whether the agent that triggered it was observed or a phantom) with the median
simulation time, ego speed and route position at them: where the mechanism costs the teacher
its speed.
"""

import argparse
import json
from collections import defaultdict
from dataclasses import replace

import numpy as np

from padai.decision import safety
from padai.decision.policy_io import EnvConfig
from padai.learning.teacher import evaluate_teacher, TEACHERS


def count_terminations() -> dict[str, list[tuple[float, float, float]]]:
    """Record every termination by the mechanism from now on: (reason, observed or phantom)
    -> [(t_s, ego speed, ego s)] (wraps `PrimitiveRunner._terminate`; a script's probe)."""
    seen: dict[str, list] = defaultdict(list)
    terminate = safety.PrimitiveRunner._terminate

    def counted(runner, obs, reason):
        agent = runner.verdict.agent_id
        who = ('' if agent is None or not reason.startswith('RSS')
               else ' (phantom)' if agent <= safety.PHANTOM_ID else ' (observed)')
        seen[reason.split(' (')[0] + who].append((obs.t_s, obs.ego.v_mps, obs.ego.s_m))
        return terminate(runner, obs, reason)
    safety.PrimitiveRunner._terminate = counted
    return seen


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='t_intersection')
    ap.add_argument('--teacher', default='soap', choices=sorted(TEACHERS))
    ap.add_argument('--phantoms', type=float, default=0.0,
                    help='SafetyConfig.phantom_speed_factor')
    ap.add_argument('--phantom-memory', action='store_true', help='SafetyConfig.phantom_memory')
    ap.add_argument('--episodes', type=int, default=40)
    ap.add_argument('--seed', type=int, default=2000)
    ap.add_argument('--t-exec', type=float, default=EnvConfig().t_exec_s)
    ap.add_argument('--horizon', type=float, default=EnvConfig().safety.horizon_s,
                    help='SafetyConfig.horizon_s, the check horizon [s]')
    args = ap.parse_args()
    base = EnvConfig(scenario=args.scenario, t_exec_s=args.t_exec)
    config = replace(base, safety=replace(base.safety, phantom_speed_factor=args.phantoms,
                                          phantom_memory=args.phantom_memory,
                                          horizon_s=args.horizon))
    seen = count_terminations()
    out = evaluate_teacher(config, args.teacher, args.episodes, args.seed)
    terminations = {why: {'count': len(at), 'median_t_s': round(float(np.median(
        [a[0] for a in at])), 2), 'median_speed_mps': round(float(np.median(
            [a[1] for a in at])), 2), 'median_s_m': round(float(np.median([a[2] for a in at])), 1)}
        for why, at in sorted(seen.items(), key=lambda kv: -len(kv[1]))}
    print(json.dumps({'scenario': args.scenario, 'teacher': args.teacher,
                      'phantoms': args.phantoms, 'phantom_memory': args.phantom_memory,
                      't_exec_s': args.t_exec, 'horizon_s': args.horizon,
                      'episodes': args.episodes, 'seed': args.seed, **out,
                      'terminations': terminations}))


if __name__ == '__main__':
    main()
