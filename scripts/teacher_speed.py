"""How fast a scripted teacher drives through the primitives under a safety mechanism setting.

    python scripts/teacher_speed.py --scenario t_intersection --phantoms 1.15 [--phantom-memory]
        [--teacher soap] [--episodes 40] [--seed 2000] [--t-exec 1.0]

`padai.learning.teacher.evaluate_teacher` on `padai eval`'s episodes (modes cycled, seeds from
--seed; keep to validation seeds): success / collision / timeout rates and the mean speed of the
successes, one JSON line. It bounds what a policy trained under that mechanism can reach by
imitation: the teacher plans as the baseline would and the mechanism caps and terminates its
primitives as in training (docs/method.md, "Phantom vehicles in the hidden space").
"""

import argparse
import json
from dataclasses import replace

from padai.decision.policy_io import EnvConfig
from padai.learning.teacher import evaluate_teacher, TEACHERS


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
    args = ap.parse_args()
    base = EnvConfig(scenario=args.scenario, t_exec_s=args.t_exec)
    config = replace(base, safety=replace(base.safety, phantom_speed_factor=args.phantoms,
                                          phantom_memory=args.phantom_memory))
    out = evaluate_teacher(config, args.teacher, args.episodes, args.seed)
    print(json.dumps({'scenario': args.scenario, 'teacher': args.teacher,
                      'phantoms': args.phantoms, 'phantom_memory': args.phantom_memory,
                      'episodes': args.episodes, 'seed': args.seed, **out}))


if __name__ == '__main__':
    main()
