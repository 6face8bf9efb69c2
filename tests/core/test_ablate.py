"""`padai ablate`: each variant differs from its reference in its one switch, and the study
runs end to end (train, evaluate, summary, table, figures) and picks up where it stopped."""

import argparse
import dataclasses
import json

import numpy as np
import pytest

from padai.learning.ablate import (add_arguments, report, run_study, slug, STUDIES,
                                   train_command, VARIANTS)
from padai.learning.train import add_arguments as train_arguments, env_config, ppo_config

# The one field each variant's switch changes (EnvConfig, or its observation settings).
CHANGES = {'overtake/no_visible_region': ('observation.use_visible_region', False),
           'overtake/t_exec_0.1': ('t_exec_s', 0.1), 'overtake/t_exec_0.5': ('t_exec_s', 0.5),
           'overtake/t_exec_2.0': ('t_exec_s', 2.0), 'overtake/no_safety': ('use_safety', False),
           'crossroad/grid': ('observation.representation', 'grid')}


def parsed(variant, tmp_path):
    p = argparse.ArgumentParser()
    train_arguments(p)
    return p.parse_args(train_command(variant, 1, 1024, tmp_path / 'run')[4:])


def flat(config) -> dict:
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out |= {f'{f.name}.{k}': v for k, v in flat(value).items()}
        else:
            out[f.name] = value
    return out


@pytest.mark.parametrize('variant', sorted(CHANGES))
def test_each_variant_changes_exactly_its_switch(variant, tmp_path):
    study = next(s for s in STUDIES if variant in s.variants)
    ref, var = parsed(study.reference, tmp_path), parsed(variant, tmp_path)
    ref_env, var_env = flat(env_config(ref)), flat(env_config(var))
    differ = {k for k in ref_env if ref_env[k] != var_env[k]}
    key, value = CHANGES[variant]
    assert differ == {key} and var_env[key] == value
    assert ppo_config(ref) == ppo_config(var)  # the same budget, seed and PPO settings
    assert VARIANTS[variant].scenario == VARIANTS[study.reference].scenario


def test_every_variant_is_in_a_study_and_studies_name_known_variants():
    named = {v for s in STUDIES for v in (s.reference, *s.variants)}
    assert named == set(VARIANTS)
    assert slug('overtake/t_exec_0.5') == 'overtake__t_exec_0.5'


def test_bad_arguments_are_refused(capsys):
    from padai.tools.cli import main
    assert main(['ablate', '--budget', '0']) == 2
    assert '--budget: expected at least 1, got 0' in capsys.readouterr().err
    p = argparse.ArgumentParser()
    add_arguments(p)
    with pytest.raises(SystemExit):
        p.parse_args(['--variants', 'overtake/nope'])


@pytest.mark.slow
def test_a_tiny_study_runs_end_to_end_and_resumes(tmp_path, capsys):
    runs, out = tmp_path / 'runs', tmp_path / 'out'
    variants = ['overtake/reference', 'overtake/no_safety']
    run_study(variants, [1], 256, runs, out, jobs=2, episodes=2, eval_seed=1000)
    summary = json.loads((out / 'summary.json').read_text())
    assert set(summary['variants']) == set(variants) and summary['budget_steps'] == 256
    (comparison,) = summary['comparisons']
    assert comparison['variant'] == 'overtake/no_safety'
    for v in variants:
        res = json.loads((out / slug(v) / 'seed1.json').read_text())
        assert res['episodes'] == 2 and res['seed'] == 1000 and res['planner'] == 'padai'
        assert (out / slug(v) / 'seed1.scalars.csv').stat().st_size > 0
    assert (out / 'fig_safety.png').read_bytes()[:4] == b'\x89PNG'  # figures_dir: out
    assert '`overtake/no_safety`' in (out / 'table.md').read_text()
    # Again: nothing is trained again (the runs are there), the evaluation is the same.
    stamp = (runs / slug(variants[0]) / 'seed1' / 'last.pt').stat().st_mtime_ns
    run_study(variants, [1], 256, runs, out, jobs=2, episodes=2, eval_seed=1000)
    assert (runs / slug(variants[0]) / 'seed1' / 'last.pt').stat().st_mtime_ns == stamp
    assert json.loads((out / 'summary.json').read_text())['variants'] == summary['variants']
    assert report(out)[0] == out / 'summary.json'  # --report-only keeps the budget
    assert json.loads((out / 'summary.json').read_text())['budget_steps'] == 256


def _first_observations(variant, tmp_path, mode='early', steps=4):
    """The observations of the variant's environment (as its `padai train` run builds it),
    seed 5, the same actions each step."""
    from padai.learning.env import PadaiEnv

    env = PadaiEnv(env_config(parsed(variant, tmp_path)))
    obs, _ = env.reset(seed=5, options={'mode': mode})
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(np.array([0.3, 0.0], dtype=np.float32))
        out.append(obs)
    return out


def test_without_the_visible_region_only_its_polylines_are_gone(tmp_path):
    """The same episode seen by the reference and by the variant: the variant's observation
    holds every polyline of the reference's but the visible region's, in the same order and
    bit for bit, and no visible-region polyline."""
    from padai.perception.vectors import PolylineType

    ref = _first_observations('overtake/reference', tmp_path)
    var = _first_observations('overtake/no_visible_region', tmp_path)
    for a, b in zip(ref, var):
        kept = a['polyline_mask'] & (a['polyline_type'] != PolylineType.VISIBLE_REGION)
        assert (a['polyline_type'][a['polyline_mask']] == PolylineType.VISIBLE_REGION).any()
        assert not (b['polyline_type'] == PolylineType.VISIBLE_REGION).any()
        n = int(kept.sum())
        assert int(b['polyline_mask'].sum()) == n
        np.testing.assert_array_equal(b['polyline_type'][b['polyline_mask']],
                                      a['polyline_type'][kept])
        np.testing.assert_array_equal(b['vectors'][b['polyline_mask']], a['vectors'][kept])
        np.testing.assert_array_equal(b['vector_mask'][b['polyline_mask']],
                                      a['vector_mask'][kept])
        np.testing.assert_array_equal(b['ego_state'], a['ego_state'])


def test_the_grid_variant_observes_a_grid_and_the_same_ego_state(tmp_path):
    """The crossroad's grid variant: a [C, H, W] grid (the default 64 x 64 cells) in place of
    the polylines; the ego-state vector is the reference's."""
    ref = _first_observations('crossroad/reference', tmp_path, 'both', steps=2)
    var = _first_observations('crossroad/grid', tmp_path, 'both', steps=2)
    for a, b in zip(ref, var):
        assert set(b) == {'grid', 'ego_state'} and 'vectors' in a
        assert b['grid'].ndim == 3 and b['grid'].shape[1:] == (64, 64)
        assert b['grid'].any()
        np.testing.assert_array_equal(b['ego_state'], a['ego_state'])
