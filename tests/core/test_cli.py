"""The command line and the core's independence from ROS."""

import json
import subprocess
import sys

import pytest

from padai.tools.cli import main


def test_scenarios_lists_modes(capsys):
    assert main(['scenarios']) == 0
    out = capsys.readouterr().out
    assert 'overtake' in out and 'several' in out and 'both' in out


def test_bad_arguments_exit_2_with_a_message(capsys):
    assert main(['simulate', '--scenario', 'overtake', '--mode', 'bogus']) == 2
    assert "unknown mode 'bogus'" in capsys.readouterr().err
    assert main(['simulate', '--scenario', 'motorway']) == 2
    assert 'unknown scenario' in capsys.readouterr().err
    assert main(['simulate', '--scenario', 'overtake', '--planner', 'magic']) == 2
    proc = subprocess.run([sys.executable, '-m', 'padai.tools.cli', 'render', '--seed', 'x'],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and 'usage' in proc.stderr


def test_simulate_and_render(tmp_path, capsys):
    assert main(['simulate', '--scenario', 'crossroad', '--mode', 'none', '--seed', '1']) == 0
    assert 'success' in capsys.readouterr().out
    out = tmp_path / 'scene.png'
    assert main(['render', '--scenario', 'crossroad', '--mode', 'both', '--seed', '1',
                 '--time', '6', '-o', str(out)]) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


# In a fresh interpreter: import every module of the core package, one after another, and note
# which of them brought in a forbidden package (rclpy and the generated messages belong to
# padai_ros, which imports them by design; rerun and matplotlib are imported where they are
# used). Last, build the command line's parser, which `padai --help` and every command do.
WALK_IMPORTS = """
import importlib, json, pkgutil, sys
FORBIDDEN = ('rclpy', 'rerun', 'padai_msgs', 'matplotlib')
def forbidden():
    return {m.split('.')[0] for m in sys.modules if m.split('.')[0] in FORBIDDEN}
import padai
names, culprits, seen = ['padai'], {}, set()
names += [m.name for m in pkgutil.walk_packages(padai.__path__, 'padai.')]
for name in names:
    importlib.import_module(name)
    new = forbidden() - seen
    if new:
        culprits[name] = sorted(new)
        seen |= new
from padai.tools.cli import build_parser
build_parser()
if forbidden() - seen:
    culprits['build_parser()'] = sorted(forbidden() - seen)
print(json.dumps({'modules': names, 'culprits': culprits}))
"""


def test_no_core_module_imports_ros_rerun_or_matplotlib():
    proc = subprocess.run([sys.executable, '-c', WALK_IMPORTS], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    walked = json.loads(proc.stdout.splitlines()[-1])
    # The walk reached every subpackage (a module that failed to import would have failed it).
    assert {'padai.tools.cli', 'padai.sim.simulator', 'padai.learning.train',
            'padai.planners.padai_planner', 'padai.tools.rerun_log'} <= set(walked['modules'])
    assert walked['culprits'] == {}, f'imported at import time: {walked["culprits"]}'


def subparsers(parser):
    """Every (sub)command's parser under `parser`, by its prog."""
    import argparse

    found = {parser.prog: parser}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found |= subparsers(sub)
    return found


def test_an_option_that_sets_a_dataclass_field_shows_its_default():
    """Left out, such an option is None (the field's default holds), and its help shows the
    dataclass's value: there is no second copy of the default to drift."""
    from padai.tools.cli import build_parser
    from padai.options import field_default

    checked = 0
    for prog, parser in subparsers(build_parser()).items():
        text = ' '.join(parser.format_help().split())
        for action in parser._actions:
            if hasattr(action, 'field_default'):
                assert action.default is None, (prog, action.dest)
                assert f'(default: {action.field_default})' in text, (prog, action.dest)
                checked += 1
    assert checked >= 25
    assert field_default('padai.prediction.features:PredictionDataConfig.step_stride') == 1


def test_a_left_out_option_is_the_dataclass_default(monkeypatch, tmp_path):
    """What each command hands the core when no option is given: the dataclasses' defaults."""
    import padai.evaluation.evaluate as evaluate
    import padai.learning.prediction_data as prediction_data
    import padai.learning.predictor_training as predictor_training

    class Handed(Exception):
        pass

    def hand(*args, **kwargs):
        raise Handed(args, kwargs)

    monkeypatch.setattr(evaluate, 'evaluate', hand)
    monkeypatch.setattr(prediction_data, 'collect_dataset', hand)
    monkeypatch.setattr(predictor_training, 'run_training', hand)
    runs = [(['eval', '--scenario', 'overtake', '--planner', 'rsa'],
             lambda a: a[0] == evaluate.EvalConfig('overtake', 'rsa')),
            (['collect-prediction-data', '--out', str(tmp_path)],
             lambda a: a[1] == prediction_data.CollectionConfig()),
            (['train-predictor', '--data', str(tmp_path)],
             lambda a: a[2] == predictor_training.TrainConfig())]
    for argv, holds in runs:
        with pytest.raises(Handed) as handed:
            main(argv)
        assert holds(handed.value.args[0]), argv


def test_teacher_command_prints_the_rates_as_json(capsys):
    assert main(['teacher', '--episodes', '1', '--seed', '1000']) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {'success_rate', 'collision_rate', 'timeout_rate', 'mean_speed_mps'}
    assert result['success_rate'] + result['collision_rate'] + result['timeout_rate'] <= 1.0
    assert main(['teacher', '--teacher', 'crossroad', '--episodes', '1']) == 2
    assert "teacher: unknown 'crossroad'" in capsys.readouterr().err
