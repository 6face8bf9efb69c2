"""`padai report RESULTS... -o DIR`: the paper-style table and per-episode figures.

    padai report out/cs_overtake.json out/cs_crossroad.json -o out/report [--figures N]

`table.md` and `table.csv`: one row per planner (with its checkpoint's file name, if any), one
column group per scenario, in the order the files name them: success rate [%], collision
rate [%] and mean speed of the successful episodes [m/s] (the paper's Table II).

`figures/*.png`, like the paper's Figs. 4-7: the whole episode from above (the ego's path, its
footprint and a faint visible region every `snapshot_s`, observed agents solid green and hidden
agents dashed red at those moments) and the ego's speed over time below it. A results file holds
no trajectories, so each chosen episode is re-run in-process from (scenario file, planner,
checkpoint, mode, seed), which the simulator reproduces bit for bit. Chosen by default: the first
episode of each outcome in each results file; with `--figures N`, its first N episodes.

With `--trigger-figures` (benchmark v2), per results file also the first collision with a hidden
agent timed at its trigger, the visible region at the trigger drawn strong: what the ego could
see when the agent started (`figures/trigger_*.png`). `--runs I ...` draws those episodes (by
index) of each file instead of the default choice.

Results of a planner behind the safety gate (`padai eval --gate`) are rows of their own
('emp + gate'), and the table gets a second part: how often the gate replaced the plans
(`gate_stats`). Results of an outside planner (`padai stack up --external-planner`) are in the
tables, but their episodes cannot be re-run in-process, so they get no figures.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from padai.evaluation.evaluate import build_planner, load_results
from padai.evaluation.reproduce import recorded_scenario
from padai.evaluation.rollout import run_episode
from padai.planners import PLANNERS
from padai.sim.simulator import EpisodeRecord, Simulator, Triggered
from padai.tools.render import draw_map, EGO, HIDDEN, save, SEEN, VISIBLE
from padai.world.geometry import box_corners_one
from padai.world.scenario import load_scenario

METRICS = (('SR %', 'sr_pct'), ('CR %', 'cr_pct'), ('speed m/s', 'speed_mps'))


def planner_label(results: dict) -> str:
    """The table row of a results file: the planner, its checkpoint's file name if any, and
    '+ gate' behind the safety gate."""
    ckpt = results.get('checkpoint')
    label = results['planner'] if ckpt is None else f'{results["planner"]} ({Path(ckpt).name})'
    return f'{label} + gate' if results.get('gate') else label


def gather(files: list[Path]) -> dict[tuple[str, str], tuple[Path, dict]]:
    """Load results files, keyed by (planner label, scenario) in the order given.

    Raises ConfigError for a bad file, ValueError where two files give the same cell.
    """
    cells: dict[tuple[str, str], tuple[Path, dict]] = {}
    for path in files:
        res = load_results(path)
        key = (planner_label(res), res['scenario'])
        if key in cells:
            raise ValueError(f'{path}: {key[0]} in {key[1]} is also in {cells[key][0]}')
        cells[key] = (Path(path), res)
    return cells


def table(cells: dict[tuple[str, str], tuple[Path, dict]]) -> tuple[list[str], list[list]]:
    """Scenarios (column groups) and rows [planner, then SR %, CR %, speed per scenario]; a
    missing cell or speed is None."""
    planners = list(dict.fromkeys(p for p, _ in cells))
    scenarios = list(dict.fromkeys(s for _, s in cells))
    rows = []
    for planner in planners:
        row: list = [planner]
        for scenario in scenarios:
            res = cells.get((planner, scenario), (None, None))[1]
            if res is None:
                row += [None, None, None]
            else:
                row += [100.0 * res['success_rate'], 100.0 * res['collision_rate'],
                        res['mean_speed_mps']]
        rows.append(row)
    return scenarios, rows


ORACLE = 'oracle_emp'  # the full-information reference (padai.planners.oracle)


def oracle_fractions(cells: dict[tuple[str, str], tuple[Path, dict]], scenarios: list[str]
                     ) -> list[str]:
    """Markdown lines: each planner's mean speed as a fraction of the oracle's in the same
    scenario, where the files include the oracle's; none otherwise."""
    ceiling = {sc: res['mean_speed_mps'] for (p, sc), (_, res) in cells.items() if p == ORACLE}
    if not ceiling:
        return []
    lines = ['', f"Mean speed as a fraction of {ORACLE}'s (the full-information ceiling):", '',
             '| planner | ' + ' | '.join(scenarios) + ' |',
             '|---' + '|---:' * len(scenarios) + '|']
    for planner in dict.fromkeys(p for p, _ in cells):
        values = []
        for sc in scenarios:
            res = cells.get((planner, sc), (None, {}))[1]
            v, top = res.get('mean_speed_mps'), ceiling.get(sc)
            values.append('-' if v is None or not top else f'{v / top:.2f}')
        lines.append(f'| {planner} | ' + ' | '.join(values) + ' |')
    return lines


def gate_lines(cells: dict[tuple[str, str], tuple[Path, dict]], scenarios: list[str]
               ) -> list[str]:
    """Markdown lines: for each gated planner and scenario, the share of steps the gate
    replaced, replacements per episode, their mean duration and the share of episodes with
    one; none when no file is gated."""
    gated = list(dict.fromkeys(p for (p, _), (_, res) in cells.items() if 'gate_stats' in res))
    if not gated:
        return []
    lines = ['', 'Safety gate: share of steps replaced by the proper response, replacements '
             'per episode, mean replacement [s], share of episodes with one:', '',
             '| planner | ' + ' | '.join(scenarios) + ' |',
             '|---' + '|---:' * len(scenarios) + '|']
    for planner in gated:
        values = []
        for sc in scenarios:
            g = cells.get((planner, sc), (None, {}))[1].get('gate_stats')
            if g is None:
                values.append('-')
                continue
            mean = '-' if g['mean_replacement_s'] is None else f'{g["mean_replacement_s"]:.2f}'
            values.append(f'{100 * g["replaced_share"]:.1f} % / '
                          f'{g["replacements_per_episode"]:.1f} / {mean} s / '
                          f'{100 * g["episodes_replaced"]:.0f} %')
        lines.append(f'| {planner} | ' + ' | '.join(values) + ' |')
    return lines


def write_table(cells: dict[tuple[str, str], tuple[Path, dict]], out_dir: Path) -> list[Path]:
    """Write `table.md` (rounded, '-' where missing) and `table.csv` (full precision, empty
    where missing)."""
    scenarios, rows = table(cells)
    out_dir.mkdir(parents=True, exist_ok=True)

    def fmt(x: float | None, digits: int) -> str:
        return '-' if x is None else f'{x:.{digits}f}'

    head = ['planner'] + [f'{s} {name}' for s in scenarios for name, _ in METRICS]
    lines = ['| ' + ' | '.join(head) + ' |', '|---' + '|---:' * (len(head) - 1) + '|']
    for row in rows:
        values = [fmt(x, 2 if i % 3 == 2 else 1) for i, x in enumerate(row[1:])]
        lines.append('| ' + ' | '.join([row[0]] + values) + ' |')
    lines += oracle_fractions(cells, scenarios)
    lines += gate_lines(cells, scenarios)
    n = sorted({res['episodes'] for _, res in cells.values()})
    lines += ['', 'SR: success rate, CR: collision rate, speed: mean ego speed of the successful '
              f'episodes [m/s]; {"/".join(map(str, n))} episodes per cell, modes split evenly.',
              'Sources: ' + ', '.join(f'`{path}`' for path, _ in cells.values())]
    md = out_dir / 'table.md'
    md.write_text('\n'.join(lines) + '\n')
    path_csv = out_dir / 'table.csv'
    with path_csv.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['planner'] + [f'{s}_{key}' for s in scenarios for _, key in METRICS])
        for row in rows:
            w.writerow([row[0]] + ['' if x is None else round(x, 6) for x in row[1:]])
    return [md, path_csv]


def choose_runs(results: dict, figures: int | None, runs: list[int] | None = None
                ) -> list[dict]:
    """The runs of indices `runs`, else the first `figures` runs, else (None) the first run of
    each outcome, in episode order."""
    if runs is not None:
        return [r for r in results['runs'] if r['index'] in set(runs)]
    if figures is not None:
        return results['runs'][:figures]
    first: dict[str, dict] = {}
    for run in results['runs']:
        first.setdefault(run['outcome'], run)
    return sorted(first.values(), key=lambda run: run['index'])


def replay(results: dict, run: dict) -> tuple[Simulator, EpisodeRecord]:
    """Re-run one episode of a results file in-process."""
    scenario = load_scenario(recorded_scenario(results))
    sim = Simulator(scenario)
    planner = build_planner(results['planner'], results.get('checkpoint'),
                            bool(results.get('gate')))
    record = run_episode(sim, planner, run['mode'], run['seed'])
    if record.outcome.name.lower() != run['outcome'] or len(record.steps) - 1 != run['steps']:
        print(f'padai report: warning: {results["scenario"]}/{results["planner"]} episode '
              f'{run["index"]} re-ran as {record.outcome.name.lower()} after '
              f'{len(record.steps) - 1} steps, recorded {run["outcome"]} after {run["steps"]} '
              '(planner or code changed?)', file=sys.stderr)
    return sim, record


def _view(sim: Simulator, record: EpisodeRecord, snaps: list[int]) -> tuple[tuple, tuple]:
    """x and y limits [m]: the ego's path and the agents within sensor range at the snapshots,
    with a margin, at least 1:5 high to wide."""
    r = sim.scenario.sensor.range_m
    pts = [(st.ego.x_m, st.ego.y_m) for st in record.steps]
    for k in snaps:
        st = record.steps[k]
        near = np.hypot(st.agent_states[:, 0] - st.ego.x_m, st.agent_states[:, 1] - st.ego.y_m)
        pts += [tuple(a[:2]) for a in st.agent_states[near < r]]
    pts = np.array(pts)
    lo, hi = pts.min(axis=0) - 10.0, pts.max(axis=0) + 10.0
    half_h = max(0.5 * (hi[1] - lo[1]), 0.1 * (hi[0] - lo[0]))
    mid = 0.5 * (lo[1] + hi[1])
    return (lo[0], hi[0]), (mid - half_h, mid + half_h)


def draw_episode(sim: Simulator, record: EpisodeRecord, out: Path, title: str = '',
                 snapshot_s: float = 1.5, mark: Triggered | None = None) -> Path:
    """A PNG of one recorded episode: top-down scene with snapshots every `snapshot_s` [s]
    (ego footprint, faint visible region, observed/hidden agents), ego speed below. With
    `mark`, the step of that trigger is a snapshot too, its visible region drawn strong."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon

    steps, spec = record.steps, sim.scenario.ego
    every = max(1, round(snapshot_s / sim.scenario.dt_s))
    snaps = list(range(0, len(steps), every))
    if snaps[-1] != len(steps) - 1:
        snaps.append(len(steps) - 1)
    marked = None
    if mark is not None:
        marked = min(range(len(steps)), key=lambda k: abs(steps[k].t_s - mark.t_s))
        snaps = sorted(set(snaps) | {marked})
    xlim, ylim = _view(sim, record, snaps)
    # Size the scene's panel to its aspect, so a long straight road is not a strip in white.
    scene_h = float(np.clip(10.0 * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]), 2.0, 6.5))
    fig, (ax, ax_v) = plt.subplots(2, 1, figsize=(11, scene_h + 3.4), dpi=100,
                                   gridspec_kw={'height_ratios': [scene_h + 0.8, 2.6]})
    draw_map(ax, sim, lane_width_pt=0.6)
    labelled: set[str] = set()

    def label(name: str) -> str | None:
        if name in labelled:
            return None
        labelled.add(name)
        return name

    for n, k in enumerate(snaps):
        st = steps[k]
        last = k == len(steps) - 1
        strong = k == marked  # the visible region at the trigger
        ax.add_patch(MplPolygon(
            st.visible_region, facecolor=VISIBLE, alpha=0.3 if strong else 0.06,
            edgecolor=VISIBLE, lw=1.2 if strong else 0.5, zorder=3,
            label=(f'visible region at the trigger ({st.t_s:.1f} s)' if strong
                   else label('visible region'))))
        fade = 0.35 + 0.65 * n / max(1, len(snaps) - 1)
        e = st.ego
        ax.add_patch(MplPolygon(box_corners_one(e.x_m, e.y_m, e.yaw_rad, spec.length_m,
                                                spec.width_m), facecolor=EGO, alpha=fade,
                                edgecolor='k', lw=1.2 if last else 0.5, zorder=6,
                                label=label('ego')))
        ax.annotate(f'{st.t_s:.1f} s', (e.x_m, e.y_m), xytext=(0, -11),
                    textcoords='offset points', ha='center', fontsize=6, zorder=7)
        for agent_id, a, seen in zip(st.agent_ids, st.agent_states, st.observed):
            corners = box_corners_one(a[0], a[1], a[2], a[4], a[5])
            if seen:
                style = dict(facecolor=SEEN, alpha=fade, edgecolor='k', lw=0.5,
                             label=label('observed agent'))
            else:
                style = dict(facecolor='none', edgecolor=HIDDEN, alpha=fade, ls='--', lw=1.0,
                             label=label('hidden agent'))
            ax.add_patch(MplPolygon(corners, zorder=5, **style))
            if last:
                ax.annotate(str(agent_id), (a[0], a[1]), ha='center', va='center',
                            fontsize=6, zorder=7)
    path = np.array([(st.ego.x_m, st.ego.y_m) for st in steps])
    ax.plot(path[:, 0], path[:, 1], color=EGO, lw=1.2, zorder=6)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(title or f'{record.scenario} / {record.mode} / seed {record.seed}')
    ax.legend(loc='upper left', fontsize=7)

    t = np.array([st.t_s for st in steps])
    v = np.array([st.ego.v_mps for st in steps])
    ax_v.plot(t, v, color=EGO, lw=1.5)
    ax_v.plot(t[snaps], v[snaps], 'o', color=EGO, ms=3)
    limit = max(sim.road.lanes[lane_id].speed_limit_mps for lane_id in spec.route)
    ax_v.axhline(limit, color='#999999', lw=0.8, ls=':', label='speed limit')
    ax_v.set_xlim(0.0, max(t[-1], sim.scenario.dt_s))
    ax_v.set_ylim(0.0, 1.15 * max(v.max(), limit, 1.0))
    ax_v.set_xlabel('time [s]')
    ax_v.set_ylabel('ego speed [m/s]')
    ax_v.grid(alpha=0.3)
    ax_v.legend(loc='lower left', fontsize=7)
    ax_v.set_title(f'{record.outcome.name.lower()}: {record.reason}', fontsize=9)
    fig.tight_layout()
    return save(fig, out)


def trigger_collision(results: dict) -> tuple[dict, Simulator, EpisodeRecord, Triggered] | None:
    """The first collision of `results` with an agent timed at its trigger and not `untimed`
    (it started hidden, where the benchmark placed it), re-run: (run, sim, record, trigger)."""
    for run in results['runs']:
        if run['outcome'] != 'collision' or run.get('untimed', True):
            continue
        sim, record = replay(results, run)
        hit = record.reason.removeprefix('collision with agent ')
        for tr in record.triggers:
            if str(tr.agent_id) == hit and not tr.untimed:
                return run, sim, record, tr
    return None


def _episode_stem(results: dict, run: dict) -> tuple[str, str]:
    """(file-name stem, title) of a figure of `run` of `results`."""
    gated = '_gated' if results.get('gate') else ''
    stem = (f'{results["planner"]}{gated}_{results["scenario"]}_{run["index"]:03d}_{run["mode"]}'
            f'_seed{run["seed"]}')
    title = (f'{planner_label(results)} / {results["scenario"]} / {run["mode"]} / seed '
             f'{run["seed"]}')
    return stem, title


def make_report(files: list[Path], out_dir: Path, figures: int | None = None,
                trigger_figures: bool = False, runs: list[int] | None = None) -> list[Path]:
    """Table and figures for `files` into `out_dir`; the paths written."""
    out_dir = Path(out_dir)
    cells = gather(files)
    written = write_table(cells, out_dir)
    for path, res in cells.values():
        if res['planner'] not in PLANNERS:
            print(f'padai report: {path}: {res["planner"]} is no registered planner (an outside '
                  'one?): no figures', file=sys.stderr)
            continue
        found = trigger_collision(res) if trigger_figures else None
        if found:
            run, sim, record, tr = found
            stem, title = _episode_stem(res, run)
            written.append(draw_episode(
                sim, record, out_dir / 'figures' / f'trigger_{stem}.png', mark=tr,
                title=f'{title}: agent {tr.agent_id} starts hidden at {tr.t_s:.1f} s'))
        for run in choose_runs(res, figures, runs):
            sim, record = replay(res, run)
            stem, title = _episode_stem(res, run)
            written.append(draw_episode(sim, record, out_dir / 'figures' /
                                        f'{stem}_{run["outcome"]}.png', title=title))
    return written
