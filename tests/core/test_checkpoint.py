"""A bad checkpoint given to `padai eval --planner padai --checkpoint F` is refused in one line
naming the file and what is wrong, exit status 2, before any episode runs (issue 15): junk,
cut-off and empty files, pickles that would run code, wrong types, missing keys and state
dicts that do not fit the model the checkpoint's own configs describe."""

import os
import pickle
from pathlib import Path

import pytest
import torch

from padai.decision.policy_io import EnvConfig
from padai.model.checkpoint import check_policy, initial_checkpoint, load_checkpoint
from padai.planners import PadaiPlanner
from padai.shipped import shipped_policy
from padai.tools.cli import main

SCENARIO = 't_intersection'


@pytest.fixture(scope='module')
def good(tmp_path_factory) -> Path:
    """An untrained policy's checkpoint: what padai train writes, without the training."""
    return initial_checkpoint(tmp_path_factory.mktemp('ckpt') / 'good.pt',
                              EnvConfig(scenario=SCENARIO))


class RunsCode:
    """Unpickling it would create MARKER (a shell command in a real attack)."""

    marker: Path

    def __reduce__(self):
        return os.mkdir, (str(self.marker),)


def edited(edit):
    """A case that loads the good checkpoint, edits it and saves it again."""
    def write(good: Path, path: Path) -> None:
        ckpt = load_checkpoint(good)
        edit(ckpt)
        torch.save(ckpt, path)
    return write


def reshaped(ckpt: dict) -> None:
    ckpt['model']['actor.out.weight'] = torch.zeros(3, 3, 3)


# name -> (how to write the file from the good one, the error after '<file>: ')
CASES = {
    'empty': (lambda good, path: path.write_bytes(b''),
              'cannot be read as a checkpoint (empty or cut short)'),
    'random': (lambda good, path: path.write_bytes(bytes(range(256)) * 16),
               'cannot be read as a checkpoint (refused by the weights-only unpickler'),
    'truncated': (lambda good, path: path.write_bytes(good.read_bytes()[:4000]),
                  'cannot be read as a checkpoint (PytorchStreamReader failed reading zip'),
    'text': (lambda good, path: path.write_text('not a checkpoint\n'),
             'cannot be read as a checkpoint (refused by the weights-only unpickler'),
    'code_in_a_pickle': (lambda good, path: path.write_bytes(pickle.dumps(RunsCode())),
                         'cannot be read as a checkpoint (refused by the weights-only '
                         'unpickler'),
    'code_in_a_checkpoint': (lambda good, path: torch.save({'format': 1, 'x': RunsCode()}, path),
                             'cannot be read as a checkpoint (refused by the weights-only '
                             'unpickler: Trying to load unsupported GLOBAL posix.mkdir'),
    'a_tensor': (lambda good, path: torch.save(torch.zeros(3), path),
                 'not a padai checkpoint of format 1 (a Tensor)'),
    'format_2': (edited(lambda c: c.update(format=2)),
                 'not a padai checkpoint of format 1 (format 2)'),
    'no_model': (edited(lambda c: c.pop('model')), 'model: missing (a policy checkpoint holds'),
    'no_env': (edited(lambda c: c.pop('env')), 'env: missing'),
    'model_a_list': (edited(lambda c: c.update(model=[1, 2])),
                     'model: expected a state dict (names and tensors), got [1, 2]'),
    'wrong_shape': (edited(reshaped), 'model.actor.out.weight: expected a tensor of shape '
                    '[2, 64], got [3, 3, 3]'),
    'extra_tensor': (edited(lambda c: c['model'].update(bogus=torch.zeros(1))),
                     'model.bogus: in no module of the policy'),
    'obs_shapes_text': (edited(lambda c: c.update(obs_shapes='abc')),
                        "obs_shapes: expected observation keys and their shapes (lists of sizes), "
                        "got 'abc'"),
    'action_dim_text': (edited(lambda c: c.update(action_dim='two')),
                        "action_dim: expected a positive integer, got 'two'"),
    'policy_config_unknown': (edited(lambda c: c['policy_config'].update(colour=1)),
                              "policy_config: unknown fields ['colour']"),
    'huge_model': (edited(lambda c: c['policy_config'].update(width=10 ** 7)),  # not allocated
                   'model.encoder.subgraph.first.linear.weight: expected a tensor of shape '
                   '[5000000, 14], got [32, 14]'),
    'env_unknown': (edited(lambda c: c['env'].update(colour=1)), "env: unknown fields ['colour']"),
    'env_wrong_type': (edited(lambda c: c['env'].update(t_exec_s='fast')),
                       "env.t_exec_s: expected a number, got 'fast'"),
    'env_other_observation': (edited(lambda c: c['env']['observation'].update(max_polylines=40)),
                              'obs_shapes.polyline_mask: expected [40] (what its '
                              'env.observation settings observe), got [48]'),
}


@pytest.mark.parametrize('case', CASES)
def test_bad_checkpoint_is_one_line_and_exit_status_2(good, tmp_path, capsys, case):
    write, words = CASES[case]
    RunsCode.marker = tmp_path / 'code_ran'
    path = tmp_path / f'{case}.pt'
    write(good, path)
    assert main(['eval', '--scenario', SCENARIO, '--planner', 'padai', '--checkpoint',
                 str(path), '--episodes', '1']) == 2
    out = capsys.readouterr()
    assert out.out == ''
    assert out.err.startswith(f'padai eval: error: {path}: {words}'), out.err
    assert out.err.count('\n') == 1 and 'Traceback' not in out.err
    assert not RunsCode.marker.exists()


def test_the_good_checkpoint_and_the_shipped_ones_pass(good):
    check_policy(load_checkpoint(good), good)
    planner = PadaiPlanner(str(good), backend='torch')
    assert planner.config.scenario == SCENARIO
    for name in ('crossroad', 'overtake', 't_intersection'):
        path = shipped_policy(name)
        if path is not None:
            check_policy(load_checkpoint(path), path)
