"""Fault runs of the real-time ROS stack, with figures (`padai bench`, `python -m
padai.tools.faults`).

    python -m padai.tools.faults [--scenario t_intersection] [--planner constant_speed]

Each run is `padai stack up --realtime --record` of the shipped stack (three episodes from seed
1000) with one fault injected once the first episode has ended and the second has run a second:

- `none`: no fault, five episodes: how many steps braked at each episode's start (steps 1-10;
  a node that missed an episode's first message used to stall the whole episode).
- `planner killed`: SIGKILL of the planner node, which the stack file restarts (`restart:
  on-failure`). Measured from the bag: steps from the kill to the first braked step (the sim
  refuses the last plan once it is older than `stale_after_s`), braked steps, wall time until
  the restarted planner's plans are followed again, the lowest ego speed in between, and
  whether the run still finished its episodes.
- `orchestrator stopped`: SIGTERM of `padai stack up`: the results JSON holds the finished
  episode, marked partial; the bag is closed and holds every status received.
- `everything killed`: SIGKILL of the orchestrator and every node at once: no JSON can be
  written, the unclosed bag opens (rosbags' AnyReader) up to its last seal.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
import yaml

FAULTS = ('none', 'planner killed', 'orchestrator stopped', 'everything killed')


def _stack_file(folder: Path) -> Path:
    """The shipped stack, its planner restarted when it dies."""
    from padai_ros.stack_file import DEFAULT_STACK

    doc = yaml.safe_load(Path(DEFAULT_STACK).read_text())
    for node in doc['nodes']:
        if node['name'] == 'planner':
            node['restart'], node['max_restarts'] = 'on-failure', 1
    path = folder / 'stack.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _messages(bag: Path, topic: str) -> list[tuple[int, object]]:
    """(bag time [ns, wall clock], message) of every message of `topic` in the bag, in order."""
    from rosbags.highlevel import AnyReader

    from padai_ros.bag_io import build_typestore

    with AnyReader([bag], default_typestore=build_typestore()) as reader:
        wanted = [c for c in reader.connections if c.topic == topic]
        return [(t, reader.deserialize(data, c.msgtype))
                for c, t, data in reader.messages(wanted)]


def run_fault(fault: str, scenario: str, planner: str, folder: Path,
              cores: set[int] | None = None) -> dict:
    """One run with `fault` injected (the stack's processes on `cores`, default all); its
    figures."""
    out, bag = folder / 'run.json', folder / 'bag'
    episodes = 5 if fault == 'none' else 3
    cmd = [sys.executable, '-m', 'padai.tools.cli', 'stack', 'up', '--stack',
           str(_stack_file(folder)), '--scenario', scenario, '--planner', planner, '--realtime',
           '--episodes', str(episodes), '--seed', '1000', '--json', str(out), '--record', str(bag)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=(lambda: os.sched_setaffinity(0, cores)) if cores
                            else None)
    lines: list[str] = []
    deadline = time.monotonic() + 300
    while fault != 'none' and not any(re.search(r'episode 1/3: ', line) for line in lines):
        line = proc.stderr.readline()
        if not line and proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f'{fault}: the run ended before its second episode:\n'
                               + ''.join(lines[-20:]))
        lines.append(line)
    time.sleep(0.0 if fault == 'none' else 1.0)
    children = psutil.Process(proc.pid).children(recursive=True)
    kill_ns = time.time_ns()
    if fault == 'none':
        pass
    elif fault == 'planner killed':
        victim = next(p for p in children if 'padai_planner.planner_node' in ' '.join(
            p.cmdline()))
        victim.kill()
    elif fault == 'orchestrator stopped':
        proc.send_signal(signal.SIGTERM)
    else:
        for p in (psutil.Process(proc.pid), *children):
            p.kill()
    _, err = proc.communicate(timeout=300)
    lines.append(err)
    from padai_ros import topics

    statuses = _messages(bag, topics.EPISODE_STATUS)
    figures = {'fault': fault, 'exit_code': proc.returncode, 'bag_statuses': len(statuses),
               'json_written': out.is_file()}
    if out.is_file():
        res = json.loads(out.read_text())
        figures['episodes_in_json'] = len(res['runs'])
        figures['outcomes'] = [r['outcome'] for r in res['runs']]
        figures['partial'] = res.get('partial')
    after = [(t, s) for t, s in statuses if t >= kill_ns]
    if fault == 'planner killed' and after:
        braked = [k for k, (_, s) in enumerate(after) if s.refused]
        figures['steps_to_brake'] = braked[0] + 1 if braked else None
        figures['braked_steps'] = len(braked)
        followed = next((k for k in range(braked[-1] + 1, len(after)) if not after[k][1].refused),
                        None) if braked else None
        if followed is not None:
            figures['recovered_after_s'] = (after[followed][0] - kill_ns) / 1e9
            low = [ego.speed_mps for t, ego in _messages(bag, topics.EGO_STATE)
                   if kill_ns <= t <= after[followed][0]]
            figures['lowest_speed_mps'] = min(low) if low else None
        figures['restarted'] = any('restart 1 of 1' in line for line in lines)
    figures['monotonic_bag'] = [t for t, _ in statuses] == sorted(t for t, _ in statuses)
    # Braked steps among steps 1-10 of each episode (by its seed), the first one's included.
    figures['start_braked'] = [sum(1 for _, s in statuses if s.seed == seed
                                   and 1 <= s.step <= 10 and s.refused)
                               for seed in sorted({s.seed for _, s in statuses})]
    return figures


def describe(f: dict) -> str:
    """One paragraph of a run's figures."""
    words = [f'{f["fault"]}: exit {f["exit_code"]}, bag readable with {f["bag_statuses"]} '
             f'statuses (in order: {f["monotonic_bag"]})']
    if f['fault'] == 'none':
        words.append(f'braked steps among steps 1-10 of each episode: {f["start_braked"]}')
    if 'steps_to_brake' in f:
        words.append(f'ego braking {f["steps_to_brake"]} steps after the kill, '
                     f'{f["braked_steps"]} braked steps, planner restarted: {f["restarted"]}')
    if 'recovered_after_s' in f:
        words.append(f'plans followed again {f["recovered_after_s"]:.1f} s after the kill '
                     f'(lowest speed {f["lowest_speed_mps"]:.2f} m/s)')
    if f['json_written']:
        words.append(f'JSON with {f["episodes_in_json"]} episodes ({", ".join(f["outcomes"])})'
                     + (f', partial: {f["partial"]["stopped_because"]}' if f['partial'] else ''))
    else:
        words.append('no JSON (nothing can write one after SIGKILL of the orchestrator)')
    return '; '.join(words)


def bench_faults(scenario: str = 't_intersection', planner: str = 'constant_speed',
                 cores: set[int] | None = None) -> None:
    print(f'\nfault runs: padai stack up --realtime --record, {scenario}, {planner}, 3 episodes '
          '(5 without a fault), the fault 1 s into the second')
    for fault in FAULTS:
        with tempfile.TemporaryDirectory(prefix='padai-fault-') as tmp:
            try:
                print(describe(run_fault(fault, scenario, planner, Path(tmp), cores)))
            except (RuntimeError, subprocess.TimeoutExpired) as err:
                print(f'{fault}: the fault run failed: {err}')


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--scenario', default='t_intersection')
    p.add_argument('--planner', default='constant_speed')
    args = p.parse_args(argv)
    bench_faults(args.scenario, args.planner)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
