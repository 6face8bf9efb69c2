"""The stack description of `padai stack up`: its schema, parser and variables.

The stack description (YAML; the shipped one is `padai_bringup/config/stack.yaml`):

    orchestrator:                 # optional; the defaults of `Settings`
      ready_timeout_s: 60.0
      episode_timeout_s: 600.0
      connected_topics: [/padai/episode/status, ...]
    nodes:
      - name: sim                 # the node's name (`-r __node:=sim`), unique
        module: padai_sim.sim_node          # run as `python -m MODULE`, or:
        # executable: [${python}, path/to/script.py]   (a command, as a list or a string)
        parameters: {scenario: ${scenario}, lockstep: ${lockstep}}
        params_files: [sim.param.yaml]      # passed first; relative to the stack file
        remappings: {/padai/planning/trajectory: /other/trajectory}   # or to a ${variable}
        restart: never            # or on-failure: start it again when it exits (max_restarts)
        max_restarts: 3
        enabled_if: record        # run only when this variable is set
        disabled_if: external_planner       # run only when this variable is not set

`${name}` takes a variable of the run (`VARIABLES`, from the command line). A parameter that is
exactly one variable keeps its type and is left out (the node's default holds) when the
variable is not set; inside a longer string an unset variable reads as ''. A remapping to
exactly one variable is left out when the variable is not set (`gated_trajectory`,
`gate_closed_path` and `gate_closed_autoware` are the gate's topics with --gate, unset
without). Each node gets its
parameters in a params file of its own (`/**: ros__parameters:`), so types survive exactly.

ROS-free: reading and checking a stack file needs neither rclpy nor the generated messages.
"""

from __future__ import annotations

import argparse
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Any

import yaml

from padai.config import load_yaml, Reader
from padai_ros import topics
from padai_ros.supervise import ProcessSpec

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_STACK = REPO_ROOT / 'padai_bringup' / 'config' / 'stack.yaml'
VARIABLES = ('scenario', 'mode', 'seed', 'planner', 'checkpoint', 'lockstep', 'rerun',
             'rerun_path', 'record', 'external_planner', 'gate', 'gated_trajectory',
             'gate_closed_path', 'gate_closed_autoware', 'python')
RESTART = ('never', 'on-failure')
_NODE_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*$')
_WHOLE_VARIABLE = re.compile(r'\$\{(\w+)\}$')


@dataclass(frozen=True)
class Settings:
    """The orchestrator's own settings (the stack file's `orchestrator` section)."""

    ready_timeout_s: float = 60.0  # [s] from the start of the nodes to a connected graph
    episode_timeout_s: float = 600.0  # [s] wall time from a reset to its terminal status
    connected_topics: tuple[str, ...] = ()  # each needs a publisher and a subscriber
    tail_wait_s: float = 2.0  # [s] for the last steps' EgoState/Decision after the outcome
    # [s] the graph must stay connected this long before the first episode: seeing both ends
    # of a topic from here does not mean they have matched each other yet, and a step
    # published before they have is lost (in lockstep, the sim then waits for its timeout).
    settle_s: float = 1.0


@dataclass(frozen=True)
class NodeSpec:
    """One node of the stack description; `${...}` still unresolved."""

    name: str
    command: tuple[str, ...]  # ('-m', module) for a module, else the executable's argv
    parameters: dict[str, Any]
    params_files: tuple[str, ...]
    remappings: tuple[tuple[str, str], ...]
    restart: str
    max_restarts: int
    enabled_if: str | None
    disabled_if: str | None


@dataclass(frozen=True)
class Stack:
    file: Path
    settings: Settings
    nodes: tuple[NodeSpec, ...]


def _check_variables(r: Reader, key: str, value: Any) -> None:
    """Fail on a `${...}` that is malformed or names no variable."""
    texts = value if isinstance(value, list) else [value]
    for text in texts:
        if not isinstance(text, str):
            continue
        t = Template(text)
        if not t.is_valid():
            r.fail(key, '${name} references only', text)
        for name in t.get_identifiers():
            if name not in VARIABLES:
                r.fail(key, f'variables among {", ".join(VARIABLES)}', f'${{{name}}}')


def _scalar(value: Any) -> bool:
    return isinstance(value, (bool, int, float, str))


def _node(r: Reader, stack_dir: Path) -> NodeSpec:
    name = r.string('name')
    if not _NODE_NAME.match(name):
        r.fail(r.key('name'), 'a ROS node name (letters, digits, _)', name)
    module, executable = r.raw('module', None), r.raw('executable', None)
    if (module is None) == (executable is None):
        r.fail(r.path or '<node>', 'exactly one of module and executable',
               {'module': module, 'executable': executable})
    if module is not None:
        command = ('-m', r.string('module'))
    elif isinstance(executable, str):
        command = tuple(shlex.split(executable))
    else:
        command = r.strings('executable')
    if not command:
        r.fail(r.key('executable'), 'a command', executable)
    _check_variables(r, r.key('executable'), list(command))
    params = r.child('parameters', {})
    for key, value in params.data.items():
        ok = _scalar(value) or (isinstance(value, list) and value and all(
            _scalar(v) for v in value))
        if not isinstance(key, str) or not ok:
            params.fail(params.key(str(key)), 'a scalar or a list of scalars', value)
        _check_variables(params, params.key(key), value)
    files = r.strings('params_files', [])
    for i, path in enumerate(files):
        if not (stack_dir / path).is_file():
            r.fail(f'{r.key("params_files")}[{i}]', 'an existing file (relative to the stack '
                   'file)', path)
    remap = r.child('remappings', {})
    for key, value in remap.data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            remap.fail(remap.key(str(key)), 'a name to remap to', value)
        _check_variables(remap, remap.key(key), value)
    restart = r.string('restart', 'never', choices=RESTART)
    max_restarts = r.number('max_restarts', 3, lo=0, hi=100)
    if max_restarts != int(max_restarts):
        r.fail(r.key('max_restarts'), 'an integer', max_restarts)
    conditions = [r.string(key, choices=VARIABLES) if r.raw(key, None) is not None else None
                  for key in ('enabled_if', 'disabled_if')]
    return NodeSpec(name, command, dict(params.data),
                    tuple(str(stack_dir / p) for p in files), tuple(remap.data.items()),
                    restart, int(max_restarts), *conditions)


def load_stack(path: str | Path) -> Stack:
    """Read and check a stack description; raises ConfigError (`<file>: <key>: ...`)."""
    path = Path(path)
    r = Reader(path, load_yaml(path))
    d = Settings()
    o = r.child('orchestrator', {})
    settings = Settings(
        ready_timeout_s=o.number('ready_timeout_s', d.ready_timeout_s, lo=0.1, hi=3600.0),
        episode_timeout_s=o.number('episode_timeout_s', d.episode_timeout_s, lo=0.1,
                                   hi=86400.0),
        connected_topics=o.strings('connected_topics', list(d.connected_topics)),
        tail_wait_s=o.number('tail_wait_s', d.tail_wait_s, lo=0.0, hi=60.0),
        settle_s=o.number('settle_s', d.settle_s, lo=0.0, hi=60.0))
    o.done()
    nodes = []
    for node in r.items('nodes'):
        spec = _node(node, path.parent)
        node.done()
        if any(n.name == spec.name for n in nodes):
            node.fail(node.key('name'), 'a name no other node has', spec.name)
        nodes.append(spec)
    if not nodes:
        r.fail('nodes', 'at least one node', [])
    r.done()
    return Stack(path, settings, tuple(nodes))


def _resolve(value: Any, variables: dict[str, Any]) -> Any:
    """`value` with its `${...}` replaced (a whole-value variable keeps its type)."""
    if isinstance(value, list):
        return [_resolve(v, variables) for v in value]
    if not isinstance(value, str):
        return value
    whole = _WHOLE_VARIABLE.match(value)
    if whole:
        return variables[whole.group(1)]
    text = {k: '' if v is None else str(v).lower() if isinstance(v, bool) else str(v)
            for k, v in variables.items()}
    return Template(value).substitute(text)


def enabled(node: NodeSpec, variables: dict[str, Any]) -> bool:
    """Whether the node runs: its `enabled_if` variable, if any, is set (not None, False or
    ''), and its `disabled_if` variable, if any, is not."""
    def is_set(name: str) -> bool:
        return variables[name] not in (None, False, '')

    return ((node.enabled_if is None or is_set(node.enabled_if))
            and (node.disabled_if is None or not is_set(node.disabled_if)))


def process_spec(node: NodeSpec, variables: dict[str, Any], run_dir: Path) -> ProcessSpec:
    """The node's command line; writes its params file into `run_dir`."""
    if node.command[0] == '-m':
        argv = [sys.executable, *node.command]
    else:
        argv = [str(_resolve(a, variables)) for a in node.command]
    argv += ['--ros-args', '-r', f'__node:={node.name}']
    for path in node.params_files:
        argv += ['--params-file', path]
    params = {k: _resolve(v, variables) for k, v in node.parameters.items()}
    params = {k: v for k, v in params.items() if v is not None}
    if params:
        path = run_dir / f'{node.name}.param.yaml'
        path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
        argv += ['--params-file', str(path)]
    for src, dst in node.remappings:
        target = _resolve(dst, variables)
        if target not in (None, ''):
            argv += ['-r', f'{src}:={target}']
    return ProcessSpec(node.name, tuple(argv), node.restart == 'on-failure', node.max_restarts)


def variables_of(args: argparse.Namespace) -> dict[str, Any]:
    """The stack file's variables from `padai stack up`'s arguments."""
    rerun = args.rerun or [None]
    return {'scenario': args.scenario, 'mode': args.mode, 'seed': args.seed,
            'planner': args.planner, 'checkpoint': args.checkpoint, 'lockstep': args.lockstep,
            'rerun': rerun[0], 'rerun_path': rerun[1] if len(rerun) > 1 else None,
            'record': None if args.record is None else str(args.record),
            'external_planner': args.external_planner,
            'gate': True if args.gate else None,
            'gated_trajectory': topics.GATED_TRAJECTORY if args.gate else None,
            'gate_closed_path': topics.GATE_CLOSED_PATH if args.gate else None,
            'gate_closed_autoware': topics.GATE_CLOSED_AUTOWARE if args.gate else None,
            'python': sys.executable}
