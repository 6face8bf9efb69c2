"""The scenario variants' table (docs/variants.md) from results/variants/*.json and the base
scenarios' results/baselines/*.json: success / collision % (timeouts where there are any) and
the mean speed of the successful episodes, per variant and planner.

    python scripts/variants_table.py [-o results/variants/table.md]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLANNERS = {'padai': 'Pad-AI', 'rsa': 'RSA', 'soap_fast': 'SOAP', 'emp': 'EMP',
            'constant_speed': 'constant speed'}


def _variants() -> dict:
    spec = importlib.util.spec_from_file_location('make_variants',
                                                  ROOT / 'scripts/make_variants.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.VARIANTS


def _pct(x: float) -> str:
    s = f'{100.0 * x:.1f}'
    return s[:-2] if s.endswith('.0') else s


def cell(path: Path) -> str:
    if not path.is_file():
        return 'not run'
    r = json.loads(path.read_text())
    text = f'{_pct(r["success_rate"])} / {_pct(r["collision_rate"])}'
    if r['timeout_rate']:
        text += f' ({_pct(r["timeout_rate"])} TO)'
    speed = r['mean_speed_mps']
    return text if speed is None else f'{text}, {speed:.1f}'


def table() -> str:
    head = ' | '.join(PLANNERS.values())
    lines = [f'| variant (episodes) | {head} |', '|---|' + '---:|' * len(PLANNERS)]
    variants = _variants()
    for name in sorted(variants):
        cells = [cell(ROOT / 'results/variants' / f'{name}-{p}.json') for p in PLANNERS]
        lines.append(f'| `{name}` (40) | ' + ' | '.join(cells) + ' |')
    for base in ('overtake', 't_intersection', 'crossroad'):
        cells = [cell(ROOT / 'results/baselines' / f'{base}-{p}.json') for p in PLANNERS]
        lines.append(f'| {base}, the base file (100) | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('-o', '--out', type=Path, default=ROOT / 'results/variants/table.md')
    args = p.parse_args()
    args.out.write_text(table())
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
