"""An RLlib-trained policy (`padai train --engine rllib`, the optional extra) served by the ROS
planner node unchanged: `padai stack up` with its checkpoint drives the episode the in-process
`padai eval` drives."""

import subprocess
import sys
from importlib.util import find_spec

import pytest

from padai.evaluation.evaluate import EvalConfig, evaluate, load_results

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    find_spec('ray') is None, reason='ray[rllib] is the optional extra: make setup EXTRAS=rllib')]


def test_stack_serves_an_rllib_trained_policy(tmp_path):
    run = tmp_path / 'run'
    train = subprocess.run(
        [sys.executable, '-m', 'padai.tools.cli', 'train', '--engine', 'rllib', '--scenario',
         'crossroad', '--total-steps', '32', '--num-envs', '2', '--num-steps', '16',
         '--num-minibatches', '2', '--update-epochs', '1', '--eval-episodes', '1',
         '--no-tensorboard', '--width', '16', '--out', str(run)],
        capture_output=True, text=True, timeout=300)
    assert train.returncode == 0, train.stderr[-3000:]
    checkpoint, out = run / 'last.pt', tmp_path / 'stack.json'
    stack = subprocess.run(
        [sys.executable, '-m', 'padai.tools.cli', 'stack', 'up', '--scenario', 'crossroad',
         '--planner', 'padai', '--checkpoint', str(checkpoint), '--episodes', '1', '--seed',
         '2000', '--json', str(out)], capture_output=True, text=True, timeout=240)
    assert stack.returncode == 0, stack.stderr[-3000:]
    ros = load_results(out)
    ref = evaluate(EvalConfig('crossroad', 'padai', str(checkpoint), episodes=1, seed=2000))
    assert ros['checkpoint'] == str(checkpoint)
    (got,), (want,) = ros['runs'], ref['runs']
    assert got['refused_steps'] == 0
    assert got['mean_speed_mps'] == pytest.approx(want['mean_speed_mps'], abs=1e-12)
    assert {k: v for k, v in got.items() if k != 'mean_speed_mps'} == {
        k: v for k, v in want.items() if k != 'mean_speed_mps'}
