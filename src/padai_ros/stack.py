"""`padai stack up`: start the stack's nodes from a stack description, run episodes, stop.

The stack description (its format, parser and variables) is `padai_ros.stack_file`; the
shipped one is `padai_bringup/config/stack.yaml`.

The stack is ready when every enabled node is in the graph, each of the project's nodes
(`REPORTING_PACKAGES`) has reported ready on `topics.NODE_READY` (made, its model loaded), the
reset service is available, and each of `connected_topics` has a publisher and a subscriber
(for the topics the orchestrator itself subscribes to, its own subscription must be matched to
a publisher).
With a recorder (a node running `RECORD_MODULE`), it is also ready only once the recorder has
matched every publisher of its topics that the orchestrator sees (`topics.RECORD_STATUS`), and
after the last episode the orchestrator waits (up to `tail_wait_s`) until the recorder has stored
as many statuses, ego states and decisions as the orchestrator received: no step of a run is
missing from its bag because the recorder matched late or lagged behind.
Then each episode of `padai.evaluation.evaluate.episode_jobs` is run: ResetEpisode, then the
EpisodeStatus stream until a terminal outcome; its steps, duration and refused steps come
from the statuses, its mean speed from the EgoState speeds, its plan times from the
Decision.compute_time_s of the steps before the terminal one. The results are those of
`padai eval` (`padai.evaluation.evaluate.assemble_results`, schema version 1, one worker).

With `--gate` the gate node runs between the planner (the stack's, or an outside one) and the
sim, which then follows `topics.GATED_TRAJECTORY` only; the orchestrator waits for that topic
too, counts each episode's replaced steps from the `GateVerdict`s (the runs' `gate` entry, as
`padai eval --gate` writes it) and times the ticks to the gate's output.

Every node, and the orchestrator's own participant, talk over the loopback interface only
(`padai_ros.network`) unless `--network`.

With an outside planner (`--external-planner NAME`) the nodes with `disabled_if:
external_planner` (the shipped planner node) do not run; of `connected_topics` the planner
node's outputs (`PLANNER_OUTPUTS`) are not waited for, but a publisher on one of
`PLAN_TOPICS`, the sim's two inputs, is; its Decision messages are optional (no plan times
without them), and the results name NAME as their planner.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

from padai.config import ConfigError
from padai_ros import topics
from padai_ros.network import dds_environment, PROFILE_VARIABLES
from padai_ros.stack_file import (DEFAULT_STACK, enabled, load_stack, NodeSpec, process_spec,
                                  Settings, variables_of)
from padai_ros.supervise import DomainLock, Interrupted, NodeCrashed, SignalFlag, Supervisor

# What only the planner node publishes (not waited for when an outside node plans), and the
# sim's inputs, one of which an outside planner must publish.
PLANNER_OUTPUTS = (topics.TRAJECTORY, topics.PATH, topics.DECISION, topics.MARKERS)
PLAN_TOPICS = (topics.TRAJECTORY, topics.EXTERNAL_PATH)
# What the sim follows with the gate in front of the planner: waited for with --gate.
GATE_TOPICS = (topics.GATED_TRAJECTORY,)
RECORD_MODULE = 'padai_bringup.record_node'
# Nodes run from these packages' modules report ready (`padai_ros.node.spin_node`); a node of
# another origin in a stack file is waited for by its place in the graph and its topics only.
REPORTING_PACKAGES = ('padai_sim', 'padai_planner', 'padai_bringup')


def reports_ready(node: NodeSpec) -> bool:
    return node.command[0] == '-m' and node.command[1].split('.')[0] in REPORTING_PACKAGES


class StackError(RuntimeError):
    """The stack could not do its run: not ready in time, a reset refused, an episode stuck."""


def _check_rerun(rerun: list[str] | None) -> None:
    if rerun is None or rerun == ['spawn'] or (len(rerun) == 2 and rerun[0] == 'save'):
        return
    raise ValueError(f'--rerun: expected spawn or save PATH, got {" ".join(rerun)!r}')


def _stamp_s(header) -> float:
    """A header stamp as seconds of simulation time."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class EpisodeRunner:
    """The orchestrator's own ROS node: waits for a connected graph, runs episodes.

    Every wait is a loop of short spins that also checks the node processes (a crash raises
    NodeCrashed) and the signal flag (`check_signals`, which raises Interrupted).
    """

    def __init__(self, domain_id: int, settings: Settings, supervisor: Supervisor,
                 check_signals: Callable[[], None], external: bool = False,
                 recording: bool = False, gate: bool = False, profile: bool = False):
        self.domain_id, self.settings, self.external = domain_id, settings, external
        self.profile = profile
        self.recording, self.gate = recording, gate
        self.supervisor, self.check_signals = supervisor, check_signals
        self.connected_topics = [t for t in settings.connected_topics
                                 if not (external and t in PLANNER_OUTPUTS)]
        if gate:
            self.connected_topics += [t for t in GATE_TOPICS if t not in self.connected_topics]

    def __enter__(self) -> 'EpisodeRunner':
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from diagnostic_msgs.msg import DiagnosticStatus
        from std_msgs.msg import String

        from padai_msgs.msg import Decision, EgoState, EpisodeStatus, GateVerdict
        from padai_msgs.srv import ResetEpisode
        from padai_ros import qos
        from padai_ros.latency import TickBreakdown, TickLatency
        from padai_ros.node import freeze_start_up

        self._request, self._running = ResetEpisode.Request, EpisodeStatus.RUNNING
        self._outcomes = {EpisodeStatus.SUCCESS: 'success', EpisodeStatus.COLLISION: 'collision',
                          EpisodeStatus.TIMEOUT: 'timeout', EpisodeStatus.OFFROAD: 'offroad'}
        # Our handlers stay: a signal must stop the whole stack, not just rclpy.
        rclpy.init(args=[], domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('padai_stack')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.statuses, self.egos, self.decisions, self.verdicts = [], [], [], []
        self.received = {}  # topic -> messages received in the whole run
        # Compatible with the STEP publishers and an outside planner's volatile ones, with a
        # deep queue: no step is lost while the orchestrator is busy elsewhere.
        self.subscriptions = {
            topic: self.node.create_subscription(kind, topic, self._keeper(topic, store),
                                                 qos.PROBE)
            for topic, kind, store in ((topics.EPISODE_STATUS, EpisodeStatus, self.statuses),
                                       (topics.EGO_STATE, EgoState, self.egos),
                                       (topics.DECISION, Decision, self.decisions))}
        if self.gate:
            self.node.create_subscription(GateVerdict, topics.GATE_VERDICT,
                                          self._keeper(topics.GATE_VERDICT, self.verdicts),
                                          qos.PROBE)
        self.ready = {}  # node name -> when it reported ready (time.monotonic())
        self.node.create_subscription(
            String, topics.NODE_READY,
            lambda msg: self.ready.setdefault(msg.data, time.monotonic()), qos.OBSERVER)
        self.recorder = None  # the recorder's last DiagnosticStatus
        if self.recording:
            self.node.create_subscription(DiagnosticStatus, topics.RECORD_STATUS,
                                          self._recorder_said, qos.LATCHED)
        self.reset = self.node.create_client(ResetEpisode, topics.RESET_EPISODE)
        trajectory = topics.GATED_TRAJECTORY if self.gate else topics.TRAJECTORY
        self.latency = TickLatency(self.node, trajectory_topic=trajectory)
        self.breakdown = (TickBreakdown(self.node, trajectory_topic=trajectory) if self.profile
                          else None)
        freeze_start_up()  # as every node does: no full collection walks the imports' heap
        return self

    def _keeper(self, topic: str, store: list) -> Callable:
        self.received[topic] = 0

        def keep(msg):
            store.append(msg)
            self.received[topic] += 1
        return keep

    def _recorder_said(self, status) -> None:
        self.recorder = status

    def _recorder_missing(self) -> list[str]:
        """Topics whose publishers (as this node sees them) the recorder has not all matched."""
        from padai_ros.bag import recorder_status

        if self.recorder is None:
            return [f'no status from the recorder on {topics.RECORD_STATUS}']
        matched, _ = recorder_status(self.recorder)
        return [f'the recorder matched {count} of {seen} publishers on {topic}'
                for topic, count in sorted(matched.items())
                if (seen := self.node.count_publishers(topic)) > count]

    def wait_recorded(self) -> list[str]:
        """Wait up to `tail_wait_s` until the recorder has stored every status, ego state and
        decision this node received; what it still lacks, one phrase per topic."""
        from padai_ros.bag import recorder_status

        def lacking() -> list[str]:
            stored = recorder_status(self.recorder)[1] if self.recorder is not None else {}
            return [f'{topic}: {stored.get(topic, 0)} of {count} messages'
                    for topic, count in self.received.items()
                    if topic in stored and stored[topic] < count]

        if self.recording:
            self._spin_until(lambda: not lacking(), self.settings.tail_wait_s, None)
            return lacking()
        return []

    def __exit__(self, *exc) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        rclpy.try_shutdown()

    def _spin_until(self, done: Callable[[], bool], timeout_s: float,
                    what: Callable[[], str] | None) -> bool:
        """Spin until `done()`; False after `timeout_s`, or StackError(`what()`) if given."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.check_signals()
            self.supervisor.check()
            if done():
                return True
            if time.monotonic() > deadline:
                if what is None:
                    return False
                raise StackError(f'{what()} (after {timeout_s:g} s)')
            self.executor.spin_once(timeout_sec=0.05)

    def _missing(self, names: list[str], reporting: tuple[str, ...] = ()) -> list[str]:
        """What keeps the graph from being connected, one phrase each."""
        node = self.node
        graph = {name for name, ns in node.get_node_names_and_namespaces() if ns == '/'}
        out = [f'node {name} not in the graph' for name in names if name not in graph]
        out += [f'node {name} has not reported ready on {topics.NODE_READY}'
                for name in reporting if name in graph and name not in self.ready]
        if not self.reset.service_is_ready():
            out.append(f'service {topics.RESET_EPISODE} not available')
        if self.external and not any(node.count_publishers(t) for t in PLAN_TOPICS):
            out.append(f'no publisher on {" or ".join(PLAN_TOPICS)} (the outside planner)')
        for topic in self.connected_topics:
            own = self.subscriptions.get(topic)
            if own is not None and own.get_publisher_count() == 0:
                out.append(f'no publisher matched on {topic}')
            elif own is None and node.count_publishers(topic) == 0:
                out.append(f'no publisher on {topic}')
            elif own is None and node.count_subscribers(topic) == 0:
                out.append(f'no subscriber on {topic}')
        if self.recording:
            out += self._recorder_missing()
        return out

    def wait_ready(self, names: list[str], reporting: tuple[str, ...] = ()) -> None:
        """Block until the graph is connected (module docstring), each node of `reporting` has
        reported ready, and all has stayed so `settle_s`.

        StackError after `ready_timeout_s`.
        """
        since = [None]  # when the graph was last seen connected, after being seen not so

        def settled() -> bool:
            if self._missing(names, reporting):
                since[0] = None
                return False
            since[0] = since[0] or time.monotonic()
            return time.monotonic() - since[0] >= self.settings.settle_s

        self._spin_until(settled, self.settings.ready_timeout_s,
                         lambda: 'stack not connected: ' + '; '.join(self._missing(names,
                                                                                   reporting)))

    def run_episode(self, scenario: str, index: int, mode: str, seed: int,
                    trigger_timing: bool = False) -> tuple[dict, list[float]]:
        """One episode: its `runs` entry (as padai.evaluation.evaluate.run_one, with `untimed`
        for a scenario with `timing: trigger`) and its plan times [s]."""
        for store in (self.statuses, self.egos, self.decisions, self.verdicts):
            store.clear()
        label = f'episode {index} ({mode}, seed {seed})'
        future = self.reset.call_async(self._request(scenario=scenario, mode=mode, seed=seed))
        self._spin_until(future.done, self.settings.ready_timeout_s,
                         lambda: f'{label}: no answer from {topics.RESET_EPISODE}')
        answer = future.result()
        if not answer.success:
            raise StackError(f'{label}: reset refused: {answer.message}')

        def ours() -> list:
            return [s for s in self.statuses if s.seed == seed and s.mode == mode]

        def terminal():
            return next((s for s in ours() if s.outcome != self._running), None)

        self._spin_until(lambda: terminal() is not None, self.settings.episode_timeout_s,
                         lambda: f'{label}: no terminal status on {topics.EPISODE_STATUS} '
                         f'({len(ours())} statuses so far)')
        end = terminal()
        end_s = end.sim_time_s
        before_s = max((s.sim_time_s for s in ours() if s.sim_time_s < end_s), default=None)
        # The last steps' ego states, decisions and plans come on topics of their own, maybe
        # after the terminal status: wait for them (the latency probe holds the ticks whose
        # plan it has not seen yet; none are awaited in a run where no plan ever came).
        self._spin_until(lambda: any(_stamp_s(e.header) >= end_s - 1e-9 for e in self.egos) and (
            before_s is None or not self.decisions
            or any(_stamp_s(d.header) >= before_s - 1e-9 for d in self.decisions))
            and (before_s is None or not self.gate
                 or any(_stamp_s(v.header) >= before_s - 1e-9 for v in self.verdicts))
            and not (self.latency.ticks and self.latency.latencies_s),
            self.settings.tail_wait_s, None)
        speeds = {_stamp_s(e.header): e.speed_mps for e in self.egos
                  if _stamp_s(e.header) <= end_s + 1e-9}
        if not speeds:
            raise StackError(f'{label}: no EgoState on {topics.EGO_STATE}')
        if end.outcome not in self._outcomes:
            raise StackError(f'{label}: unknown outcome {end.outcome} on {topics.EPISODE_STATUS}')
        run = {'index': index, 'mode': mode, 'seed': seed, 'outcome': self._outcomes[end.outcome],
               'reason': end.reason, 'mean_speed_mps': sum(speeds.values()) / len(speeds),
               'steps': int(end.step), 'duration_s': end_s,
               'refused_steps': len({s.step for s in ours() if s.refused})}
        if trigger_timing:
            run['untimed'] = bool(end.untimed)
        if self.gate:
            from padai.evaluation.evaluate import gate_counts

            by_stamp = {_stamp_s(v.header): not v.passed for v in self.verdicts
                        if _stamp_s(v.header) < end_s - 1e-9}
            run['gate'] = gate_counts([by_stamp[t] for t in sorted(by_stamp)])
        plan_times = [d.compute_time_s for d in self.decisions
                      if _stamp_s(d.header) < end_s - 1e-9]
        return run, plan_times


def _say(line: str) -> None:
    print(f'padai stack: {line}', file=sys.stderr, flush=True)


def _results(scenario, args: argparse.Namespace, runs: list[dict], times: list[list[float]],
             wall_s: float) -> dict:
    """The results of the finished episodes `runs` (the first ones of the run, in order)."""
    from padai.evaluation.evaluate import assemble_results, EvalConfig

    config = EvalConfig(args.scenario, args.external_planner or args.planner, args.checkpoint,
                        len(runs), args.seed, gate=bool(args.gate))
    results = assemble_results(scenario, config, runs, times, 1, wall_s)
    results['stepping'] = 'lockstep' if args.lockstep else 'realtime'
    return results


def _write_partial(scenario, args: argparse.Namespace, runs: list[dict],
                   times: list[list[float]], wall_s: float, planned: int, why: str) -> None:
    """A run that stopped early keeps its finished episodes: their results, marked `partial`
    (how many were planned, why it stopped), in --json."""
    from padai.evaluation.evaluate import write_results

    if args.json is None or not runs:
        return
    results = _results(scenario, args, runs, times, wall_s)
    results['partial'] = {'planned_episodes': planned, 'stopped_because': why}
    _say(f'wrote the {len(runs)} finished of {planned} episodes (partial) to '
         f'{write_results(results, args.json)}')


def _check_ros_environment() -> None:
    """The built workspace must be importable (ConfigError saying what to source)."""
    try:
        import padai_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError as err:
        raise ConfigError(f'padai stack up needs the built ROS 2 workspace ({err}): run '
                          f'`make setup`, then `source scripts/env.sh` in this shell') from None


def _plan(args: argparse.Namespace):
    """Check the environment, arguments, stack file and scenario before anything starts
    (ConfigError).

    Returns the stack, the scenario, the episode jobs, the variables and the enabled nodes.
    """
    from padai.evaluation.evaluate import episode_jobs
    from padai.world.scenario import load_scenario

    _check_ros_environment()

    _check_rerun(args.rerun)
    if args.episodes < 1:
        raise ValueError(f'--episodes: expected at least 1, got {args.episodes}')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise ValueError(f'--domain-id: expected 0..232, got {args.domain_id}')
    if args.external_planner is not None and args.checkpoint is not None:
        raise ValueError('--checkpoint: not with --external-planner (no planner node runs)')
    if args.external_planner == '':
        raise ValueError("--external-planner: expected a name, got ''")
    stack = load_stack(args.stack or DEFAULT_STACK)
    scenario = load_scenario(args.scenario)
    if args.mode is not None and args.mode not in scenario.modes:
        raise ConfigError(f'{args.scenario}: unknown mode {args.mode!r} (modes: '
                          f'{", ".join(scenario.mode_names)})')
    from padai.planners import checkpoint_or_shipped, make_planner

    if args.external_planner is None and args.checkpoint is not None:
        # The planner node would load it only once started: a bad file fails here instead,
        # through the planner's own loading, before any node runs.
        make_planner(args.planner, args.checkpoint)
    # Say which policy runs.
    if args.external_planner is None and args.checkpoint is None:
        try:
            shipped = checkpoint_or_shipped(args.planner, None, scenario.name)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        args.checkpoint = None if shipped is None else str(Path(shipped).resolve())
    modes = scenario.mode_names if args.mode is None else (args.mode,)
    jobs = episode_jobs(modes, args.episodes, args.seed)
    variables = variables_of(args)
    return stack, scenario, jobs, variables, [n for n in stack.nodes if enabled(n, variables)]


def _outside_domain_id() -> int:
    """The domain an outside planner started from this shell is in: $ROS_DOMAIN_ID, or 0."""
    text = os.environ.get('ROS_DOMAIN_ID', '').strip() or '0'
    if not text.isdigit() or not 0 <= int(text) <= 232:
        raise ValueError(f'ROS_DOMAIN_ID: expected 0..232, got {text!r}')
    return int(text)


def up(args: argparse.Namespace) -> int:
    """`padai stack up`: the whole run; the exit status (0, 1 on failure, 128 + signal)."""
    from padai.evaluation.evaluate import format_summary, write_results

    stack, scenario, jobs, variables, nodes = _plan(args)
    lock = (DomainLock(args.domain_id, None) if args.domain_id is not None
            else DomainLock(_outside_domain_id(), None) if args.external_planner is not None
            else DomainLock.acquire())
    run_dir = Path(tempfile.mkdtemp(prefix='padai-stack-'))
    env = dict(os.environ, ROS_DOMAIN_ID=str(lock.domain_id), PYTHONUNBUFFERED='1',
               RCUTILS_COLORIZED_OUTPUT='0')
    env = dds_environment(env, args.network)
    env.setdefault('ROS_LOG_DIR', str(run_dir / 'ros_log'))
    for name in ('ROS_AUTOMATIC_DISCOVERY_RANGE', *PROFILE_VARIABLES):  # for our own node
        if name in env:
            os.environ[name] = env[name]
    supervisor = Supervisor(run_dir, env, () if lock.fd is None else (lock.fd,), _say)
    signals = SignalFlag()
    status, t0, started = 1, time.perf_counter(), time.monotonic()
    runs, times, stopped = [], [], ''  # the finished episodes, and why the run stopped early
    _say(f'ROS_DOMAIN_ID={lock.domain_id}, {len(nodes)} nodes '
         f'({", ".join(n.name for n in nodes)}), logs in {run_dir}')
    try:
        for node in nodes:
            spec = process_spec(node, variables, run_dir)
            try:
                supervisor.start(spec)
            except OSError as err:
                raise StackError(f"node '{node.name}': cannot run {spec.argv[0]}: "
                                 f'{err.strerror}') from None
        recording = any(n.command == ('-m', RECORD_MODULE) for n in nodes)
        with EpisodeRunner(lock.domain_id, stack.settings, supervisor, signals.check,
                           args.external_planner is not None, recording,
                           bool(args.gate), bool(args.profile_ticks)) as runner:
            if args.external_planner is not None:
                _say(f'waiting for the outside planner {args.external_planner!r}: a publisher '
                     f'on {" or ".join(PLAN_TOPICS)} in ROS_DOMAIN_ID={lock.domain_id}')
            runner.wait_ready([n.name for n in nodes],
                              tuple(n.name for n in nodes if reports_ready(n)))
            ready = sorted(runner.ready.items(), key=lambda item: item[1])
            _say(f'graph connected after {time.perf_counter() - t0:.1f} s (nodes ready after '
                 + ', '.join(f'{name} {at - started:.1f} s' for name, at in ready) + ')')
            for k, (index, mode, seed) in enumerate(jobs):
                run, plan_times = runner.run_episode(args.scenario, index, mode, seed,
                                                    scenario.timing == 'trigger')
                runs.append(run)
                times.append(plan_times)
                _say(f'episode {k + 1}/{len(jobs)}: {mode} seed {seed}: {run["outcome"]} '
                     f'after {run["duration_s"]:.1f} s ({run["steps"]} steps)')
            latency = runner.latency.stats()
            breakdown = None if runner.breakdown is None else runner.breakdown.stats()
            for lack in runner.wait_recorded():
                _say(f'warning: the bag may miss messages: the recorder stored {lack}')
        results = _results(scenario, args, runs, times, time.perf_counter() - t0)
        results['tick_latency_ms'] = latency
        if breakdown is not None:
            results['tick_breakdown_ms'] = breakdown
        print(format_summary(results))
        if 'p50_ms' in latency:
            print(f'tick -> trajectory latency ({results["stepping"]}): p50 '
                  f'{latency["p50_ms"]:.1f} ms, p99 {latency["p99_ms"]:.1f} ms over '
                  f'{latency["answered"]} ticks ({latency["unanswered"]} unanswered)')
        if breakdown is not None:
            print('after the ego state of a step (p50 / p95 / p99 ms): ' + '; '.join(
                f'{topic} {b["p50_ms"]:.1f} / {b["p95_ms"]:.1f} / {b["p99_ms"]:.1f}'
                for topic, b in breakdown.items()))
        if args.json is not None:
            print(f'wrote {write_results(results, args.json)}')
        status = 0
    except NodeCrashed as crash:
        stopped = crash.report()
        _say(stopped)
    except (StackError, OSError) as err:
        stopped = f'error: {err}'
        _say(stopped)
    except Interrupted as stop:
        stopped = f'{stop}: stopping'
        _say(stopped)
        status = 128 + stop.signum
    finally:
        took = supervisor.shutdown()
        _say(f'stopped {len(supervisor.children)} nodes in {took:.2f} s')
        if status != 0:
            _write_partial(scenario, args, runs, times, time.perf_counter() - t0, len(jobs),
                           stopped.splitlines()[0] if stopped else 'stopped')
        signals.restore()
        lock.close()
        if status == 0:
            shutil.rmtree(run_dir, ignore_errors=True)
        else:
            _say(f'logs kept in {run_dir}')
    return status
