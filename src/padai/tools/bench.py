"""`make bench`: simulator throughput, visibility latency, planning time and evaluation
throughput, pinned to one core.

    padai bench [--episodes N] [--env-steps D] [--eval-episodes M] [--ros-ticks T]
        [--padai-checkpoint PATH] [--train-steps S] [--no-faults]

Steps per second count `Simulator.step` only (ego update, traffic, collision and road checks,
visibility and observation for every step); the constant-speed planner that feeds it is timed
apart. The crossroad is also run with four crossing agents (its `both` mode doubled). Then the
learning environment's decisions per second with random actions (D per scenario). Then every
registered planner that needs no checkpoint is evaluated (`padai.evaluation.evaluate`, one
worker, M episodes per mode) in every shipped scenario: wall time per plan call (p50, p99) and
episodes per minute, which on one core is the throughput of one `padai eval` worker. Last, the
Pad-AI planner's time per decision (observation, policy, primitive, safety check) and per plan
call, with `--padai-checkpoint`, else the shipped policies (untrained where none is shipped).
Then the safety gate's time per tick (`padai.decision.gate`, in front of the constant-speed and
EMP planners, the inner planner's time left out) in every scenario and the four-agent crossroad.
And the ROS stack in real time: sim tick -> trajectory latency over `--ros-ticks` ticks, and
three fault runs of it (`padai.tools.faults`: the planner killed, the orchestrator stopped,
everything killed; `--no-faults` skips them). Last,
`padai train`'s environment steps per second on every core (`--train-steps` per run), with
the local engine and, where the optional extra is installed, with RLlib (1 and 2 env runners).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import numpy as np

from padai.evaluation.evaluate import EvalConfig, evaluate
from padai.planners import ConstantSpeedPlanner, make_planner, PLANNERS
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario, Scenario


def on_cores(cores: set[int] | None):
    """A `subprocess` preexec_fn that pins the child to `cores` (None: no pinning)."""
    if not cores:
        return None
    return lambda: os.sched_setaffinity(0, cores)


def crossroad_four_agents() -> Scenario:
    """The crossroad with a `four` mode: the `both` pair and a second pair 3-5 s later.

    Benchmark v1's file, whose agents are on the road from the start (v2's appear at their
    triggers): the heavier case, and the one the simulator's speed target was set on."""
    sc = load_scenario('v1/crossroad')
    both = sc.modes['both']
    later = tuple(dataclasses.replace(
        a, name=f'{a.name}_2', arrival=dataclasses.replace(a.arrival, offset_s=(3.0, 5.0)))
        for a in both.agents)
    four = dataclasses.replace(both, name='four', agents=both.agents + later)
    return dataclasses.replace(sc, modes={**sc.modes, 'four': four})


def bench_scenario(scenario: Scenario, modes: tuple[str, ...], episodes: int) -> dict:
    sim = Simulator(scenario)
    planner = ConstantSpeedPlanner()
    step_s, plan_s, vis_s, agents = [], 0.0, [], []
    for mode in modes:
        for seed in range(episodes):
            planner.reset(scenario)
            obs = sim.reset(mode, seed)
            while True:
                t0 = time.perf_counter()
                traj = planner.plan(obs)
                t1 = time.perf_counter()
                res = sim.step(traj)
                step_s.append(time.perf_counter() - t1)
                plan_s += t1 - t0
                agents.append(len(sim.traffic.active()))
                # Time the visibility polygon alone on the same scene, as the sim builds it.
                foot = sim.traffic.footprints()
                t2 = time.perf_counter()
                sim.perception.region(sim.sensor_xy(), foot)
                vis_s.append(time.perf_counter() - t2)
                obs = res.observation
                if res.outcome is not Outcome.RUNNING:
                    break
    step = np.array(step_s)
    vis = np.array(vis_s) * 1e3
    return {'steps': len(step), 'steps_per_s': len(step) / step.sum(),
            'step_p50_ms': float(np.percentile(step, 50) * 1e3),
            'step_p99_ms': float(np.percentile(step, 99) * 1e3),
            'plan_ms': plan_s / len(step) * 1e3, 'mean_agents': float(np.mean(agents)),
            'vis_p50_ms': float(np.percentile(vis, 50)),
            'vis_p99_ms': float(np.percentile(vis, 99))}


def bench_planners(episodes_per_mode: int) -> None:
    """Print plan-call p50/p99 and evaluation episodes per minute per planner and scenario."""
    head = (f'{"planner":<16} {"scenario":<15} {"episodes":>8} {"plan p50":>9} {"plan p99":>9} '
            f'{"episodes/min":>12}')
    print(f'\nplanners: {episodes_per_mode} episode(s) per mode, one worker')
    print(head)
    print('-' * len(head))
    for name in PLANNERS:
        try:
            make_planner(name)
        except ValueError as err:  # needs a checkpoint
            print(f'{name:<16} skipped: {err}')
            continue
        for scenario in ('overtake', 't_intersection', 'crossroad'):
            n = episodes_per_mode * len(load_scenario(scenario).modes)
            r = evaluate(EvalConfig(scenario, name, episodes=n))
            t = r['plan_time_ms']
            print(f'{name:<16} {scenario:<15} {n:>8} {t["p50"]:>7.3f}ms {t["p99"]:>7.3f}ms '
                  f'{r["episodes_per_min_per_worker"]:>12.0f}')


def bench_gate(episodes_per_mode: int) -> None:
    """Print the safety gate's wall time per tick (p50, p99, max) behind the constant-speed and
    EMP planners, per scenario and in the four-agent crossroad."""
    from padai.evaluation.evaluate import build_planner, episode_jobs, run_one

    head = (f'{"planner":<16} {"scenario":<24} {"ticks":>6} {"agents":>6} {"gate p50":>9} '
            f'{"gate p99":>9} {"max":>8} {"replaced":>8}')
    print(f'\nsafety gate: {episodes_per_mode} episode(s) per mode, per tick (the gate only)')
    print(head)
    print('-' * len(head))
    cases = [(n, load_scenario(n), None) for n in ('overtake', 't_intersection', 'crossroad')]
    cases.append(('crossroad, four agents', crossroad_four_agents(), ('four',)))
    for name in ('constant_speed', 'emp'):
        for label, sc, modes in cases:
            sim, gated = Simulator(sc), build_planner(name, gate=True)
            times, agents, replaced = [], [], 0
            modes = modes or sc.mode_names
            for job in episode_jobs(modes, episodes_per_mode * len(modes), 0):
                run_one(sim, gated, *job)
                times += gated.gate_s
                agents += [len(st.agent_ids) for st in sim.record.steps[:-1]]
                replaced += sum(not v.passed for v in gated.verdicts)
            ms = np.asarray(times) * 1e3
            print(f'{name:<16} {label:<24} {len(ms):>6} {np.mean(agents):>6.1f} '
                  f'{np.percentile(ms, 50):>7.3f}ms {np.percentile(ms, 99):>7.3f}ms '
                  f'{ms.max():>6.2f}ms {replaced / len(ms):>8.1%}')
    print('target: gate p99 < 2 ms on one core with four agents')


def bench_padai(episodes_per_mode: int, checkpoint: str | None) -> None:
    """Print the Pad-AI planner's decision time (observation, policy, primitive and safety
    check; onnx backend) and its policy call alone, p50/p99, per scenario; with no checkpoint
    given, the scenario's shipped policy, or else a freshly initialised (untrained) one,
    exported to ONNX first."""
    import tempfile
    from pathlib import Path

    from padai.decision.policy_io import EnvConfig
    from padai.evaluation.evaluate import episode_jobs, run_one
    from padai.model.checkpoint import initial_checkpoint
    from padai.model.export import export_onnx
    from padai.planners.padai_planner import PadaiPlanner
    from padai.shipped import shipped_policy

    label = checkpoint or 'shipped policy where there is one, else untrained'
    print(f'\npadai planner: {label}, onnx backend, {episodes_per_mode} episode(s) per mode')
    head = (f'{"scenario":<15} {"decisions":>9} {"decide p50":>10} {"decide p99":>10} '
            f'{"policy p50":>10} {"policy p99":>10} {"plan p50":>9} {"plan p99":>9} '
            f'{"session":>8}')
    print(head)
    print('-' * len(head))
    with tempfile.TemporaryDirectory(prefix='padai-bench-') as tmp:
        for name in ('overtake', 't_intersection', 'crossroad'):
            path = checkpoint or shipped_policy(name)
            if path is None:
                path = initial_checkpoint(Path(tmp) / f'{name}.pt', EnvConfig(scenario=name))
                export_onnx(path, path.with_suffix('.onnx'))
                print(f'{name:<15} (untrained policy)')
            planner = PadaiPlanner(str(path))
            sc = load_scenario(name)
            sim, decide, policy, plan = Simulator(sc), [], [], []
            for job in episode_jobs(sc.mode_names, episodes_per_mode * len(sc.modes), 0):
                plan += run_one(sim, planner, *job)[1]
                decide += [d.compute_s for d in planner.decisions]
                policy += [d.policy_s for d in planner.decisions]
            ms = [np.percentile(np.array(x) * 1e3, [50, 99]) for x in (decide, policy, plan)]
            print(f'{name:<15} {len(decide):>9} {ms[0][0]:>8.3f}ms {ms[0][1]:>8.3f}ms '
                  f'{ms[1][0]:>8.3f}ms {ms[1][1]:>8.3f}ms {ms[2][0]:>7.3f}ms {ms[2][1]:>7.3f}ms '
                  f'{planner.policy.startup_s * 1e3:>6.1f}ms')
    print('target: decision p99 <= 2 ms on one core (issue 13)')


def random_decisions(env, rng: np.random.Generator, steps: int) -> None:
    """`steps` decisions of a `PadaiEnv` with uniform random actions (a `check_env`-style
    loop), resetting after each episode."""
    env.reset(seed=int(rng.integers(1 << 31)))
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, 2))
        if terminated or truncated:
            env.reset()


def bench_env(steps: int) -> None:
    """Print the learning environment's decisions per second with random actions, one env on
    one core, per scenario (each decision: a primitive run for 1 s under the safety mechanism,
    ten simulator steps)."""
    from padai.decision.policy_io import EnvConfig
    from padai.learning.env import PadaiEnv

    print(f'\nlearning environment, random actions, one env, {steps} decisions per scenario')
    for name in ('overtake', 't_intersection', 'crossroad'):
        env, rng = PadaiEnv(EnvConfig(scenario=name)), np.random.default_rng(0)
        random_decisions(env, rng, 10)  # warm-up
        t0 = time.perf_counter()
        random_decisions(env, rng, steps)
        print(f'{name:<15} {steps / (time.perf_counter() - t0):>7.1f} env steps/s')
    print('issue 13 baseline: 35-54 env steps/s (target of padai train: 5x its 35-70)')


def bench_ros_realtime(ticks: int, cores: set[int] | None) -> None:
    """The ROS stack in real time (`padai stack up --realtime`, Pad-AI on the crossroad, the
    nodes as processes on every core): wall time from the sim's step to the trajectory
    stamped with it, p50/p99 over about `ticks` ticks (15 s episodes at 10 Hz); then one
    lockstep episode; with each, the start-up (start to every node ready, graph connected)."""
    import json
    import subprocess
    import sys
    import tempfile

    episodes = max(1, round(ticks / 150))
    with tempfile.TemporaryDirectory() as tmp:
        out = f'{tmp}/rt.json'
        cmd = [sys.executable, '-m', 'padai.tools.cli', 'stack', 'up', '--scenario', 'crossroad',
               '--planner', 'padai', '--realtime', '--episodes', str(episodes), '--seed',
               '1000', '--json', out]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=60 + 30 * episodes,
                              preexec_fn=on_cores(cores))
        if done.returncode != 0:
            print(f'ROS real-time bench failed ({done.returncode}):\n{done.stderr[-2000:]}')
            return
        res = json.loads(open(out).read())
        lat = res['tick_latency_ms']
        print(f'ROS stack, real time (crossroad, padai, {episodes} episodes, all cores): sim '
              f'tick -> trajectory p50 {lat["p50_ms"]:.1f} ms, p95 {lat["p95_ms"]:.1f} ms, p99 '
              f'{lat["p99_ms"]:.1f} ms, max {lat["max_ms"]:.1f} ms over {lat["answered"]} '
              f'ticks ({lat["unanswered"]} unanswered); success '
              f'{100 * res["success_rate"]:.0f} %; {_startup(done.stderr)}')
        print('targets (issue 16): real-time p99 <= 10 ms; every node ready and the graph '
              'connected <= 3 s after start')
        # Lockstep: the same stack, one episode; the tick latency is the whole step's chain.
        cmd = [*cmd[:cmd.index('--realtime')], *cmd[cmd.index('--realtime') + 1:]]
        cmd[cmd.index('--episodes') + 1] = '1'
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                              preexec_fn=on_cores(cores))
        if done.returncode != 0:
            print(f'ROS lockstep bench failed ({done.returncode}):\n{done.stderr[-2000:]}')
            return
        lat = json.loads(open(out).read())['tick_latency_ms']
    print(f'ROS stack, lockstep (crossroad, padai, 1 episode, all cores): tick -> trajectory '
          f'p50 {lat["p50_ms"]:.1f} ms, p99 {lat["p99_ms"]:.1f} ms over {lat["answered"]} '
          f'ticks; {_startup(done.stderr)}')
    print('target (issue 16): lockstep p50 <= 10 ms')


def _startup(stderr: str) -> str:
    """`padai stack up`'s start-up line, shortened."""
    import re

    found = re.search(r'graph connected after ([0-9.]+) s \(nodes ready after ([^)]*)\)',
                      stderr)
    return (f'graph connected {found.group(1)} s after start (ready: {found.group(2)})'
            if found else 'no start-up line')


def train_engines() -> list[tuple[str, list[str]]]:
    """The `padai train` set-ups bench_train compares: the local engine with 2 and 1 torch
    threads, then, where the optional extra is installed, RLlib with 1 and 2 env runners."""
    runs = [('local, --threads 2', ['--threads', '2']), ('local, --threads 1', ['--threads', '1'])]
    try:
        import ray.rllib  # noqa: F401
    except ImportError:
        return runs
    return runs + [(f'rllib, {n} env runner{"s" * (n > 1)}',
                    ['--engine', 'rllib', '--num-env-runners', str(n)]) for n in (1, 2)]


def train_sps(steps: int, extra: list[str], cores: set[int] | None) -> tuple[float, float]:
    """(env steps/s, wall time [s]) of one crossroad `padai train` run of `steps` steps, with
    the shipped configuration and `extra` options. The rate is the trainer's own `charts/SPS`
    (from the first rollout to the last update); the wall time has start-up and the final
    evaluation in it. RuntimeError with the run's stderr if it fails."""
    import csv
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix='padai-bench-train-') as tmp:
        cmd = [sys.executable, '-m', 'padai.tools.cli', 'train', '--scenario', 'crossroad',
               '--total-steps', str(steps), '--out', f'{tmp}/run', '--eval-every', '0',
               '--eval-episodes', '1', '--no-tensorboard', *extra]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120 + steps,
                              preexec_fn=on_cores(cores))
        wall_s = time.perf_counter() - t0
        if done.returncode != 0:
            raise RuntimeError(f'{" ".join(extra)}: padai train failed ({done.returncode}):\n'
                               f'{done.stderr[-2000:]}')
        with open(f'{tmp}/run/scalars.csv') as stream:
            sps = [float(row['value']) for row in csv.DictReader(stream)
                   if row['tag'] == 'charts/SPS'][-1]  # long format: step, tag, value
    return sps, wall_s


def bench_train(steps: int, cores: set[int] | None) -> None:
    """`padai train` throughput: environment steps per second of a crossroad run with the
    shipped configuration (8 environments, batch 1024, evaluation off), on every core, for
    each of `train_engines`, back to back."""
    print(f'\npadai train, crossroad, shipped configuration, {steps} steps, all cores')
    for label, extra in train_engines():
        try:
            sps, wall_s = train_sps(steps, extra, cores)
        except RuntimeError as err:
            print(err)
            return
        print(f'{label:<24} {sps:7.1f} env steps/s ({wall_s:.0f} s with start-up and the '
              'final evaluation)')
    print('issue 13: 35-70 steps/s before it (47.7 with 1 thread, 63.3 with 2, measured back '
          'to back on 2026-12-18); target 5x')


def bench_simulator(episodes: int) -> None:
    """Simulator steps per second and visibility latency in every shipped scenario and the
    four-agent crossroad, `episodes` per mode."""
    rows = []
    for name in ('overtake', 't_intersection', 'crossroad'):
        sc = load_scenario(name)
        rows.append((f'{name} (all modes)', bench_scenario(sc, sc.mode_names, episodes)))
    four = bench_scenario(crossroad_four_agents(), ('four',), episodes)
    rows.append(('crossroad, four agents', four))
    head = (f'{"scenario":<26} {"steps":>6} {"agents":>6} {"steps/s":>8} {"step p50":>9} '
            f'{"step p99":>9} {"vis p50":>8} {"vis p99":>8} {"plan":>7}')
    print(head)
    print('-' * len(head))
    for label, r in rows:
        print(f'{label:<26} {r["steps"]:>6} {r["mean_agents"]:>6.1f} {r["steps_per_s"]:>8.0f} '
              f'{r["step_p50_ms"]:>7.3f}ms {r["step_p99_ms"]:>7.3f}ms {r["vis_p50_ms"]:>6.3f}ms '
              f'{r["vis_p99_ms"]:>6.3f}ms {r["plan_ms"]:>5.2f}ms')
    print('targets: >= 2000 steps/s in the crossroad with four agents; visibility p50 < 0.5 ms')


def run(args: argparse.Namespace) -> int:
    """`padai bench`: every part above, in order (the options are `padai bench`'s)."""
    cores = None
    if hasattr(os, 'sched_setaffinity'):
        cores = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {sorted(cores)[0]})
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'python {platform.python_version()}, numpy {np.__version__}; pinned to one core')
    parts = set(args.only or ('sim', 'env', 'planners', 'padai', 'gate', 'ros', 'faults',
                              'train'))
    if 'sim' in parts:
        bench_simulator(args.episodes)
    if 'env' in parts:
        bench_env(args.env_steps)
    if 'planners' in parts:
        bench_planners(args.eval_episodes)
    if 'padai' in parts:
        bench_padai(args.eval_episodes, args.padai_checkpoint)
    if 'gate' in parts:
        bench_gate(args.eval_episodes)
    if 'ros' in parts and args.ros_ticks > 0:
        bench_ros_realtime(args.ros_ticks, cores)
    if 'faults' in parts and args.faults:
        from padai.tools.faults import bench_faults

        bench_faults(cores=cores)
    if 'train' in parts and args.train_steps > 0:
        bench_train(args.train_steps, cores)
    return 0
