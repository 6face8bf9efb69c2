"""`padai stack up` against dummy nodes: crash reports, shutdown, stack file checks, results."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from padai.config import ConfigError
from padai.evaluation.evaluate import EvalConfig, evaluate, load_results
from padai.tools.cli import build_parser, main
from padai_ros.stack_file import DEFAULT_STACK, enabled, load_stack, process_spec, variables_of
from padai_ros.supervise import DomainLock

REPO_ROOT = Path(__file__).resolve().parents[2]

# A stand-in for the sim node: serves ResetEpisode and then publishes `steps` + 1 steps
# (0..steps) of EgoState and EpisodeStatus, 10 ms apart. Step k: ego speed seed + k [m/s],
# sim time 0.1 k [s]; step 1 is refused; the last step's outcome is success for an even seed,
# collision for an odd one, and its EgoState comes after its status (topics keep no common
# order); a seed divisible by 3 is untimed. With `stall`, only step 0 is published. Each reset
# touches `<marker>`. With `die_on_reset` N > 0, the N-th reset kills the process (exit 5).
FAKE_SIM = """
import os
import sys
from pathlib import Path

import rclpy
from rclpy.node import Node

from padai_msgs.msg import EgoState, EpisodeStatus
from padai_msgs.srv import ResetEpisode
from padai_ros import qos, topics
from padai_ros.node import spin_node


class FakeSim(Node):
    def __init__(self):
        super().__init__('fake_sim')
        self.steps = self.declare_parameter('steps', 4).value
        self.stall = self.declare_parameter('stall', False).value
        self.marker = self.declare_parameter('marker', '').value
        self.die_on_reset = self.declare_parameter('die_on_reset', 0).value
        self.resets = 0
        self.status = self.create_publisher(EpisodeStatus, topics.EPISODE_STATUS, qos.OBSERVER)
        self.ego = self.create_publisher(EgoState, topics.EGO_STATE, qos.OBSERVER)
        self.create_service(ResetEpisode, topics.RESET_EPISODE, self.reset)
        self.job, self.k = None, 0
        self.create_timer(0.01, self.step)

    def reset(self, request, response):
        self.resets += 1
        if self.resets == self.die_on_reset:
            print('fake_sim: dying on purpose', file=sys.stderr, flush=True)
            os._exit(5)
        self.job, self.k = request, 0
        if self.marker:
            Path(self.marker).touch()
        response.success, response.message = True, f'{request.mode} seed {request.seed}'
        return response

    def step(self):
        if self.job is None or (self.stall and self.k > 0):
            return
        k, job = self.k, self.job
        t = 0.1 * k
        stamp = rclpy.time.Time(nanoseconds=round(t * 1e9)).to_msg()
        ego = EgoState(speed_mps=float(job.seed + k))
        ego.header.stamp = stamp
        status = EpisodeStatus(scenario=job.scenario, mode=job.mode, seed=job.seed, step=k,
                               sim_time_s=t, refused='no trajectory' if k == 1 else '',
                               untimed=job.seed % 3 == 0)
        status.header.stamp = stamp
        if k == self.steps:
            status.outcome = EpisodeStatus.COLLISION if job.seed % 2 else EpisodeStatus.SUCCESS
            status.reason = 'collision with 7' if job.seed % 2 else 'reached the goal'
            self.status.publish(status)
            self.ego.publish(ego)
            self.job = None
            return
        self.ego.publish(ego)
        self.status.publish(status)
        self.k += 1


sys.exit(spin_node(FakeSim))
"""

# A stand-in for the planner: one Decision per EgoState, stamped alike, computed in
# (step + 1) ms, so the terminal step's decision (which the in-process evaluation never
# makes) is there to be left out.
FAKE_PLANNER = """
import sys

from rclpy.node import Node

from padai_msgs.msg import Decision, EgoState
from padai_ros import qos, topics
from padai_ros.node import spin_node


class FakePlanner(Node):
    def __init__(self):
        super().__init__('fake_planner')
        self.pub = self.create_publisher(Decision, topics.DECISION, qos.OBSERVER)
        self.create_subscription(EgoState, topics.EGO_STATE, self.plan, qos.OBSERVER)

    def plan(self, ego):
        t = ego.header.stamp.sec + ego.header.stamp.nanosec * 1e-9
        msg = Decision(planner='fake', compute_time_s=1e-3 * (round(t / 0.1) + 1))
        msg.header = ego.header
        self.pub.publish(msg)


sys.exit(spin_node(FakePlanner))
"""

# A ROS node that ignores SIGINT and SIGTERM and starts a child of its own: only SIGKILL to
# the process group ends both.
STUBBORN = """
import signal, subprocess, sys

import rclpy

rclpy.init(args=sys.argv)
node = rclpy.create_node('stubborn')
signal.signal(signal.SIGINT, signal.SIG_IGN)  # after rclpy.init, which installs its own
signal.signal(signal.SIGTERM, signal.SIG_IGN)
child = subprocess.Popen(['sleep', '60'])
while True:
    rclpy.spin_once(node, timeout_sec=0.1)
"""

CRASHER = """
import sys, time
time.sleep(0.3)
print('crasher: the dummy failed on purpose', file=sys.stderr)
sys.exit(3)
"""


def write_stack(tmp_path, nodes, connected=('/padai/episode/status',), name='stack.yaml'):
    """A stack file with these node entries (dicts) and short timeouts."""
    path = tmp_path / name
    path.write_text(json.dumps({
        'orchestrator': {'ready_timeout_s': 60.0, 'episode_timeout_s': 60.0,
                         'connected_topics': list(connected)},
        'nodes': nodes}))  # JSON is YAML
    return path


def script(tmp_path, name, text):
    """A dummy node program: the executable entry of a stack file that runs it."""
    path = tmp_path / f'{name}.py'
    path.write_text(text)
    return ['${python}', str(path)]


def stack_up(*args):
    """`padai stack up ARGS` as a process, with stderr captured."""
    return subprocess.Popen([sys.executable, '-m', 'padai.tools.cli', 'stack', 'up',
                             *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stalled_run(tmp_path, node):
    """`padai stack up` of the fake sim (which stalls after step 0) and `node` (a stack file
    entry), once the graph is connected and the first episode has begun."""
    marker = tmp_path / 'reset'
    stack = write_stack(tmp_path, [
        {'name': 'sim', 'executable': script(tmp_path, 'fake_sim', FAKE_SIM),
         'parameters': {'stall': True, 'marker': str(marker)}}, node])
    proc = stack_up('--stack', stack, '--scenario', 'overtake')
    deadline = time.monotonic() + 60
    while not marker.exists():  # the first episode is running, and stalls
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, 'the fake sim was never reset'
        time.sleep(0.05)
    return proc


def descendants(pid):
    """Every process below `pid`, as psutil processes."""
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def alive(procs):
    """Those of `procs` still running (a zombie, waiting for its parent, does not count)."""
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def test_episodes_against_a_fake_sim_give_the_eval_json(tmp_path):
    stack = write_stack(tmp_path, [
        {'name': 'sim', 'executable': script(tmp_path, 'fake_sim', FAKE_SIM)},
        {'name': 'planner', 'executable': script(tmp_path, 'fake_planner', FAKE_PLANNER)},
    ], connected=('/padai/episode/status', '/padai/ego/state', '/padai/planning/decision'))
    out = tmp_path / 'results.json'
    proc = stack_up('--stack', stack, '--scenario', 'overtake', '--planner', 'constant_speed',
                    '--episodes', 3, '--seed', 10, '--json', out)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr

    res = load_results(out)
    modes = list(res['modes'])
    assert [(r['index'], r['mode'], r['seed']) for r in res['runs']] == [
        (0, modes[0], 10), (1, modes[1], 11), (2, modes[2], 12)]
    for run in res['runs']:
        # Speeds seed + k over steps k = 0..4: mean seed + 2; the terminal ego state counts.
        assert run['mean_speed_mps'] == pytest.approx(run['seed'] + 2.0)
        assert run['steps'] == 4 and run['duration_s'] == pytest.approx(0.4)
        assert run['refused_steps'] == 1
        assert run['outcome'] == ('collision' if run['seed'] % 2 else 'success')
        assert run['reason'] == ('collision with 7' if run['seed'] % 2 else 'reached the goal')
        assert run['untimed'] == (run['seed'] % 3 == 0)  # the overtake is benchmark v2
    assert res['untimed_share'] == pytest.approx(1 / 3)
    assert res['success_rate'] == pytest.approx(2 / 3)
    assert res['collision_rate'] == pytest.approx(1 / 3)
    assert res['mean_speed_mps'] == pytest.approx(13.0)  # successful runs only: 12 and 14
    # Plans of steps 0..3 (1..4 ms) each episode; the terminal step's decision is not a plan.
    t = res['plan_time_ms']
    assert t['calls'] == 12 and t['mean'] == pytest.approx(2.5) and t['p50'] == pytest.approx(
        2.5)
    assert list(res['per_mode']) == modes[:3]
    assert res['per_mode'][modes[1]]['collision_rate'] == 1.0
    assert res['planner'] == 'constant_speed' and res['workers'] == 1
    assert res['scenario'] == 'overtake' and res['episodes'] == 3 and res['seed'] == 10
    # The same schema as padai eval, key for key, and the stack's own two.
    ref = evaluate(EvalConfig('overtake', 'constant_speed', episodes=1))
    assert set(res) == set(ref) | {'stepping', 'tick_latency_ms'}
    assert set(res['runs'][0]) == set(ref['runs'][0])
    assert res['stepping'] == 'lockstep' and res['tick_latency_ms']['ticks'] >= 0
    assert set(res['per_mode'][modes[0]]) == set(ref['per_mode'][modes[0]])
    assert 'overtake / constant_speed: 3 episodes' in stdout and f'wrote {out}' in stdout
    # Nodes that stop on SIGINT are gone within the first grace period.
    took = float(re.search(r'stopped 2 nodes in ([0-9.]+) s', stderr).group(1))
    assert took < 2.0, stderr


def test_a_node_crash_keeps_the_finished_episodes_in_the_json(tmp_path):
    """The sim dies at the third reset: the two finished episodes are written, marked partial."""
    stack = write_stack(tmp_path, [
        {'name': 'sim', 'executable': script(tmp_path, 'fake_sim', FAKE_SIM),
         'parameters': {'die_on_reset': 3}}])
    out = tmp_path / 'results.json'
    proc = stack_up('--stack', stack, '--scenario', 'overtake', '--planner', 'constant_speed',
                    '--episodes', 4, '--seed', 10, '--json', out)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    res = load_results(out)
    assert [r['seed'] for r in res['runs']] == [10, 11] and res['episodes'] == 2
    assert res['partial']['planned_episodes'] == 4
    assert res['partial']['stopped_because'].startswith("node 'sim' exited with code 5")
    assert 'wrote the 2 finished of 4 episodes (partial)' in stderr


def test_no_socket_of_a_run_is_bound_beyond_loopback(tmp_path):
    """The orchestrator and every node bind their DDS sockets to the loopback interface (or a
    multicast group joined there), none to 0.0.0.0 or an outside address."""
    from padai_ros.network import beyond_loopback
    proc = stalled_run(tmp_path, {'name': 'planner', 'executable': script(
        tmp_path, 'fake_planner', FAKE_PLANNER)})
    try:
        processes = [psutil.Process(proc.pid)] + descendants(proc.pid)
        sockets = [c for p in processes for c in p.net_connections(kind='inet')]
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert len(sockets) >= 6, sockets  # three participants, two or more sockets each
    assert not beyond_loopback({c.laddr.ip for c in sockets}), sockets


def test_nodes_die_with_a_killed_orchestrator(tmp_path):
    """SIGKILL of padai stack up (no chance to stop anything) still ends every node."""
    proc = stalled_run(tmp_path, {'name': 'planner', 'executable': script(
        tmp_path, 'fake_planner', FAKE_PLANNER)})
    children = descendants(proc.pid)
    assert len(children) >= 2
    proc.kill()
    proc.communicate(timeout=10)
    deadline = time.monotonic() + 5.0
    while alive(children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(children), alive(children)


@pytest.mark.parametrize('content, words', [
    (None, 'no such checkpoint'),
    (b'not a checkpoint', 'cannot be read as a checkpoint'),
])
def test_a_bad_checkpoint_is_refused_before_any_node_starts(tmp_path, content, words):
    path = tmp_path / 'policy.pt'
    if content is not None:
        path.write_bytes(content)
    proc = stack_up('--scenario', 'crossroad', '--planner', 'padai', '--checkpoint', path)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2, stderr
    assert words in stderr and str(path) in stderr and 'Traceback' not in stderr
    assert 'nodes (' not in stderr  # the run never started its nodes


def test_outside_the_built_workspace_it_says_what_to_source(tmp_path):
    """The venv alone (no `source scripts/env.sh`): padai_msgs is not importable."""
    env = {'PATH': '/usr/bin:/bin', 'HOME': str(tmp_path)}
    done = subprocess.run([sys.executable, '-m', 'padai.tools.cli', 'stack', 'up',
                           '--scenario', 'crossroad'], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=60)
    assert done.returncode == 2, done.stderr
    assert 'source scripts/env.sh' in done.stderr and 'Traceback' not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_crash_is_reported_with_name_code_and_stderr_tail(tmp_path):
    stack = write_stack(tmp_path, [
        {'name': 'sleeper', 'executable': ['${python}', '-c', 'import time; time.sleep(60)']},
        {'name': 'crasher', 'executable': script(tmp_path, 'crasher', CRASHER),
         'restart': 'on-failure', 'max_restarts': 1},
    ])
    t0 = time.monotonic()
    proc = stack_up('--stack', stack, '--scenario', 'overtake')
    while len(alive(descendants(proc.pid))) < 2:
        assert proc.poll() is None and time.monotonic() - t0 < 30
        time.sleep(0.02)
    children = descendants(proc.pid)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1, stderr
    assert "node 'crasher' exited with code 3; restart 1 of 1" in stderr
    assert "node 'crasher' exited with code 3; last lines of its stderr" in stderr
    assert '  | crasher: the dummy failed on purpose' in stderr
    assert 'logs kept in' in stderr
    assert time.monotonic() - t0 < 30
    assert children and not alive(children)


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_every_process_within_5_s(tmp_path, signum):
    proc = stalled_run(tmp_path, {'name': 'stubborn', 'executable': script(
        tmp_path, 'stubborn', STUBBORN)})
    children = descendants(proc.pid)
    assert len(children) >= 3  # sim, stubborn and its sleep
    t0 = time.monotonic()
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=10)
    took = time.monotonic() - t0
    left = alive(children)
    print(f'{signal.Signals(signum).name}: everything gone after {took:.2f} s')
    assert proc.returncode == 128 + signum, stderr
    assert not left, left
    assert took < 5.0, stderr
    assert f'{signal.Signals(signum).name}: stopping' in stderr


@pytest.mark.parametrize('text, key', [
    ('nodes: []', 'nodes: expected at least one node'),
    ('nodes: [{name: sim}]', 'nodes[0]: expected exactly one of module and executable'),
    ('nodes: [{name: a, module: m}, {name: a, module: m}]',
     'nodes[1].name: expected a name no other node has'),
    ('nodes: [{name: "a-b", module: m}]', 'nodes[0].name: expected a ROS node name'),
    ('nodes: [{name: a, module: m, restart: sometimes}]', 'nodes[0].restart: expected one of'),
    ('nodes: [{name: a, module: m, parameters: {seed: "${sed}"}}]',
     'nodes[0].parameters.seed: expected variables among scenario'),
    ('nodes: [{name: a, module: m, parameters: {x: {y: 1}}}]',
     'nodes[0].parameters.x: expected a scalar or a list of scalars'),
    ('nodes: [{name: a, module: m, enabled_if: viewer}]', 'nodes[0].enabled_if: expected one'),
    ('nodes: [{name: a, module: m, params_files: [nope.yaml]}]',
     'nodes[0].params_files[0]: expected an existing file'),
    ('nodes: [{name: a, module: m, remap: {}}]', 'nodes[0].remap: unknown key'),
    ('orchestrator: {ready_timeout: 3}\nnodes: [{name: a, module: m}]',
     'orchestrator.ready_timeout: unknown key'),
    ('nodes: [{name: a, module: m}]\nnode: []', 'node: unknown key'),
])
def test_stack_file_errors_name_the_file_and_the_key(tmp_path, capsys, text, key):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_stack(path)
    assert str(err.value).startswith(f'{path}: {key}') and '\n' not in str(err.value)
    # Through the command line: one line, exit status 2, before anything is started.
    assert main(['stack', 'up', '--stack', str(path)]) == 2
    stderr = capsys.readouterr().err
    assert stderr == f'padai stack: error: {err.value}\n'


def test_shipped_stack_file(tmp_path):
    stack = load_stack(DEFAULT_STACK)
    args = build_parser().parse_args(['stack', 'up', '--seed', '7'])
    variables = variables_of(args)
    nodes = [n for n in stack.nodes if enabled(n, variables)]
    assert [n.name for n in nodes] == ['sim', 'visibility', 'prediction', 'planner']
    specs = {n.name: process_spec(n, variables, tmp_path) for n in nodes}
    assert specs['sim'].argv[1:6] == ('-m', 'padai_sim.sim_node', '--ros-args', '-r',
                                      '__node:=sim')
    sim = (tmp_path / 'sim.param.yaml').read_text()
    # Typed values, and no `mode` (unset): the node's default holds.
    assert 'seed: 7' in sim and 'lockstep: true' in sim and 'mode' not in sim
    assert 'checkpoint' not in (tmp_path / 'planner.param.yaml').read_text()
    args = build_parser().parse_args(
        ['stack', 'up', '--rerun', 'save', 'x.rrd', '--record', 'bags'])
    assert {'viz', 'record'} <= {n.name for n in stack.nodes if enabled(n, variables_of(args))}
    args = build_parser().parse_args(['stack', 'up', '--external-planner'])
    assert args.external_planner == 'external'
    assert [n.name for n in stack.nodes if enabled(n, variables_of(args))] == [
        'sim', 'visibility', 'prediction']
    assert '-r' not in specs['sim'].argv[6:]  # without the gate the sim's inputs stay
    # The gate in front of the stack's planner or an outside one; the sim follows it only.
    for extra in ([], ['--external-planner']):
        args = build_parser().parse_args(['stack', 'up', '--gate', *extra])
        variables = variables_of(args)
        names = [n.name for n in stack.nodes if enabled(n, variables)]
        assert names == ['sim', 'visibility', 'prediction', *([] if extra else ['planner']),
                         'gate']
        sim = process_spec(next(n for n in stack.nodes if n.name == 'sim'), variables, tmp_path)
        remaps = [sim.argv[k + 1] for k in range(6, len(sim.argv)) if sim.argv[k] == '-r']
        assert remaps == ['/padai/planning/trajectory:=/padai/gate/trajectory',
                          '/padai/ego/path_command:=/padai/gate/closed_path',
                          '/padai/ego/autoware_trajectory:='
                          '/padai/gate/closed_autoware_trajectory']


@pytest.mark.parametrize('gate', [False, True])
def test_an_outside_planner_is_scored_as_padai_eval_scores(tmp_path, gate):
    """examples/lane_follower.py, a plain rclpy node started on its own, drives a crossroad
    episode that `padai stack up --external-planner` scores: padai eval's schema, the outside
    node's name, no plan times (it sends no Decision), every tick answered; the same behind the
    safety gate (`--gate`: the sim follows the gate, which passes the lane follower's plans on
    while nothing is in the way)."""
    lock = DomainLock.acquire()
    env = dict(os.environ, ROS_DOMAIN_ID=str(lock.domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', RCUTILS_LOGGING_BUFFERED_STREAM='0',
               PYTHONUNBUFFERED='1')  # its log lines in the file as they are written
    log = tmp_path / 'lane_follower.log'
    with open(log, 'w') as sink:
        outside = subprocess.Popen([sys.executable, str(REPO_ROOT / 'examples/lane_follower.py')],
                                   env=env, stdout=sink, stderr=subprocess.STDOUT)
    out = tmp_path / 'results.json'
    try:
        proc = stack_up('--external-planner', 'lane_follower', '--scenario', 'crossroad',
                        '--mode', 'none', '--episodes', 1, '--seed', 3, '--domain-id',
                        lock.domain_id, '--json', out, *(['--gate'] if gate else []))
        try:
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:  # timed out: stop it and its nodes
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=10)
    finally:
        outside.send_signal(signal.SIGINT)
        outside.wait(timeout=10)
        lock.close()
    assert proc.returncode == 0, stderr
    assert 'incompatible' not in stderr.lower(), stderr  # the probe matches volatile plans
    res = load_results(out)
    ref = evaluate(EvalConfig('crossroad', 'constant_speed', episodes=1, gate=gate))
    assert set(res) == set(ref) | {'stepping', 'tick_latency_ms'}
    assert set(res['runs'][0]) == set(ref['runs'][0])
    assert res['planner'] == 'lane_follower' and res['checkpoint'] is None
    assert res['gate'] is gate
    if gate:
        assert res['runs'][0]['gate'] == {'replaced_steps': 0, 'replacements': 0}
    (run,) = res['runs']
    assert (run['mode'], run['seed'], run['outcome']) == ('none', 3, 'success'), run
    assert run['refused_steps'] == 0
    # At a constant speed in 9..11 m/s from s = 80 m to the goal at s = 190 m.
    assert 9.0 <= run['mean_speed_mps'] <= 11.0
    assert run['steps'] * 0.1 * run['mean_speed_mps'] == pytest.approx(110.0, abs=1.5)
    assert res['plan_time_ms'] == {'p50': None, 'p95': None, 'p99': None, 'mean': None,
                                   'calls': 0}
    latency = res['tick_latency_ms']
    assert latency['answered'] == run['steps'] and latency['unanswered'] == 0, latency
    assert f'crossroad / lane_follower{" (gated)" if gate else ""}: 1 episodes' in stdout
    assert 'episode crossroad/none seed 3' in log.read_text()  # the status names the scenario


def test_the_gated_stack_matches_the_gated_in_process_evaluation(tmp_path):
    """`padai stack up --gate` (the gate node between the planner node and the sim, lockstep)
    drives the episodes `padai eval --gate` drives, with the same replaced steps, and the bag
    holds the gate's verdicts."""
    from padai_ros import topics
    from padai_ros.bag_io import read_messages

    out, bag = tmp_path / 'gated.json', tmp_path / 'bag'
    proc = stack_up('--scenario', 't_intersection', '--planner', 'constant_speed', '--gate',
                    '--mode', 'early', '--episodes', 2, '--seed', 2001, '--json', out,
                    '--record', bag)
    _, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 0, stderr
    ros = load_results(out)
    from padai.evaluation.evaluate import build_planner, run_one
    from padai.sim.simulator import Simulator
    from padai.world.scenario import load_scenario

    sim = Simulator(load_scenario('t_intersection'))
    planner = build_planner('constant_speed', gate=True)
    assert ros['gate'] is True
    for run in ros['runs']:
        want, _ = run_one(sim, planner, run['index'], 'early', run['seed'])
        assert run['mean_speed_mps'] == pytest.approx(want['mean_speed_mps'], abs=1e-12)
        assert {k: v for k, v in run.items() if k != 'mean_speed_mps'} == {
            k: v for k, v in want.items() if k != 'mean_speed_mps'}
    assert any(run['gate']['replaced_steps'] for run in ros['runs'])
    verdicts = sum(m.topic == topics.GATE_VERDICT for m in read_messages(bag))
    assert verdicts == sum(run['steps'] for run in ros['runs'])


def test_domain_ids_are_locked_as_the_script_locks_them(tmp_path):
    env = dict(os.environ, PADAI_ROS_DOMAIN_FIRST='50', PADAI_ROS_DOMAIN_LAST='51',
               PADAI_ROS_DOMAIN_LOCK_DIR=str(tmp_path))
    script = [str(REPO_ROOT / 'scripts' / 'with_ros_domain.sh'), 'sh', '-c',
              'echo $ROS_DOMAIN_ID; exec sleep 30']
    holder = subprocess.Popen(script, env=env, stdout=subprocess.PIPE, text=True)
    try:
        held = int(holder.stdout.readline())
        lock = DomainLock.acquire(env)
        assert {lock.domain_id, held} == {50, 51}
        with pytest.raises(RuntimeError, match='all ROS domain ids 50..51 are held'):
            DomainLock.acquire(env)
        lock.close()
        again = DomainLock.acquire(env)  # free again
        assert again.domain_id == lock.domain_id
        again.close()
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.slow
def test_shipped_stack_matches_the_in_process_evaluation(tmp_path):
    """The real nodes in lockstep drive the episodes padai eval drives (two back to back, the
    Pad-AI planner), while the viz node writes an .rrd and the record node a bag."""
    from padai.tools.rerun_log import read_rrd
    from padai_ros import topics
    from padai_ros.bag_io import build_typestore, read_messages

    out, rrd, bag = tmp_path / 'stack.json', tmp_path / 'run.rrd', tmp_path / 'bag'
    args = ['--scenario', 't_intersection', '--planner', 'padai', '--seed', 1001,
            '--episodes', 2]
    proc = stack_up(*args, '--json', out, '--rerun', 'save', rrd, '--record', bag)
    _, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 0, stderr
    ros = load_results(out)
    ref = evaluate(EvalConfig('t_intersection', 'padai', ros['checkpoint'], episodes=2,
                              seed=1001))
    for run, want in zip(ros['runs'], ref['runs']):
        assert run['refused_steps'] == 0, f'a step got no trajectory in time: {run}'
        assert run['mean_speed_mps'] == pytest.approx(want['mean_speed_mps'], abs=1e-12)
        assert {k: v for k, v in run.items() if k != 'mean_speed_mps'} == {
            k: v for k, v in want.items() if k != 'mean_speed_mps'}
    assert ros['plan_time_ms']['calls'] == ref['plan_time_ms']['calls']
    entities = read_rrd(rrd)
    assert {'/world/ego', '/world/agents/hidden', '/world/plan/chosen'} <= set(entities)
    counts, seeds = {}, []
    typestore = build_typestore()
    for m in read_messages(bag):  # in the bag's time order
        counts[m.topic] = counts.get(m.topic, 0) + 1
        if m.topic == topics.EPISODE_STATUS:
            seeds.append(typestore.deserialize_cdr(m.data, m.msgtype).seed)
    steps = sum(run['steps'] + 1 for run in ros['runs'])
    assert counts[topics.EPISODE_STATUS] == steps
    assert counts[topics.DECISION] == steps - 2  # none for the terminal steps
    # The episodes one after the other in the bag, not mixed by sim time restarting at 0.
    first = ros['runs'][0]['steps'] + 1
    assert seeds == [1001] * first + [1002] * (steps - first)


@pytest.mark.slow
@pytest.mark.parametrize('scenario, seed', [('overtake', 1002), ('crossroad', 1003)])
def test_the_all_scenario_policy_over_ros_matches_the_in_process_run(tmp_path, scenario, seed):
    """The distilled all-scenario policy (models/all_scenarios/) in the lockstep stack drives
    the episode padai eval drives with it, in two of its scenarios."""
    out = tmp_path / 'stack.json'
    checkpoint = str(REPO_ROOT / 'models' / 'all_scenarios' / 'policy.pt')
    proc = stack_up('--scenario', scenario, '--planner', 'padai', '--checkpoint', checkpoint,
                    '--seed', seed, '--json', out)
    _, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 0, stderr
    ros = load_results(out)
    ref = evaluate(EvalConfig(scenario, 'padai', checkpoint, episodes=1, seed=seed))
    (run,), (want,) = ros['runs'], ref['runs']
    assert run['refused_steps'] == 0 and run['outcome'] == 'success', run
    assert run['mean_speed_mps'] == pytest.approx(want['mean_speed_mps'], abs=1e-12)
    assert {k: v for k, v in run.items() if k != 'mean_speed_mps'} == {
        k: v for k, v in want.items() if k != 'mean_speed_mps'}


def test_the_orchestrator_waits_for_every_project_node_to_report_ready():
    """A node of the project's packages in the graph, with its service up, is not ready until
    it has reported so on /padai/node_ready (once made: its model loaded); a late report is
    still seen (latched)."""
    from types import SimpleNamespace

    import rclpy

    from padai_msgs.srv import ResetEpisode
    from padai_ros import topics
    from padai_ros.node import report_ready
    from padai_ros.stack import EpisodeRunner, StackError
    from padai_ros.stack_file import Settings

    domain = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    sim = rclpy.create_node('sim', context=context)
    sim.create_service(ResetEpisode, topics.RESET_EPISODE, lambda request, response: response)
    settings = Settings(ready_timeout_s=5.0, settle_s=0.1)
    try:
        with EpisodeRunner(domain, settings, SimpleNamespace(check=lambda: None),
                           lambda: None) as runner:
            runner.wait_ready(['sim'])  # in the graph, its service up: enough for other nodes
            with pytest.raises(StackError, match='node sim has not reported ready on '
                                                 '/padai/node_ready'):
                runner.wait_ready(['sim'], ('sim',))
            report_ready(sim)
            runner.wait_ready(['sim'], ('sim',))
            assert set(runner.ready) == {'sim'}
    finally:
        sim.destroy_node()
        rclpy.shutdown(context=context)


def test_a_killed_stack_leaves_a_bag_of_its_episodes_in_order(tmp_path):
    """SIGKILL of the orchestrator and of every node at once (the recorder cannot close its
    bag) during the second episode: the bag opens with rosbags' AnyReader, holds every status
    of the first episode and the sealed part of the next, in that order (before bag time was
    wall time, sim time restarting at 0 put the second episode's messages before the first's,
    and the unindexed file, read by scanning, was refused)."""
    from rosbags.highlevel import AnyReader

    from padai_ros import topics
    from padai_ros.bag_io import build_typestore

    bag = tmp_path / 'bag'
    proc = stack_up('--scenario', 't_intersection', '--planner', 'constant_speed', '--seed', 7,
                    '--episodes', 3, '--record', bag)
    first_steps, lines = None, []
    deadline = time.monotonic() + 180
    while first_steps is None:
        assert time.monotonic() < deadline, ''.join(lines)
        line = proc.stderr.readline()
        assert line or proc.poll() is None, ''.join(lines)
        lines.append(line)
        if found := re.search(r'episode 1/3: .* \((\d+) steps\)', line):
            first_steps = int(found.group(1))
    time.sleep(1.0)  # the second episode runs; the recorder seals every 0.5 s
    everyone = [psutil.Process(proc.pid), *descendants(proc.pid)]
    assert proc.poll() is None, 'the run ended before the kill'
    for p in everyone:
        p.kill()
    proc.communicate(timeout=10)

    typestore = build_typestore()
    with AnyReader([bag], default_typestore=typestore) as reader:
        statuses = [(t, reader.deserialize(data, c.msgtype)) for c, t, data in reader.messages(
            [c for c in reader.connections if c.topic == topics.EPISODE_STATUS])]
    times = [t for t, _ in statuses]
    assert times == sorted(times)
    seeds = [s.seed for _, s in statuses]
    assert seeds[:first_steps + 1] == [7] * (first_steps + 1)
    assert [s.step for _, s in statuses[:first_steps + 1]] == list(range(first_steps + 1))
    later = statuses[first_steps + 1:]  # the second episode, maybe the start of the third
    assert later and later[0][1].seed == 8 and seeds == sorted(seeds), seeds
    for seed in set(seeds):
        assert [s.step for _, s in statuses if s.seed == seed] == list(
            range(seeds.count(seed))), seed
    print(f'the killed bag holds {first_steps + 1} + {len(later)} statuses')


def test_the_fault_runs_stack_file_restarts_the_planner(tmp_path):
    """`padai.tools.faults` runs the shipped stack with only the planner's restart policy
    changed, and the file is a valid stack file."""
    from padai.tools.faults import _stack_file

    shipped, faulty = load_stack(DEFAULT_STACK), load_stack(_stack_file(tmp_path))
    changed = [(a.name, a.restart, b.restart) for a, b in zip(shipped.nodes, faulty.nodes)
               if a != b]
    assert changed == [('planner', 'never', 'on-failure')]
    assert shipped.settings == faulty.settings
