"""The scenario variants (issue 14's robustness set): loadable, written by their script, and
different from their base scenario in what the script says."""

import importlib.util
from pathlib import Path

import pytest

from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location('make_variants', ROOT / 'scripts/make_variants.py')
make_variants = importlib.util.module_from_spec(spec)
spec.loader.exec_module(make_variants)


def test_every_variant_file_is_what_the_script_writes():
    files = sorted(p.stem for p in (make_variants.SCENARIOS / 'variants').glob('*.yaml'))
    assert files == sorted(make_variants.VARIANTS)
    for name in files:
        text = (make_variants.SCENARIOS / 'variants' / f'{name}.yaml').read_text()
        assert text == make_variants.variant_text(name), f'{name}: run scripts/make_variants.py'
    for folder, names in (('validation', make_variants.VALIDATION),
                          ('training', make_variants.TRAINING)):
        files = sorted(p.stem for p in (make_variants.SCENARIOS / 'variants' / folder).glob(
            '*.yaml'))
        assert files == sorted(names), folder
        for name in names:
            text = (make_variants.SCENARIOS / 'variants' / folder / f'{name}.yaml').read_text()
            assert text == make_variants.variant_text(name), \
                f'{name}: run scripts/make_variants.py'
            assert load_scenario(f'variants/{folder}/{name}').name == name


@pytest.mark.parametrize('name', sorted(make_variants.VARIANTS))
def test_a_variant_loads_runs_and_differs_from_its_base(name):
    """Same modes as its base; with its name, description and file set to the base's it is
    still another scenario (the changes took), and an episode of it runs."""
    from dataclasses import replace

    from padai.evaluation.rollout import run_episode
    from padai.planners import make_planner

    variant = load_scenario(f'variants/{name}')
    base = load_scenario(make_variants.VARIANTS[name][0])
    assert variant.name == name and variant.mode_names == base.mode_names
    assert replace(variant, name=base.name, description=base.description, file=base.file) != base
    record = run_episode(Simulator(variant), make_planner('rsa'), variant.mode_names[-1], 1000,
                         until_s=3.0)
    assert len(record.steps) == 31


def test_the_variants_table_has_a_row_per_variant_and_base():
    spec = importlib.util.spec_from_file_location('variants_table',
                                                  ROOT / 'scripts/variants_table.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows = module.table().splitlines()
    assert len(rows) == 2 + len(make_variants.VARIANTS) + 3
    assert all(any(f'`{name}`' in row for row in rows) for name in make_variants.VARIANTS)
    assert module.cell(ROOT / 'results/variants/missing.json') == 'not run'
