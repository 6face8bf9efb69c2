"""Closed-loop evaluation: seeded episodes of one planner in one scenario, scored, as JSON.

    padai eval --scenario crossroad --planner constant_speed --episodes 100 --seed 0 \\
        --json out.json [--workers N] [--checkpoint PATH] [--gate]

`--gate` runs the planner behind the safety gate (`padai.planners.gated`): its plans pass on to
the ego only where the RSS safety interaction mechanism finds them safe.

Episodes and seeds: episode i (0-based) drives mode `modes[i % len(modes)]`, the scenario's
modes in file order, with simulator seed `seed + i`. So 100 episodes of a four-mode scenario
give 25 per mode, and any count splits the modes as evenly as it can (the first modes get one
more). A run is reproducible from (scenario file, planner, checkpoint, mode, seed), and
`--workers N` (N processes, 'spawn' context, each building its own simulator and planner by
name) gives the same runs as a serial evaluation; only the timings differ. On a terminal, a
progress bar on stderr (`padai.progress`) counts the episodes done, with the success and
collision rates so far; off a terminal nothing is printed while it runs.

Results file, schema version 1 (JSON; rates are fractions in [0, 1]; a mean speed with no
successful episode to average is null):

    schema_version  1
    scenario        scenario name (the file's `name`)
    scenario_file   path of the scenario file that was run
    planner         registered planner name
    checkpoint      path given with --checkpoint (or the shipped policy's, for padai without
                    one: models/<scenario>/policy.pt), or null
    gate            whether the planner ran behind the safety gate (absent in older files)
    episodes, seed  number of episodes, base seed
    seed_rule       the rule above, as text
    modes           the scenario's modes, in the order episodes cycle through them
    success_rate, collision_rate, timeout_rate, offroad_rate
    mean_speed_mps  mean over successful episodes of each one's mean ego speed [m/s], or null
    plan_time_ms    wall time per planner.plan call [ms]: p50, p95, p99, mean, calls
    per_mode        {mode: {episodes, success_rate, collision_rate, timeout_rate, offroad_rate,
                     mean_speed_mps, plan_time_ms}}
    runs            one per episode, in episode order: index, mode, seed, outcome (success,
                    collision, timeout or offroad), reason, mean_speed_mps (over the episode,
                    as rollout.mean_speed), steps (simulator steps), duration_s (simulation time
                    at the end) [s], refused_steps (steps whose trajectory the simulator refused),
                    and for a scenario with `timing: trigger` (benchmark v2) untimed (a hidden
                    agent's timed start was in view, so it started later on its route)
    untimed_share   (benchmark v2 only, also per mode) the share of untimed episodes
    workers, wall_time_s, episodes_per_min_per_worker   how long it took (pool start included)
    machine         processor, cores, platform, python and numpy versions
    padai_version, created_utc

`load_results` reads such a file back and checks the version and every key above that a
consumer relies on, failing with `<file>: <key>: ...`.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import platform
import time
from collections import Counter
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from padai.config import ConfigError, read_text, Reader
from padai.evaluation.rollout import mean_speed, run_episode, Summary
from padai.planners import checkpoint_or_shipped, make_planner, Planner
from padai.planners.gated import GatedPlanner
from padai.progress import Progress
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario, Scenario

SCHEMA_VERSION = 1
SEED_RULE = 'episode i: mode modes[i % len(modes)], seed seed + i'
OUTCOMES = tuple(o.name.lower() for o in Outcome if o is not Outcome.RUNNING)
RATE_KEYS = ('success_rate', 'collision_rate', 'timeout_rate', 'offroad_rate')


@dataclass(frozen=True)
class EvalConfig:
    """One evaluation: which planner, where, how many episodes."""

    scenario: str  # shipped scenario name or path to a YAML file
    planner: str  # registered planner name
    checkpoint: str | None = None  # learned weights, for planners that take them
    episodes: int = 100  # number of episodes, modes cycled
    seed: int = 0  # base seed: episode i runs with seed + i
    workers: int = 1  # processes running episodes in parallel
    gate: bool = False  # the planner runs behind the safety gate
    ray: bool = False  # the workers are Ray actors (padai.evaluation.ray_eval)
    address: str | None = None  # with ray: the cluster to join (None: a local Ray)


def build_planner(name: str, checkpoint: str | None = None, gate: bool = False) -> Planner:
    """The registered planner `name`, behind the safety gate if `gate`."""
    planner = make_planner(name, checkpoint)
    return GatedPlanner(planner) if gate else planner


def episode_jobs(modes: tuple[str, ...], episodes: int, seed: int) -> list[tuple[int, str, int]]:
    """(index, mode, seed) of every episode, by the documented rule."""
    return [(i, modes[i % len(modes)], seed + i) for i in range(episodes)]


def run_one(sim: Simulator, planner: Planner, index: int, mode: str,
            seed: int) -> tuple[dict, list[float]]:
    """One episode: its `runs` entry and the wall time of each plan call [s]."""
    times: list[float] = []
    rec = run_episode(sim, planner, mode, seed, plan_times=times)
    run = {'index': index, 'mode': mode, 'seed': seed, 'outcome': rec.outcome.name.lower(),
           'reason': rec.reason, 'mean_speed_mps': mean_speed(rec),
           'steps': len(rec.steps) - 1, 'duration_s': rec.steps[-1].t_s,
           'refused_steps': sum(st.refused is not None for st in rec.steps)}
    if sim.scenario.timing == 'trigger':
        run['untimed'] = any(t.untimed for t in rec.triggers)
    if isinstance(planner, GatedPlanner):
        run['gate'] = gate_counts([not v.passed for v in planner.verdicts])
    return run, times


def gate_counts(replaced: list[bool]) -> dict:
    """A run's `gate` entry from whether each step followed the gate's replacement."""
    switches = sum(r and (k == 0 or not replaced[k - 1]) for k, r in enumerate(replaced))
    return {'replaced_steps': int(sum(replaced)), 'replacements': int(switches)}


# A worker process's own simulator and planner, built once by _init_worker.
_WORKER: tuple[Simulator, Planner] | None = None


def _init_worker(scenario_file: str, planner: str, checkpoint: str | None, gate: bool) -> None:
    global _WORKER
    _WORKER = (Simulator(load_scenario(scenario_file)), build_planner(planner, checkpoint, gate))


def _worker_episode(job: tuple[int, str, int]) -> tuple[dict, list[float]]:
    return run_one(*_WORKER, *job)


def plan_time_stats(times_s: np.ndarray) -> dict:
    """p50, p95, p99 and mean [ms] of plan-call wall times [s], and the number of calls."""
    if len(times_s) == 0:
        return {'p50': None, 'p95': None, 'p99': None, 'mean': None, 'calls': 0}
    ms = np.asarray(times_s) * 1e3
    p50, p95, p99 = np.percentile(ms, [50, 95, 99])
    return {'p50': float(p50), 'p95': float(p95), 'p99': float(p99), 'mean': float(ms.mean()),
            'calls': int(len(ms))}


def metrics(runs: list[dict], times_s: np.ndarray, dt_s: float = 0.1) -> dict:
    """The scored block (rates, mean speed, plan times) of a set of runs (`dt_s`: the
    scenario's step, for the gate's replacement durations)."""
    s = Summary.of_outcomes((Outcome[r['outcome'].upper()], r['mean_speed_mps']) for r in runs)
    extra = ({'untimed_share': sum(r['untimed'] for r in runs) / len(runs)}
             if runs and 'untimed' in runs[0] else {})
    if runs and 'gate' in runs[0]:
        replaced = sum(r['gate']['replaced_steps'] for r in runs)
        switches = sum(r['gate']['replacements'] for r in runs)
        extra['gate_stats'] = {
            'replaced_share': replaced / max(1, sum(r['steps'] for r in runs)),
            'replacements_per_episode': switches / len(runs),
            'mean_replacement_s': replaced * dt_s / switches if switches else None,
            'episodes_replaced': sum(r['gate']['replacements'] > 0 for r in runs) / len(runs)}
    return {**extra, 'episodes': s.episodes, 'success_rate': s.success_rate,
            'collision_rate': s.collision_rate, 'timeout_rate': s.timeout_rate,
            'offroad_rate': s.offroad_rate,
            'mean_speed_mps': None if math.isnan(s.speed_mps) else s.speed_mps,
            'plan_time_ms': plan_time_stats(times_s)}


def machine() -> dict:
    """What ran the evaluation."""
    return {'processor': platform.processor() or platform.machine(), 'cores': os.cpu_count(),
            'platform': platform.platform(), 'python': platform.python_version(),
            'numpy': np.__version__}


def _padai_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version('padai')
    except PackageNotFoundError:
        return 'unknown'


def evaluate(config: EvalConfig) -> dict:
    """Run the episodes of `config` (in parallel where asked); the results as a JSON-ready dict.

    Raises ConfigError or ValueError for a bad scenario, planner, checkpoint or count.
    """
    if config.episodes < 1:
        raise ValueError(f'episodes: expected at least 1, got {config.episodes}')
    if config.workers < 1:
        raise ValueError(f'workers: expected at least 1, got {config.workers}')
    if config.address is not None and not config.ray:
        raise ValueError('--address: only with --ray (the address of a Ray cluster to run on)')
    scenario = load_scenario(config.scenario)
    config = replace(config, checkpoint=checkpoint_or_shipped(config.planner, config.checkpoint,
                                                              scenario.name))
    planner = build_planner(config.planner, config.checkpoint, config.gate)  # fails here
    jobs = episode_jobs(scenario.mode_names, config.episodes, config.seed)
    workers = min(config.workers, len(jobs))
    progress = Progress(len(jobs), f'eval {scenario.name}/{config.planner}', 'episode')
    results: list[tuple[dict, list[float]]] = []
    outcomes: Counter[str] = Counter()

    def done(result: tuple[dict, list[float]]) -> None:
        results.append(result)
        outcomes[result[0]['outcome']] += 1
        progress.update(len(results), f'success {outcomes["success"] / len(results):.0%}, '
                        f'collision {outcomes["collision"] / len(results):.0%}')

    t0 = time.perf_counter()
    try:
        if config.ray:
            from padai.evaluation.ray_eval import run_on_ray

            run_on_ray(scenario.file, config.planner, config.checkpoint, config.gate, jobs,
                       workers, config.address, done)
            results.sort(key=lambda res: res[0]['index'])
        elif workers == 1:
            sim = Simulator(scenario)
            for job in jobs:
                done(run_one(sim, planner, *job))
        else:
            ctx = multiprocessing.get_context('spawn')
            with ctx.Pool(workers, _init_worker,
                          (scenario.file, config.planner, config.checkpoint,
                           config.gate)) as pool:
                for res in pool.imap_unordered(_worker_episode, jobs):
                    done(res)
            results.sort(key=lambda res: res[0]['index'])
        wall_s = time.perf_counter() - t0
    finally:
        progress.close()

    return assemble_results(scenario, config, [run for run, _ in results],
                            [t for _, t in results], workers, wall_s)


def assemble_results(scenario: Scenario, config: EvalConfig, runs: list[dict],
                     times_s: list[list[float]], workers: int, wall_s: float) -> dict:
    """The results dict (schema above) of finished episodes, whoever ran them.

    `runs` are the `runs` entries in episode order, `times_s[i]` the plan times [s] of run i,
    `wall_s` [s] how long the whole evaluation took on `workers` workers.
    """
    times = [np.asarray(t, dtype=float) for t in times_s]
    per_mode = {}
    for mode in scenario.mode_names:
        idx = [i for i, run in enumerate(runs) if run['mode'] == mode]
        if idx:
            per_mode[mode] = metrics([runs[i] for i in idx],
                                     np.concatenate([times[i] for i in idx]), scenario.dt_s)
    return {'schema_version': SCHEMA_VERSION, 'scenario': scenario.name,
            'scenario_file': scenario.file, 'planner': config.planner,
            'checkpoint': config.checkpoint, 'gate': config.gate, 'episodes': config.episodes,
            'seed': config.seed, 'seed_rule': SEED_RULE, 'modes': list(scenario.mode_names),
            **metrics(runs, np.concatenate(times), scenario.dt_s), 'per_mode': per_mode,
            'runs': runs, 'workers': workers, 'wall_time_s': wall_s,
            'episodes_per_min_per_worker': config.episodes / (wall_s / 60.0) / workers,
            'machine': machine(), 'padai_version': _padai_version(),
            'created_utc': datetime.now(timezone.utc).isoformat(timespec='seconds')}


def write_results(results: dict, path: Path) -> Path:
    """Write results as JSON (NaN is refused: a missing value must already be None)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1, allow_nan=False) + '\n')
    return path


def _speed(r: Reader) -> float | None:
    """A mean speed [m/s] or null."""
    return None if r.raw('mean_speed_mps') is None else r.number('mean_speed_mps', lo=0.0)


def _check_metrics(r: Reader) -> None:
    r.integer('episodes', lo=1)
    for key in RATE_KEYS:
        r.number(key, lo=0.0, hi=1.0)
    _speed(r)
    times = r.child('plan_time_ms')
    calls = times.integer('calls')
    for key in ('p50', 'p95', 'p99', 'mean'):  # null when there was no plan call
        if times.raw(key) is not None or calls:
            times.number(key, lo=0.0)


def load_results(path: str | Path) -> dict:
    """Read a results file; checks the schema version and the required keys and types.

    Raises ConfigError (`<file>: <key>: ...`) for an unreadable file, another schema version,
    a missing key or a wrong value.
    """
    path = Path(path)
    text = read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError(f'{path}: not valid JSON: {err}') from None
    r = Reader(path, data)
    version = r.raw('schema_version')
    if version != SCHEMA_VERSION:
        r.fail('schema_version', f'{SCHEMA_VERSION} (this padai reads version '
               f'{SCHEMA_VERSION} only)', version)
    r.string('scenario')
    r.string('planner')
    if r.raw('checkpoint', None) is not None:
        r.string('checkpoint')
    episodes = r.integer('episodes', lo=1)
    r.integer('seed', lo=-2 ** 63)
    _check_metrics(r)
    per_mode = r.child('per_mode')
    for mode in per_mode.data:
        _check_metrics(per_mode.child(mode))
    runs = r.items('runs')
    if len(runs) != episodes:
        r.fail('runs', f'{episodes} entries (one per episode)', f'{len(runs)} entries')
    for run in runs:
        run.string('mode', choices=tuple(per_mode.data))
        run.integer('seed', lo=-2 ** 63)
        run.string('outcome', choices=OUTCOMES)
        run.number('mean_speed_mps', lo=0.0)
        run.integer('steps', lo=0)
    return data


def format_summary(results: dict) -> str:
    """A plain-text table of the results: one row per mode, then all episodes."""
    def pct(x: float) -> str:
        return f'{100.0 * x:.1f}'

    def number(x: float | None, digits: int) -> str:
        """A value that can be missing (no successful episode, no plan call): '-'."""
        return '-' if x is None else f'{x:.{digits}f}'

    def row(label: str, m: dict[str, Any]) -> str:
        t = m['plan_time_ms']
        return (f'{label:<10} {m["episodes"]:>8} {pct(m["success_rate"]):>8} '
                f'{pct(m["collision_rate"]):>10} {pct(m["timeout_rate"]):>8} '
                f'{pct(m["offroad_rate"]):>8} {number(m["mean_speed_mps"], 2):>9} '
                f'{number(t["p50"], 3):>8} {number(t["p95"], 3):>8} {number(t["p99"], 3):>8}')

    head = (f'{"mode":<10} {"episodes":>8} {"success%":>8} {"collision%":>10} '
            f'{"timeout%":>8} {"offroad%":>8} {"speed m/s":>9} {"plan p50":>8} '
            f'{"p95 ms":>8} {"p99 ms":>8}')
    gated = ' (gated)' if results.get('gate') else ''
    lines = [f'{results["scenario"]} / {results["planner"]}{gated}: {results["episodes"]} '
             f'episodes, seeds {results["seed"]}..{results["seed"] + results["episodes"] - 1}, '
             f'{results["workers"]} worker(s), {results["wall_time_s"]:.1f} s '
             f'({results["episodes_per_min_per_worker"]:.0f} episodes/min/worker)', head,
             '-' * len(head)]
    lines += [row(mode, m) for mode, m in results['per_mode'].items()]
    lines.append(row('all', results))
    return '\n'.join(lines)
