"""cProfile of the ROS nodes' own work in one tick (issue 16's tick profile, docs/ros.md): the
sim, visibility, prediction and planner nodes in one process on one executor
(`tests/ros/harness.py`, lockstep), one crossroad `both` episode with the shipped Pad-AI
policy; prints the time per tick of each node's step callback and of the message conversions
and rclpy calls under them. What it cannot see is the time between processes (DDS delivery
and each process's wake-up), which `padai stack up --profile-ticks` measures.

    source scripts/env.sh && python scripts/profile_nodes.py [--seed 1003] [--top 25]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seed', type=int, default=1003)
    p.add_argument('--top', type=int, default=25, help='functions listed, by total time')
    args = p.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sys.path.insert(0, str(ROOT / 'tests' / 'ros'))
    from harness import NodeStack

    checkpoint = str(ROOT / 'models' / 'crossroad' / 'policy.pt')
    with NodeStack('padai', planner_params={'checkpoint': checkpoint}) as stack:
        stack.reset('crossroad', 'both', args.seed)
        profile = cProfile.Profile()
        profile.enable()
        statuses = stack.run_episode()
        profile.disable()
    ticks = len(statuses)
    stats = pstats.Stats(profile)
    rows = []
    for (file, line, name), (_, calls, total, cumulative, _) in stats.stats.items():
        rows.append((cumulative, total, calls, f'{Path(file).name}:{line} {name}'))
    print(f'{ticks} ticks; per tick [ms], cumulative (with callees) and own time')
    wanted = ('on_step', 'plan', '_step', 'publish', 'take_', 'convert', '_msg', 'from_msg')
    for cumulative, total, calls, where in sorted(rows, reverse=True):
        if any(w in where for w in wanted) and cumulative / ticks > 1e-4:
            print(f'{1e3 * cumulative / ticks:8.3f} {1e3 * total / ticks:8.3f} '
                  f'{calls / ticks:6.1f}/tick  {where}')
    print('\nby own time:')
    for cumulative, total, calls, where in sorted(rows, key=lambda r: -r[1])[:args.top]:
        print(f'{1e3 * cumulative / ticks:8.3f} {1e3 * total / ticks:8.3f} '
              f'{calls / ticks:6.1f}/tick  {where}')


if __name__ == '__main__':
    main()
