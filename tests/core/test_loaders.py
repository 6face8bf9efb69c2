"""Scenario and stack files (both read by `padai.config.load_yaml`) are read in bounded time and
memory, and a file that is wrong gives one line naming the file and the key, or the line and
column where there is no key (issue 15). Each case puts its bad value where both loaders read
a number: the scenario's `timeout_s`, the stack's `orchestrator.ready_timeout_s`."""

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from padai.config import ConfigError, MAX_DEPTH, MAX_VALUES, QUOTE_LIMIT
from padai.tools.cli import main
from padai.world.scenario import load_scenario, SCENARIO_DIR
from padai_ros.stack_file import load_stack  # ROS-free: the stack file's schema only

CROSSROAD = (SCENARIO_DIR / 'crossroad.yaml').read_text()
assert CROSSROAD.count('timeout_s: 25.0\n') == 1


def scenario_text(value: str, before: str = '') -> str:
    return before + CROSSROAD.replace('timeout_s: 25.0\n', f'timeout_s: {value}\n')


def stack_text(value: str, before: str = '') -> str:
    return (f'{before}orchestrator:\n  ready_timeout_s: {value}\n'
            'nodes: [{name: sim, module: padai_sim.sim_node}]\n')


# (loader, the file's text with a value in the place of a number, that number's key)
LOADERS = {'scenario': (load_scenario, scenario_text, 'timeout_s'),
           'stack': (load_stack, stack_text, 'orchestrator.ready_timeout_s')}
# Nine levels of ten aliases: 10^9 values in a file of 600 bytes.
LAUGHS = ''.join([f'a0: &a0 [{", ".join(["lol"] * 10)}]\n'] + [
    f'a{i}: &a{i} [{", ".join([f"*a{i - 1}"] * 10)}]\n' for i in range(1, 9)])


def refusal(tmp_path: Path, loader: str, text: str | bytes) -> str:
    """The one-line ConfigError of the loader on this file, starting with the file's path."""
    path = tmp_path / f'{loader}.yaml'
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ConfigError) as err:
        LOADERS[loader][0](path)
    msg = str(err.value)
    assert '\n' not in msg and msg.startswith(f'{path}: '), msg
    return msg[len(f'{path}: '):]


def limited_memory() -> None:
    """In the child: 3 GiB of address space, so that a file that blows up fails, not the
    machine."""
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


@pytest.mark.parametrize('loader', LOADERS)
def test_billion_laughs_refused_in_bounded_time_and_memory(tmp_path, loader):
    """The error message used to quote the expanded value: a repr of 10^9 items (it hung).
    In a child process with a time limit and 3 GiB of memory, so that a hang fails the test."""
    path = tmp_path / 'laughs.yaml'
    path.write_text(LOADERS[loader][1]('*a8', before=LAUGHS))
    code = ('from padai.tools.cli import main; sys.exit(main(sys.argv[1:]))' if loader ==
            'scenario' else 'from padai_ros.stack_file import load_stack; load_stack(sys.argv[1])')
    argv = ['simulate', '--scenario', str(path)] if loader == 'scenario' else [str(path)]
    env = {**os.environ, 'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1'}
    done = subprocess.run([sys.executable, '-c', f'import sys; {code}', *argv], env=env,
                          capture_output=True, text=True, timeout=60, preexec_fn=limited_memory)
    refused = f'{path}: a4: more than {MAX_VALUES} values with its aliases expanded (line 5, ' \
        'column 5)'
    if loader == 'scenario':
        assert (done.returncode, done.stderr) == (2, f'padai simulate: error: {refused}\n')
    else:  # the ConfigError's traceback: its last line
        assert done.stderr.splitlines()[-1] == f'padai.config.ConfigError: {refused}'


@pytest.mark.parametrize('loader', LOADERS)
def test_deep_nesting_refused_in_one_line(tmp_path, loader, capsys):
    """5000 nested lists used to end in a RecursionError 3000 lines long."""
    _, text, key = LOADERS[loader]
    msg = refusal(tmp_path, loader, text('[' * 5000 + ']' * 5000))
    assert msg.startswith(f'{key}[0][0]') and f'nested deeper than {MAX_DEPTH} levels' in msg
    if loader == 'scenario':
        assert main(['simulate', '--scenario', str(tmp_path / 'scenario.yaml')]) == 2
        assert capsys.readouterr().err == f'padai simulate: error: {tmp_path}/scenario.yaml: ' \
            f'{msg}\n'


@pytest.mark.parametrize('loader', LOADERS)
def test_duplicate_keys_refused(tmp_path, loader):
    """The last of two equal keys used to win without a word."""
    _, text, key = LOADERS[loader]
    name = key.rsplit('.', 1)[-1]
    msg = refusal(tmp_path, loader, text(f'25.0\n{"  " * key.count(".")}{name}: 30.0'))
    assert msg.startswith(f'{key}: key given twice, first on line ')


def test_merge_keys_may_still_be_overridden():
    """`<<: *anchor` then a key of the anchor's: the shipped files do it (one mode's agent is
    another's with a different arrival)."""
    both = load_scenario('crossroad').modes['both'].agents
    assert [a.name for a in both] == ['from_left', 'from_right']
    assert both[0].arrival.offset_s == (-1.5, 0.5)


@pytest.mark.parametrize('loader', LOADERS)
def test_an_alias_inside_its_own_anchor_is_refused(tmp_path, loader):
    _, text, key = LOADERS[loader]
    msg = refusal(tmp_path, loader, text('&me [1, *me]'))
    assert msg.startswith(f'{key}: alias *me inside its own anchor')


@pytest.mark.parametrize('loader', LOADERS)
def test_quoted_values_are_capped(tmp_path, loader):
    """A value of a megabyte used to be quoted whole."""
    _, text, key = LOADERS[loader]
    msg = refusal(tmp_path, loader, text('x' * 1_000_000))
    assert msg.startswith(f'{key}: expected a number in ') and 'xxx...xxx' in msg
    assert len(msg) < len(key) + 60 + QUOTE_LIMIT


@pytest.mark.parametrize('loader', LOADERS)
def test_syntax_errors_keep_their_line_and_column(tmp_path, loader):
    _, text, _ = LOADERS[loader]
    full = text('[25.0')
    line = full.splitlines().index(next(t for t in full.splitlines() if '[25.0' in t)) + 2
    msg = refusal(tmp_path, loader, full)
    assert msg.startswith(f'line {line}, column ') and 'not valid YAML' in msg, msg
    assert 'while parsing a flow sequence from line' in msg


@pytest.mark.parametrize('loader', LOADERS)
def test_invalid_utf8_names_the_file(tmp_path, loader):
    """It used to raise UnicodeDecodeError, which named no file."""
    _, text, _ = LOADERS[loader]
    raw = text('25.0').encode().replace(b'25.0', b'25.0 # \xff\xfe', 1)
    msg = refusal(tmp_path, loader, raw)
    assert msg.startswith('not UTF-8 text (byte ') and 'invalid start byte' in msg
