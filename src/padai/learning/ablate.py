"""`padai ablate`: the paper's ablation study (sec. IV.D, Fig. 8), at a budget of your choice.

    padai ablate [--budget 8192] [--seeds 1 2 3] [--jobs 2] [--runs-dir runs/ablations]
                 [--out results/ablations] [--variants overtake/reference ...]
                 [--eval-episodes 100] [--eval-seed 1000]
    padai ablate --report-only          # the table and figures again, from --out

Each variant is `padai train` from scratch with one switch (`VARIANTS`); every variant gets the
same budget of environment steps (decisions), the same settings and the same training seeds, so
a variant differs from its reference in its switch only. Runs go to `--runs-dir/<variant>/seed<N>`
(`--jobs` at a time, one process each, one torch thread, two environments in the process); a run
whose folder already holds a finished run of the same command is not trained again, so an
interrupted study picks up where it stopped. Each final checkpoint (`last.pt`) is evaluated with
`padai eval` on `--eval-episodes` episodes from `--eval-seed` (seeds training never uses).

Into `--out` (kept in the repository): `<variant>/seed<N>.json` (the evaluation, padai eval's
schema), `<variant>/seed<N>.scalars.csv` (the run's training scalars), `summary.json` (per
variant: the runs, mean and spread of success, collision and speed; per comparison the change
against the reference and the paper's) and `table.md`; into `--figures` (docs/img/ablations)
`fig_<study>.png` (training return and success rate against environment steps, mean over seeds
with the min-max band), like the paper's Fig. 8.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Variant:
    scenario: str
    flags: tuple[str, ...]  # `padai train` switches
    label: str


VARIANTS: dict[str, Variant] = {
    'overtake/reference': Variant('overtake', (), 'Pad-AI (vectors, visible region, '
                                  'T_exec 1 s, safety mechanism)'),
    'overtake/no_visible_region': Variant('overtake', ('--no-visible-region',),
                                          'without the visible region'),
    'overtake/t_exec_0.1': Variant('overtake', ('--t-exec', '0.1'), 'T_exec 0.1 s'),
    'overtake/t_exec_0.5': Variant('overtake', ('--t-exec', '0.5'), 'T_exec 0.5 s'),
    'overtake/t_exec_2.0': Variant('overtake', ('--t-exec', '2.0'), 'T_exec 2 s'),
    'overtake/no_safety': Variant('overtake', ('--no-safety',),
                                  'without the safety mechanism'),
    'crossroad/reference': Variant('crossroad', (), 'Pad-AI (vector observation)'),
    'crossroad/grid': Variant('crossroad', ('--grid',), 'grid observation, CNN encoder'),
}


@dataclass(frozen=True)
class Study:
    name: str
    reference: str
    variants: tuple[str, ...]
    paper: str  # what the paper reports (sec. IV.D)


STUDIES = (
    Study('visible_region', 'overtake/reference', ('overtake/no_visible_region',),
          'test success 42 % lower without the visible region'),
    Study('grid', 'crossroad/reference', ('crossroad/grid',),
          'test success 31 % lower with the grid observation'),
    Study('t_exec', 'overtake/reference', ('overtake/t_exec_0.1', 'overtake/t_exec_0.5',
                                           'overtake/t_exec_2.0'),
          '0.1 s learns poorly; 0.5 and 1 s improve steadily; 2 s reacts too late'),
    Study('safety', 'overtake/reference', ('overtake/no_safety',),
          'test success 23 % lower without the safety mechanism'),
)

# The same for every run: one process, one thread, two environments (`padai train`'s options).
COMMON = ('--num-envs', '2', '--threads', '1', '--sync', '--no-tensorboard', '--eval-every', '0',
          '--eval-episodes', '5')


def slug(variant: str) -> str:
    """A variant's folder name: 'overtake/no_safety' -> 'overtake__no_safety'."""
    return variant.replace('/', '__')


def train_command(variant: str, seed: int, budget: int, out: Path) -> list[str]:
    v = VARIANTS[variant]
    return [sys.executable, '-m', 'padai.tools.cli', 'train', '--scenario', v.scenario,
            '--total-steps', str(budget), '--out', str(out), '--seed', str(seed), *COMMON,
            *v.flags]


def _train(variant: str, seed: int, budget: int, runs_dir: Path) -> Path:
    """Train one run unless its folder holds a finished run of the same command; its folder."""
    out = runs_dir / slug(variant) / f'seed{seed}'
    command = train_command(variant, seed, budget, out)
    done = out / 'ablation.json'
    if done.is_file() and json.loads(done.read_text()).get('command') == command[1:]:
        return out
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'train.log', 'w') as log:
        rc = subprocess.run([*command, '--overwrite'], stdout=log, stderr=subprocess.STDOUT
                            ).returncode
    if rc != 0:
        raise RuntimeError(f'{variant} seed {seed}: padai train exited with {rc} (see '
                           f'{out / "train.log"})')
    done.write_text(json.dumps({'command': command[1:]}) + '\n')
    return out


def _evaluate(variant: str, seed: int, run: Path, out_dir: Path, episodes: int,
              eval_seed: int, workers: int) -> dict:
    from padai.evaluation.evaluate import EvalConfig, evaluate, write_results
    from padai.model.export import export_onnx

    ckpt = run / 'last.pt'
    export_onnx(ckpt, ckpt.with_suffix('.onnx'))
    res = evaluate(EvalConfig(VARIANTS[variant].scenario, 'padai', str(ckpt), episodes,
                              eval_seed, workers))
    folder = out_dir / slug(variant)
    write_results(res, folder / f'seed{seed}.json')
    shutil.copyfile(run / 'scalars.csv', folder / f'seed{seed}.scalars.csv')
    return res


def run_study(variants: list[str], seeds: list[int], budget: int, runs_dir: Path,
              out_dir: Path, jobs: int, episodes: int, eval_seed: int,
              figures_dir: Path | None = None) -> None:
    """Train every (variant, seed), `jobs` at a time; then evaluate each (one at a time,
    `jobs` workers: ONNX export is not thread-safe) and `report`."""
    pairs = [(v, s) for v in variants for s in seeds]
    say(f'{len(pairs)} runs of {budget} steps, {jobs} at a time, into {runs_dir}')

    def train(pair: tuple[str, int]) -> Path:
        run = _train(*pair, budget, runs_dir)
        say(f'{pair[0]} seed {pair[1]}: trained')
        return run

    with ThreadPoolExecutor(jobs) as pool:
        folders = list(pool.map(train, pairs))
    for (variant, seed), run in zip(pairs, folders):
        res = _evaluate(variant, seed, run, out_dir, episodes, eval_seed, jobs)
        say(f'{variant} seed {seed}: success {100 * res["success_rate"]:.0f} %, collision '
            f'{100 * res["collision_rate"]:.0f} %')
    for path in report(out_dir, budget, figures_dir):
        say(f'wrote {path}')


def say(line: str) -> None:
    print(f'padai ablate: {line}', file=sys.stderr, flush=True)


def _spread(values: list[float]) -> dict:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    if not len(a):
        return {'mean': None, 'std': None, 'min': None, 'max': None}
    return {'mean': float(a.mean()), 'std': float(a.std()), 'min': float(a.min()),
            'max': float(a.max())}


def summarize(out_dir: Path) -> dict:
    """summary.json's content from the evaluations in `out_dir`."""
    from padai.evaluation.evaluate import load_results

    variants = {}
    for variant in VARIANTS:
        files = sorted((out_dir / slug(variant)).glob('seed*.json'))
        if not files:
            continue
        runs = []
        for f in files:
            r = load_results(f)
            runs.append({'seed': int(f.stem.removeprefix('seed')), 'file': str(f),
                         'success_rate': r['success_rate'], 'collision_rate': r['collision_rate'],
                         'mean_speed_mps': r['mean_speed_mps'], 'episodes': r['episodes']})
        variants[variant] = {'label': VARIANTS[variant].label, 'runs': runs, **{
            key: _spread([r[key] for r in runs])
            for key in ('success_rate', 'collision_rate', 'mean_speed_mps')}}
    studies = []
    for st in STUDIES:
        ref = variants.get(st.reference)
        for v in st.variants:
            if ref is None or v not in variants:
                continue
            studies.append({'study': st.name, 'variant': v, 'reference': st.reference,
                            'success_change_pct_points': 100 * (
                                variants[v]['success_rate']['mean']
                                - ref['success_rate']['mean']),
                            'collision_change_pct_points': 100 * (
                                variants[v]['collision_rate']['mean']
                                - ref['collision_rate']['mean']),
                            'paper': st.paper})
    return {'variants': variants, 'comparisons': studies}


def _curves(out_dir: Path, variant: str, tag: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps [S], values [seeds, S]) of a training scalar over the variant's seeds, on the
    steps every seed logged."""
    series = []
    for f in sorted((out_dir / slug(variant)).glob('seed*.scalars.csv')):
        with open(f) as fh:
            rows = [(int(r['step']), float(r['value'])) for r in csv.DictReader(fh)
                    if r['tag'] == tag]
        series.append(dict(rows))
    if not series:
        return None
    steps = sorted(set.intersection(*(set(s) for s in series)))
    return np.asarray(steps), np.asarray([[s[k] for k in steps] for s in series])


def figure(out_dir: Path, study: Study, path: Path) -> Path | None:
    """Training return and success rate against steps, mean over seeds, min-max band."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    variants = [study.reference, *study.variants]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    drawn = 0  # variants with curves
    for ax, (tag, title) in zip(axes, (('charts/episodic_return', 'training episode return'),
                                       ('charts/success_rate', 'training success rate'))):
        for v in variants:
            got = _curves(out_dir, v, tag)
            if got is None:
                continue
            steps, values = got
            ax.plot(steps, values.mean(axis=0), label=f'{VARIANTS[v].label} '
                    f'({len(values)} seeds)')
            ax.fill_between(steps, values.min(axis=0), values.max(axis=0), alpha=0.2)
            drawn += ax is axes[0]
        ax.set_xlabel('environment steps (decisions)')
        ax.set_title(title)
        ax.grid(alpha=0.3)
    if drawn < 2:  # nothing to compare
        plt.close(fig)
        return None
    axes[1].legend(fontsize=7)
    scenario = VARIANTS[study.reference].scenario
    fig.suptitle(f'ablation: {study.name.replace("_", " ")} ({scenario})')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table(summary: dict, budget: int | None) -> str:
    def pct(s: dict) -> str:
        return '-' if s['mean'] is None else (f'{100 * s["mean"]:.0f} '
                                              f'({100 * s["min"]:.0f}-{100 * s["max"]:.0f})')

    def speed(s: dict) -> str:
        return '-' if s['mean'] is None else f'{s["mean"]:.2f}'

    lines = ['| variant | seeds | test SR % (min-max) | CR % (min-max) | speed m/s | SR change vs '
             'reference [points] | paper |', '|---|---:|---:|---:|---:|---:|---|']
    changes = {c['variant']: c for c in summary['comparisons']}
    for name, v in summary['variants'].items():
        c = changes.get(name)
        change = '' if c is None else f'{c["success_change_pct_points"]:+.0f}'
        paper = '' if c is None else c['paper']
        lines.append(f'| `{name}`: {v["label"]} | {len(v["runs"])} | {pct(v["success_rate"])} | '
                     f'{pct(v["collision_rate"])} | {speed(v["mean_speed_mps"])} | {change} | '
                     f'{paper} |')
    episodes = sorted({r['episodes'] for v in summary['variants'].values() for r in v['runs']})
    lines += ['', f'Budget: {budget if budget else "see summary.json"} environment steps per run; '
              f'test: {"/".join(map(str, episodes))} episodes per run (`padai eval`, seeds from '
              '1000); SR / CR: success / collision rate, mean over the seeds (min-max).']
    return '\n'.join(lines) + '\n'


def report(out_dir: Path, budget: int | None = None, figures_dir: Path | None = None
           ) -> list[Path]:
    """summary.json and table.md from what `out_dir` holds, and the figures (into
    `figures_dir`, default `out_dir`); the paths written."""
    summary = summarize(out_dir)
    if budget is not None:
        summary['budget_steps'] = budget
    elif (out_dir / 'summary.json').is_file():
        summary['budget_steps'] = json.loads((out_dir / 'summary.json').read_text()).get(
            'budget_steps')
    written = [out_dir / 'summary.json', out_dir / 'table.md']
    out_dir.mkdir(parents=True, exist_ok=True)
    written[0].write_text(json.dumps(summary, indent=1) + '\n')
    written[1].write_text(table(summary, summary.get('budget_steps')))
    for st in STUDIES:
        path = figure(out_dir, st, (figures_dir or out_dir) / f'fig_{st.name}.png')
        if path is not None:
            written.append(path)
    return written


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--budget', type=int, default=8192,
                   help='environment steps (decisions) per run (default: 8192)')
    p.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3], help='training seeds')
    p.add_argument('--jobs', type=int, default=2, help='runs at a time (one process each)')
    p.add_argument('--runs-dir', type=Path, default=Path('runs/ablations'))
    p.add_argument('--out', type=Path, default=Path('results/ablations'))
    p.add_argument('--variants', nargs='+', default=list(VARIANTS), choices=list(VARIANTS),
                   metavar='VARIANT', help=f'default: all of {", ".join(VARIANTS)}')
    p.add_argument('--figures', type=Path, default=Path('docs/img/ablations'),
                   help='where the figures go')
    p.add_argument('--eval-episodes', type=int, default=100)
    p.add_argument('--eval-seed', type=int, default=1000)
    p.add_argument('--report-only', action='store_true',
                   help='only the summary, table and figures from what --out holds')


def command_line(args: argparse.Namespace) -> int:
    if args.report_only:
        for path in report(args.out, figures_dir=args.figures):
            print(f'wrote {path}')
        return 0
    for name in ('budget', 'jobs', 'eval_episodes'):
        if getattr(args, name) < 1:
            raise ValueError(f'--{name.replace("_", "-")}: expected at least 1, got '
                             f'{getattr(args, name)}')
    run_study(args.variants, args.seeds, args.budget, args.runs_dir, args.out, args.jobs,
              args.eval_episodes, args.eval_seed, args.figures)
    return 0
