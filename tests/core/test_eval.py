"""Closed-loop evaluation and reporting: schema, seeds, mode split, parallel runs, the report."""

import csv
import json
from collections import Counter

import pytest

from padai.config import ConfigError
from padai.evaluation.evaluate import (assemble_results, episode_jobs, EvalConfig, evaluate,
                                       format_summary, load_results, metrics, write_results)
from padai.evaluation.rollout import mean_speed, run_episode
from padai.planners import ConstantSpeedPlanner, make_planner, PLANNERS, Registered
from padai.sim.simulator import Simulator
from padai.tools.cli import main
from padai.world.scenario import load_scenario

TOP_KEYS = {'schema_version': int, 'scenario': str, 'scenario_file': str, 'planner': str,
            'episodes': int, 'seed': int, 'modes': list, 'success_rate': float,
            'collision_rate': float, 'timeout_rate': float, 'offroad_rate': float,
            'mean_speed_mps': float, 'plan_time_ms': dict, 'per_mode': dict, 'runs': list,
            'workers': int, 'wall_time_s': float, 'machine': dict}
RUN_KEYS = {'index': int, 'mode': str, 'seed': int, 'outcome': str, 'reason': str,
            'mean_speed_mps': float, 'steps': int, 'duration_s': float}


@pytest.fixture(scope='module')
def overtake(tmp_path_factory):
    """Eight overtake episodes of the constant-speed ego (two per mode), written and read back."""
    path = tmp_path_factory.mktemp('eval') / 'overtake.json'
    write_results(evaluate(EvalConfig('overtake', 'constant_speed', episodes=8, seed=0)), path)
    return path


def test_schema_keys_types_and_physics(overtake):
    res = load_results(overtake)
    for key, kind in TOP_KEYS.items():
        assert isinstance(res[key], kind), key
    assert res['schema_version'] == 1 and res['episodes'] == 8 and len(res['runs']) == 8
    assert sum(res[k] for k in ('success_rate', 'collision_rate', 'timeout_rate',
                                'offroad_rate')) == pytest.approx(1.0)
    t = res['plan_time_ms']
    assert 0.0 < t['p50'] <= t['p95'] <= t['p99'] and t['calls'] == sum(
        r['steps'] for r in res['runs'])
    sc = load_scenario('overtake')
    assert list(res['per_mode']) == list(sc.mode_names) == res['modes']
    for mode, m in res['per_mode'].items():
        assert m['episodes'] == 2
        assert set(m) >= {'success_rate', 'collision_rate', 'timeout_rate', 'offroad_rate',
                          'mean_speed_mps', 'plan_time_ms'}
    lo, hi = sc.ego.start_speed_mps
    for run in res['runs']:
        for key, kind in RUN_KEYS.items():
            assert isinstance(run[key], kind), key
        # The constant-speed ego keeps its entry speed; each step is dt of simulated time.
        assert lo - 1e-9 <= run['mean_speed_mps'] <= hi + 1e-9
        assert run['duration_s'] == pytest.approx(run['steps'] * sc.dt_s)
        assert run['outcome'] != 'collision' or run['reason'].startswith('collision with')
        assert run['outcome'] != 'success' or run['duration_s'] < sc.timeout_s
    # The README's table: in `several` this ego always collides, in `none` it always succeeds.
    assert res['per_mode']['several']['collision_rate'] == 1.0
    assert res['per_mode']['none']['success_rate'] == 1.0


def test_nan_speed_is_json_null(overtake):
    text = overtake.read_text()
    assert 'NaN' not in text
    several = json.loads(text)['per_mode']['several']
    assert several['success_rate'] == 0.0 and several['mean_speed_mps'] is None
    crashed = [{'outcome': 'collision', 'mean_speed_mps': 11.0}]
    assert metrics(crashed, [1e-3])['mean_speed_mps'] is None


@pytest.mark.parametrize('edit, key', [
    (lambda d: d.pop('collision_rate'), 'collision_rate'),
    (lambda d: d.update(schema_version=2), 'schema_version'),
    (lambda d: d['per_mode']['early'].pop('success_rate'), 'per_mode.early.success_rate'),
    (lambda d: d['runs'][3].update(outcome='crashed'), 'runs[3].outcome'),
    (lambda d: d['runs'].pop(), 'runs'),
    (lambda d: d['plan_time_ms'].pop('p99'), 'plan_time_ms.p99'),
    (lambda d: d['plan_time_ms'].update(p50=None), 'plan_time_ms.p50'),  # calls > 0
    (lambda d: d['per_mode']['none']['plan_time_ms'].pop('calls'),
     'per_mode.none.plan_time_ms.calls'),
])
def test_load_results_names_file_and_key(overtake, tmp_path, edit, key):
    data = json.loads(overtake.read_text())
    edit(data)
    bad = tmp_path / 'bad.json'
    bad.write_text(json.dumps(data))
    with pytest.raises(ConfigError) as err:
        load_results(bad)
    assert str(err.value).startswith(f'{bad}: {key}:')


def test_results_without_plan_times_read_back_and_print(overtake, tmp_path):
    """An outside planner that sends no Decision: no plan times, every one of them missing."""
    runs = json.loads(overtake.read_text())['runs']
    config = EvalConfig('overtake', 'external', episodes=len(runs))
    res = assemble_results(load_scenario('overtake'), config, runs, [[] for _ in runs], 1, 2.0)
    path = write_results(res, tmp_path / 'external.json')
    back = load_results(path)
    assert back['plan_time_ms'] == {'p50': None, 'p95': None, 'p99': None, 'mean': None,
                                    'calls': 0}
    table = format_summary(back).splitlines()
    assert table[0].startswith('overtake / external: 8 episodes')
    several = next(line for line in table if line.startswith('several '))
    assert several.split()[-4:] == ['-', '-', '-', '-']  # no success: no mean speed either
    assert table[-1].split()[-3:] == ['-', '-', '-']


def test_load_results_rejects_nan_and_garbage(overtake, tmp_path):
    bad = tmp_path / 'nan.json'
    bad.write_text(overtake.read_text().replace('"mean_speed_mps": null', '"mean_speed_mps": NaN'))
    with pytest.raises(ConfigError, match='mean_speed_mps'):
        load_results(bad)
    bad.write_text('{not json')
    with pytest.raises(ConfigError, match='not valid JSON'):
        load_results(bad)


def test_modes_split_evenly_and_seeds_follow_the_rule():
    modes = ('a', 'b', 'c', 'd')
    jobs = episode_jobs(modes, 10, seed=5)
    assert [seed for _, _, seed in jobs] == list(range(5, 15))
    assert [mode for _, mode, _ in jobs] == [modes[i % 4] for i in range(10)]
    assert Counter(mode for _, mode, _ in jobs) == {'a': 3, 'b': 3, 'c': 2, 'd': 2}
    assert Counter(m for _, m, _ in episode_jobs(modes, 100, 0)) == {m: 25 for m in modes}


def test_runs_are_the_documented_episodes(overtake):
    res = load_results(overtake)
    sim = Simulator(load_scenario('overtake'))
    for i, run in enumerate(res['runs']):
        assert (run['index'], run['mode'], run['seed']) == (i, res['modes'][i % 4], i)
    run = res['runs'][5]
    rec = run_episode(sim, ConstantSpeedPlanner(), run['mode'], run['seed'])
    assert rec.outcome.name.lower() == run['outcome']
    assert (mean_speed(rec), len(rec.steps) - 1) == (run['mean_speed_mps'], run['steps'])
    # A base seed of 4 is the same four-mode sequence shifted by four episodes.
    shifted = evaluate(EvalConfig('overtake', 'constant_speed', episodes=4, seed=4))['runs']
    strip = [{k: v for k, v in r.items() if k != 'index'} for r in res['runs'][4:]]
    assert [{k: v for k, v in r.items() if k != 'index'} for r in shifted] == strip


@pytest.mark.slow
def test_parallel_workers_give_the_serial_runs():
    config = EvalConfig('crossroad', 'constant_speed', episodes=6, seed=11)
    serial = evaluate(config)
    parallel = evaluate(EvalConfig('crossroad', 'constant_speed', episodes=6, seed=11,
                                   workers=2))
    assert parallel['workers'] == 2
    assert parallel['runs'] == serial['runs']
    for key in ('success_rate', 'collision_rate', 'mean_speed_mps', 'per_mode'):
        if key == 'per_mode':
            for mode in serial['per_mode']:
                a, b = serial['per_mode'][mode], parallel['per_mode'][mode]
                assert {k: v for k, v in a.items() if k != 'plan_time_ms'} == {
                    k: v for k, v in b.items() if k != 'plan_time_ms'}
        else:
            assert parallel[key] == serial[key]


def test_report_table_numbers_and_figures(overtake, tmp_path, capsys):
    crossroad = tmp_path / 'crossroad.json'
    assert main(['eval', '--scenario', 'crossroad', '--planner', 'constant_speed',
                 '--episodes', '4', '--json', str(crossroad)]) == 0
    out = tmp_path / 'report'
    assert main(['report', str(overtake), str(crossroad), '-o', str(out),
                 '--figures', '1']) == 0
    a, b = load_results(overtake), load_results(crossroad)
    with (out / 'table.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and rows[0]['planner'] == 'constant_speed'
    for res in (a, b):
        s = res['scenario']
        assert float(rows[0][f'{s}_sr_pct']) == pytest.approx(100 * res['success_rate'])
        assert float(rows[0][f'{s}_cr_pct']) == pytest.approx(100 * res['collision_rate'])
        speed = float(rows[0][f'{s}_speed_mps'])
        assert speed == pytest.approx(res['mean_speed_mps'], abs=1e-6)
    md = (out / 'table.md').read_text().splitlines()
    assert md[0].startswith('| planner | overtake SR % | overtake CR % | overtake speed m/s |')
    assert md[2] == ('| constant_speed | ' + ' | '.join(
        f'{100 * r["success_rate"]:.1f} | {100 * r["collision_rate"]:.1f} | '
        f'{r["mean_speed_mps"]:.2f}' for r in (a, b)) + ' |')
    pngs = sorted((out / 'figures').glob('*.png'))
    assert len(pngs) == 2 and all(p.read_bytes()[:4] == b'\x89PNG' for p in pngs)
    assert 'overtake_000_none_seed0_success' in pngs[1].name
    assert 'wrote' in capsys.readouterr().out


def test_cli_bad_input_exits_2(overtake, tmp_path, capsys):
    base = ['eval', '--planner', 'constant_speed', '--episodes', '2']
    assert main(base + ['--scenario', 'motorway']) == 2
    assert 'unknown scenario' in capsys.readouterr().err
    assert main(['eval', '--scenario', 'overtake', '--planner', 'magic']) == 2
    assert "unknown planner 'magic'" in capsys.readouterr().err
    assert main(base + ['--scenario', 'overtake', '--checkpoint', 'w.pt']) == 2
    assert 'takes no checkpoint' in capsys.readouterr().err
    assert main(base[:-1] + ['0', '--scenario', 'overtake']) == 2
    bad = tmp_path / 'bad.json'
    bad.write_text(overtake.read_text().replace('"planner"', '"planer"'))
    assert main(['report', str(bad), '-o', str(tmp_path / 'r')]) == 2
    assert f'{bad}: planner: missing' in capsys.readouterr().err


def test_make_planner_checkpoint(monkeypatch):
    class Learned(ConstantSpeedPlanner):
        def __init__(self, checkpoint):
            super().__init__()
            self.checkpoint = checkpoint

    monkeypatch.setitem(PLANNERS, 'learned', Registered(Learned, 'a learned planner',
                                                        takes_checkpoint=True,
                                                        needs_checkpoint=True))
    assert make_planner('learned', 'w.pt').checkpoint == 'w.pt'
    with pytest.raises(ValueError, match='needs a checkpoint'):
        make_planner('learned')
    with pytest.raises(ValueError, match='takes no checkpoint'):
        make_planner('constant_speed', 'w.pt')


def test_padai_without_a_checkpoint_runs_the_shipped_policy_of_the_scenario(tmp_path,
                                                                            monkeypatch):
    """`padai eval --planner padai` without --checkpoint: the scenario's shipped policy, named
    in the results (so `padai reproduce` re-runs the same); no shipped policy: a clear error."""
    from padai.planners import checkpoint_or_shipped
    from padai.shipped import MODELS_ENV

    res = evaluate(EvalConfig('t_intersection', 'padai', None, 2, 1000))
    assert res['checkpoint'] == 'models/t_intersection/policy.pt'
    given = evaluate(EvalConfig('t_intersection', 'padai', 'models/t_intersection/policy.pt', 2,
                                1000))
    assert [r['steps'] for r in res['runs']] == [r['steps'] for r in given['runs']]
    assert checkpoint_or_shipped('constant_speed', None, 'crossroad') is None
    monkeypatch.setenv(MODELS_ENV, str(tmp_path))
    with pytest.raises(ValueError, match=f'no shipped policy for crossroad in {tmp_path}'):
        checkpoint_or_shipped('padai', None, 'crossroad')
    assert main(['eval', '--scenario', 'crossroad', '--planner', 'padai', '--episodes', '1']) == 2
