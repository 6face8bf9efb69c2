"""The shipped models are found by one function, from a checkout and from an installed package."""

import sys
from pathlib import Path

from padai import shipped


def test_a_checkout_finds_its_models_folder():
    repo = Path(shipped.__file__).resolve().parents[2]
    assert shipped.models_dir() == repo / 'models'
    assert shipped.shipped_policy('crossroad') == repo / 'models/crossroad/policy.pt'
    assert shipped.shipped_predictor() == repo / 'models/predictor.pt'
    assert shipped.shipped_policy('no_such_scenario') is None


def test_the_environment_variable_wins_and_a_missing_model_is_none(tmp_path, monkeypatch):
    (tmp_path / 'overtake').mkdir()
    (tmp_path / 'overtake' / 'policy.pt').write_bytes(b'')
    monkeypatch.setenv(shipped.MODELS_ENV, str(tmp_path))
    assert shipped.models_dir() == tmp_path
    assert shipped.shipped_policy('overtake') == tmp_path / 'overtake' / 'policy.pt'
    assert shipped.shipped_policy('crossroad') is None and shipped.shipped_predictor() is None


def test_an_installed_package_looks_in_its_prefix(tmp_path, monkeypatch):
    """Outside a checkout the models are the data files pyproject installs under the prefix."""
    fake = tmp_path / 'lib' / 'python3.11' / 'site-packages' / 'padai' / 'shipped.py'
    fake.parent.mkdir(parents=True)
    monkeypatch.setattr(shipped, '__file__', str(fake))
    monkeypatch.delenv(shipped.MODELS_ENV, raising=False)
    monkeypatch.setattr(sys, 'prefix', str(tmp_path))
    assert shipped.models_dir() == tmp_path / 'share' / 'padai' / 'models'
