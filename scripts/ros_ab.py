"""Real-time tick latency of the ROS stack, this checkout against another commit, interleaved.

    source scripts/env.sh && python scripts/ros_ab.py [--base HEAD] [--reps 3] [--episodes 7]

This machine's speed drifts by tens of percent within minutes (docs/ros.md), more than most
changes to the stack move the latency, so one run before and one after a change says little.
This runs `padai stack up --scenario crossroad --planner padai --realtime` (as `padai bench
--only ros` does) alternately with the code of `--base` (a git worktree in a temporary folder,
its `src/` and node packages first on PYTHONPATH; the built `padai_msgs` of this checkout, so
the interfaces must not differ) and with this checkout's, `--reps` times each, and prints each
run's tick -> trajectory p50 / p95 / p99 [ms] and the medians per side.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NODE_PACKAGES = ('padai_planner', 'padai_sim', 'padai_bringup')


def run_stack(pythonpath: list[str], episodes: int, out: Path) -> dict:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([*pythonpath, env.get('PYTHONPATH', '')])
    cmd = [sys.executable, '-m', 'padai.tools.cli', 'stack', 'up', '--scenario', 'crossroad',
           '--planner', 'padai', '--realtime', '--episodes', str(episodes), '--seed', '1000',
           '--json', str(out)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True,
                          timeout=60 + 30 * episodes)
    if done.returncode != 0:
        raise SystemExit(f'padai stack up failed ({done.returncode}):\n{done.stderr[-2000:]}')
    return json.loads(out.read_text())['tick_latency_ms']


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--base', default='HEAD', help='the commit to compare with (default HEAD: '
                   'the uncommitted changes against the last commit)')
    p.add_argument('--reps', type=int, default=3)
    p.add_argument('--episodes', type=int, default=7, help='episodes per run (about 117 '
                   'ticks each)')
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / 'base'
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', '-q', str(tree),
                        args.base], check=True)
        try:
            sides = {args.base: [str(tree / 'src'), *(str(tree / n) for n in NODE_PACKAGES)],
                     'this checkout': []}
            p99 = {side: [] for side in sides}
            print(f'{"side":<16} {"rep":>3} {"p50":>6} {"p95":>6} {"p99":>6}  [ms]', flush=True)
            for rep in range(args.reps):
                for side, path in sides.items():
                    lat = run_stack(path, args.episodes, Path(tmp) / 'run.json')
                    p99[side].append(lat['p99_ms'])
                    print(f'{side:<16} {rep + 1:>3} {lat["p50_ms"]:6.2f} {lat["p95_ms"]:6.2f} '
                          f'{lat["p99_ms"]:6.2f}', flush=True)
            for side, values in p99.items():
                print(f'{side}: median p99 {statistics.median(values):.2f} ms over '
                      f'{len(values)} runs')
        finally:
            subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force', str(tree)],
                           check=False)


if __name__ == '__main__':
    main()
