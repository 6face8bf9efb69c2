"""`padai train` as a command: every default in --help, an --out folder holding a run refused
unless --resume or --overwrite says what to do with it, clear --resume errors, and the
progress lines written when stderr is not a terminal."""

import argparse
import contextlib
import io
import re
import shutil

import pytest
import torch
from policy_checkpoints import TINY_RUN, train_cli

from padai.learning.train import add_arguments
from padai.learning.train_log import read_scalars, RecentEpisodes
from padai.model.checkpoint import load_checkpoint

# Two PPO updates of 32 steps, a progress line after each.
TWO_UPDATES = ('--scenario', 't_intersection', *TINY_RUN, '--total-steps', '64', '--width', '16',
               '--t-exec', '2.0', '--log-every', '0')


@pytest.fixture(scope='module')
def trained(tmp_path_factory):
    """A finished two-update run: its folder, and what it wrote on stderr (not a terminal)."""
    out = tmp_path_factory.mktemp('train_cli') / 'run'
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert train_cli(*TWO_UPDATES, '--out', str(out)) == 0
    return out, err.getvalue()


def test_help_shows_every_default():
    p = argparse.ArgumentParser()
    add_arguments(p)
    for action in p._actions:
        if action.help != argparse.SUPPRESS and not action.required and action.dest != 'help':
            assert 'default' in action.help, action.option_strings
    text = p.format_help()
    assert '(default: 8)' in text and '(default: 128)' in text  # num_envs, num_steps
    assert 'async_envs=True' in text and 'use_safety=True' in text  # the switches


def test_progress_lines_off_a_terminal(trained):
    _, err = trained
    pattern = (r'train t_intersection: (\d+)/64 steps \(\d+%\), [\d.]+ steps/s, \d+:\d\d:\d\d '
               r'elapsed, (\d+:\d\d:\d\d|\?) left; (\d+) episodes, success (\d+%|-), '
               r'collision (\d+%|-), return (-?\d+\.\d\d|-)')
    lines = [re.fullmatch(pattern, line) for line in err.splitlines()]
    assert lines and all(lines), err
    assert [m.group(1) for m in lines] == ['32', '64']  # one per update with --log-every 0
    assert int(lines[1].group(3)) >= int(lines[0].group(3))  # episodes add up


@pytest.mark.parametrize('name', ['scalars.csv', 'last.pt', 'config.json',
                                  'checkpoints/step_000000032.pt',
                                  'tb/events.out.tfevents.1.host.1.0'])
def test_out_holding_a_run_is_refused(tmp_path, capsys, name):
    out = tmp_path / 'run'
    (out / name).parent.mkdir(parents=True)
    (out / name).write_text('old run\n')
    assert train_cli(*TWO_UPDATES, '--out', str(out)) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and f'--out {out} already holds a training run' in err
    assert '--resume' in err and '--overwrite' in err
    assert (out / name).read_text() == 'old run\n'
    written = [f.relative_to(out).as_posix() for f in out.rglob('*') if f.is_file()]
    assert written == [name]  # refused before config.json or anything else was written


def test_overwrite_clears_only_the_trainers_files(trained, tmp_path, capsys):
    out = tmp_path / 'run'
    shutil.copytree(trained[0], out)
    stale = [out / 'checkpoints' / 'step_000099999.pt', out / 'tb' / 'events.out.tfevents.0.h',
             out / 'rllib' / 'learner_group' / 'learner' / 'state.pkl',
             out / 'rllib' / 'rllib_checkpoint.json']  # an RLlib run's own checkpoint
    for path in stale:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text('stale\n')
    (out / 'notes.txt').write_text('mine\n')
    assert train_cli(*TWO_UPDATES, '--total-steps', '32', '--out', str(out), '--overwrite') == 0
    assert not any(path.exists() for path in stale) and not (out / 'tb').exists()
    assert not (out / 'rllib').exists()  # its folders too, however deep
    assert (out / 'notes.txt').read_text() == 'mine\n'
    assert sorted(p.name for p in (out / 'checkpoints').iterdir()) == ['step_000000032.pt']
    steps, _ = read_scalars(out / 'scalars.csv')['losses/value_loss']
    assert steps == [32]  # not appended to the old run's 32, 64
    assert (out / 'scalars.csv').read_text().count('step,wall_s,tag,value') == 1
    assert load_checkpoint(out / 'last.pt')['global_step'] == 32


def test_resume_continues_the_run(trained, tmp_path):
    out = tmp_path / 'run'
    shutil.copytree(trained[0], out)
    assert train_cli(*TWO_UPDATES, '--total-steps', '96', '--out', str(out),
                     '--resume', str(out / 'last.pt')) == 0
    steps, _ = read_scalars(out / 'scalars.csv')['losses/value_loss']
    assert steps == [32, 64, 96]
    assert load_checkpoint(out / 'last.pt')['global_step'] == 96


def test_resume_errors_name_the_path_and_what_was_expected(tmp_path, capsys):
    text = tmp_path / 'notes.txt'
    text.write_text('not a checkpoint\n')
    plain = tmp_path / 'weights.pt'
    torch.save({'weights': torch.zeros(2)}, plain)
    for path, reason in ((tmp_path / 'missing.pt', 'no such file'),
                         (text, 'cannot be read as a checkpoint'),
                         (plain, 'not a padai checkpoint')):
        out = tmp_path / f'out_{path.stem}'
        assert train_cli(*TWO_UPDATES, '--out', str(out), '--resume', str(path)) == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1, err
        assert f'--resume {path}: {reason}' in err
        assert 'expected a checkpoint written by padai train' in err
        assert not out.exists()  # refused before anything was written


def test_recent_episodes_cover_about_the_last_hundred():
    recent = RecentEpisodes(window=100)
    assert recent.text() == '0 episodes, success -, collision -, return -'
    for success, collision, ret in ((0.0, 1.0, -1.0), (0.5, 0.5, 0.0), (1.0, 0.0, 2.0)):
        recent.add({'charts/episodes': 60.0, 'charts/success_rate': success,
                    'charts/collision_rate': collision, 'charts/episodic_return': ret})
    recent.add({'charts/reward': 0.1})  # an update in which no episode ended
    # The last two updates (120 episodes) cover the window; the first has dropped out.
    assert recent.text() == '180 episodes, success 75%, collision 25%, return 1.00'


def test_several_scenarios_train_one_policy_on_all(tmp_path):
    """`--scenario A B`: the run's settings and checkpoint name both (`also_scenarios`), so the
    environment drew from both and the planner takes the policy in either without a warning."""
    import json

    out = tmp_path / 'run'
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert train_cli('--scenario', 't_intersection', 'crossroad', *TINY_RUN, '--width', '16',
                         '--t-exec', '2.0', '--out', str(out)) == 0
    env = json.loads((out / 'config.json').read_text())['env']
    assert (env['scenario'], env['also_scenarios']) == ('t_intersection', ['crossroad'])
    assert load_checkpoint(out / 'last.pt')['env']['also_scenarios'] == ['crossroad']
    assert 'train t_intersection+crossroad' in err.getvalue()
