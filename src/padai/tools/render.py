"""Top-down pictures of a scene (the only core module that imports matplotlib)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from padai.sim.simulator import Simulator, StepRecord
from padai.world.geometry import box_corners

EGO, SEEN, HIDDEN, VISIBLE = '#1f77b4', '#2ca02c', '#d62728', '#e0b000'


def draw_map(ax, sim: Simulator, lane_width_pt: float = 0.8) -> None:
    """Drivable area, lane centrelines and buildings of the simulator's scenario."""
    from matplotlib.patches import Polygon as MplPolygon

    drivable = sim.road.drivable
    for geom in getattr(drivable, 'geoms', [drivable]):
        ax.add_patch(MplPolygon(np.asarray(geom.exterior.coords), closed=True,
                                facecolor='#e6e6e6', edgecolor='none', zorder=0))
    for lane in sim.road.lanes.values():
        ax.plot(*lane.path.xy.T, color='#999999', lw=lane_width_pt, ls='--', zorder=1)
    for b in sim.buildings:
        ax.add_patch(MplPolygon(b, closed=True, facecolor='#8c6d46', edgecolor='#5a4630',
                                zorder=2))


def save(fig, out: Path) -> Path:
    """Write a figure to a PNG (making its folder) and close it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return out


def draw_step(sim: Simulator, step: StepRecord, out: Path, title: str = '') -> Path:
    """Draw lanes, buildings, the visible region, the ego, observed agents (solid green) and
    hidden agents (dashed red outline) of one recorded step into a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon

    fig, ax = plt.subplots(figsize=(10, 6), dpi=110)
    draw_map(ax, sim)
    ax.add_patch(MplPolygon(step.visible_region, closed=True, facecolor=VISIBLE, alpha=0.3,
                            edgecolor=VISIBLE, lw=0.8, zorder=3, label='visible region'))
    e, spec = step.ego, sim.scenario.ego
    ax.add_patch(MplPolygon(box_corners(e.x_m, e.y_m, e.yaw_rad, spec.length_m, spec.width_m)[0],
                            closed=True, facecolor=EGO, edgecolor='k', zorder=5, label='ego'))
    labelled = set()
    for agent_id, st, seen in zip(step.agent_ids, step.agent_states, step.observed):
        corners = box_corners(st[0], st[1], st[2], st[4], st[5])[0]
        label = 'observed agent' if seen else 'hidden agent'
        style = dict(facecolor=SEEN, edgecolor='k') if seen else dict(
            facecolor='none', edgecolor=HIDDEN, ls='--', lw=1.5)
        ax.add_patch(MplPolygon(corners, closed=True, zorder=4,
                                label=None if label in labelled else label, **style))
        labelled.add(label)
        ax.annotate(str(agent_id), (st[0], st[1]), ha='center', va='center', fontsize=7,
                    zorder=6)
    r = sim.scenario.sensor.range_m
    ax.set_xlim(e.x_m - 0.45 * r, e.x_m + 1.05 * r)
    ax.set_ylim(e.y_m - 0.5 * r, e.y_m + 0.5 * r)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(title or f'{sim.scenario.name} t = {step.t_s:.1f} s')
    ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    return save(fig, out)
