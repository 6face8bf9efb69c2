"""`make demo`: every scenario and mode with the constant-speed ego, then the shipped Pad-AI
policies where a scenario has one; outcome tables and pictures."""

from __future__ import annotations

from pathlib import Path

from padai.evaluation.rollout import run_episode, Summary
from padai.planners import make_planner
from padai.shipped import shipped_policy
from padai.sim.simulator import Simulator
from padai.tools.render import draw_step
from padai.types import Outcome
from padai.world.scenario import list_scenarios, load_scenario


def _pct(x: float) -> str:
    return f'{100.0 * x:5.1f}'


def _row(scenario: str, mode: str, s: Summary) -> str:
    return (f'{scenario:<15} {mode:<10} {s.episodes:>8} {_pct(s.success_rate):>8} '
            f'{_pct(s.collision_rate):>10} {_pct(s.timeout_rate):>8} '
            f'{_pct(s.offroad_rate):>8} {s.speed_mps:>9.1f}')


def run_demo(episodes_per_mode: int = 25, out_dir: Path = Path('out/demo'),
             planner_name: str = 'constant_speed') -> dict[str, dict[str, Summary]]:
    """Run `episodes_per_mode` seeded episodes of every mode of every scenario; print a table
    and write one picture per scenario (the first collision, else the first episode, at the
    moment of its end). The `padai` planner runs only where a policy is shipped."""
    results: dict[str, dict[str, Summary]] = {}
    header = (f'{"scenario":<15} {"mode":<10} {"episodes":>8} {"success%":>8} '
              f'{"collision%":>10} {"timeout%":>8} {"offroad%":>8} {"speed m/s":>9}')
    print(f'planner: {planner_name}, {episodes_per_mode} episodes per mode (seeds 0..'
          f'{episodes_per_mode - 1})')
    print(header)
    print('-' * len(header))
    for name in list_scenarios():
        checkpoint = shipped_policy(name) if planner_name == 'padai' else None
        if planner_name == 'padai' and checkpoint is None:
            print(f'{name:<15} (no shipped policy)')
            continue
        planner = make_planner(planner_name, checkpoint)
        sim = Simulator(load_scenario(name))
        results[name] = {}
        picture = None
        all_records = []
        for mode in sim.scenario.mode_names:
            records = []
            for seed in range(episodes_per_mode):
                rec = run_episode(sim, planner, mode, seed)
                records.append(rec)
                if picture is None and rec.outcome is Outcome.COLLISION:
                    picture = (mode, seed, rec.steps[-1])
            all_records += records
            s = results[name][mode] = Summary.of(records)
            print(_row(name, mode, s))
        s = results[name]['all'] = Summary.of(all_records)
        print(_row(name, 'all', s))
        if picture is None:
            rec = run_episode(sim, planner, sim.scenario.mode_names[0], 0)
            picture = (rec.mode, 0, rec.steps[-1])
        mode, seed, step = picture
        out = draw_step(sim, step, Path(out_dir) / f'{name}-{planner_name}.png',
                        title=f'{name} / {mode} / seed {seed} / t = {step.t_s:.1f} s')
        print(f'  picture: {out}')
    return results
