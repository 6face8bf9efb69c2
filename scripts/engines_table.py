"""The learning-equivalence table of `make engines` (issue 18): for each engine's run folder,
the trainer's own evaluations (10 episodes at eval seeds, every --eval-every steps), its mean
training SPS, and the closed-loop evaluation of its last checkpoint on validation seeds
(`padai eval` JSON), as Markdown.

    python scripts/engines_table.py --runs runs/eq_local runs/eq_rllib \
        --evals results/engines/local.json results/engines/rllib.json -o results/engines/table.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from padai.learning.train_log import read_scalars


def row(run: Path, eval_json: Path) -> str:
    config = json.loads((run / 'config.json').read_text())
    scalars = read_scalars(run / 'scalars.csv')
    steps, returns = scalars['eval/return']
    success = scalars['eval/success_rate'][1]
    sps = scalars['charts/SPS'][1][-1]
    curve = ', '.join(f'{s // 1000}k: {r:.1f} ({p:.0%})' for s, r, p in
                      zip(steps, returns, success))
    ev = json.loads(eval_json.read_text())
    speed = ev['mean_speed_mps']
    return (f'| {config["engine"]} | {steps[-1]} | {sps:.1f} | {curve} | '
            f'{ev["episodes"]} | {ev["success_rate"]:.0%} | {ev["collision_rate"]:.0%} | '
            f'{ev["timeout_rate"]:.0%} | {"-" if speed is None else f"{speed:.2f}"} |')


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--runs', nargs='+', type=Path, required=True)
    p.add_argument('--evals', nargs='+', type=Path, required=True)
    p.add_argument('-o', '--out', type=Path, required=True)
    args = p.parse_args()
    if len(args.runs) != len(args.evals):
        p.error('--runs and --evals: one evaluation per run')
    lines = ['| engine | steps | train steps/s | eval return at step (success) | episodes | '
             'success | collision | timeout | speed [m/s] |',
             '|---|---|---|---|---|---|---|---|---|']
    lines += [row(run, ev) for run, ev in zip(args.runs, args.evals)]
    args.out.write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
