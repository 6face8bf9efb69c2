"""Rerun logging of a Pad-AI scene: one `log_<stream>()` per stream, the blueprint, the sinks.

    rec = open_recording(RerunSink(mode='save', path='run.rrd'), blueprint(road))
    log_static_scene(rec, road, buildings)
    set_time(rec, obs.t_s); log_ego(rec, ...); log_agents(rec, ...); ...

The in-process episode logger (`log_episode`, `padai rerun`) and the ROS viz node call the same
functions, so a ROS run and an in-process run of one episode look the same in the viewer.

Entity paths: `world/map/{centerlines,edges}` and `world/buildings` (static),
`world/ego`, `world/agents/observed`, `world/agents/hidden` (ground truth the ego does not
see), `world/visibility/{area,boundary}`, `world/predictions`, `world/plan/chosen`,
`world/plan/candidates`, `decision/rss` (text), `series/{speed,plan_time,rss}/...` (scalars).
Everything is on the duration timeline `sim_time` (simulation time [s]).

Top-down view: a 3D view looking down the world's +z axis from above (the world is
right-handed, z up), not a 2D view: Rerun's 2D view has y pointing down, which would mirror
the map, and only a 3D view fills polygons (buildings, the visible region) and rotates boxes.

This is the only core module that imports rerun, and it does so lazily, so `import padai` never
needs it.
"""

from __future__ import annotations

import math
import shutil
import socket
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from padai.decision.trajectory import Trajectory
from padai.prediction.predictor import Prediction
from padai.tools.render import EGO, HIDDEN, SEEN, VISIBLE
from padai.types import EgoState
from padai.world.road import RoadMap

TIMELINE = 'sim_time'
CANDIDATE, CHOSEN, PREDICTED, UNSAFE = '#9e9e9e', '#9467bd', '#ff7f0e', '#d62728'
# Heights [m] that stack the flat layers as seen from above.
Z_MAP, Z_VISIBLE, Z_BUILDING, Z_LINES = 0.0, 0.05, 0.1, 1.6
BOX_HEIGHT_M = 1.5


def _rgba(hex_colour: str, alpha: float = 1.0) -> tuple[int, int, int, int]:
    h = hex_colour.lstrip('#')
    return (int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16), int(round(255 * alpha)))


def _lift(xy: np.ndarray, z: float) -> np.ndarray:
    """[..., 2] points -> [..., 3] at height z."""
    xy = np.asarray(xy, dtype=np.float64)
    return np.concatenate([xy, np.full(xy.shape[:-1] + (1,), z)], axis=-1)


@dataclass(frozen=True)
class RerunSink:
    """Where a recording goes."""

    mode: str = field(default='save', metadata={
        'description': 'spawn (a local viewer bound to 127.0.0.1), save (an .rrd file) or '
                       'connect (a running viewer at connect_url)'})
    path: str = field(default='padai.rrd', metadata={
        'description': 'the .rrd file written in save mode'})
    connect_url: str = field(default='rerun+http://127.0.0.1:9876/proxy', metadata={
        'description': 'gRPC url of the viewer in connect mode; in spawn mode the spawned '
                       'viewer listens on its port'})

    def __post_init__(self):
        if self.mode not in ('spawn', 'save', 'connect'):
            raise ValueError(f'mode: expected spawn, save or connect, got {self.mode!r}')
        if self.mode == 'save' and not self.path:
            raise ValueError('path: save mode needs an .rrd path')


def _viewer_executable() -> str:
    """The viewer binary itself: the `rerun` on PATH is a Python wrapper that runs it as a
    child, which terminating the wrapper would leave running."""
    import rerun_cli

    exe = Path(rerun_cli.__file__).with_name('rerun')
    if exe.is_file():
        return str(exe)
    found = shutil.which('rerun')
    if found is None:
        raise RuntimeError('spawn: no rerun viewer executable (rerun-sdk installs one)')
    return found


def spawn_viewer(url: str, timeout_s: float = 10.0, extra_args: Sequence[str] = (),
                 **popen) -> subprocess.Popen:
    """Start the `rerun` viewer listening on 127.0.0.1 at the port of `url` (the SDK's own
    spawn helper binds every interface), and wait until it accepts connections.

    `extra_args` go to the viewer's command line (`--headless`, ...), `popen` to Popen."""
    port = urlparse(url).port or 9876
    with socket.socket() as probe:  # never hand data to whatever already listens there
        if probe.connect_ex(('127.0.0.1', port)) == 0:
            raise RuntimeError(f'spawn: port {port} on 127.0.0.1 is taken (another viewer?)')
    exe = _viewer_executable()
    proc = subprocess.Popen([exe, '--bind', '127.0.0.1', '--port', str(port),
                             '--expect-data-soon', *extra_args], **popen)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            socket.create_connection(('127.0.0.1', port), timeout=0.2).close()
            return proc
        except OSError:
            if proc.poll() is not None:
                raise RuntimeError(f'spawn: the viewer exited with code {proc.returncode}')
            time.sleep(0.1)
    proc.terminate()
    raise RuntimeError(f'spawn: no viewer listening on 127.0.0.1:{port} after {timeout_s} s')


def open_recording(sink: RerunSink, blueprint=None, application_id: str = 'padai',
                   recording_id: str | None = None):
    """A new `rerun.RecordingStream` sending to `sink`, with the world's axes set.

    Returns (recording, viewer process or None); the caller ends the viewer it spawned.
    """
    import rerun as rr

    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    proc = None
    if sink.mode == 'save':
        Path(sink.path).parent.mkdir(parents=True, exist_ok=True)
        rec.save(sink.path, default_blueprint=blueprint)
    else:
        if sink.mode == 'spawn':
            proc = spawn_viewer(sink.connect_url)
        rec.connect_grpc(sink.connect_url, default_blueprint=blueprint)
    rec.log('world', rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return rec, proc


def blueprint(road: RoadMap | None = None, focus_xy: Sequence[float] | None = None,
              height_m: float = 90.0, follow_ego: bool = True):
    """The layout: the top-down 3D view beside speed, planning time, RSS and decision views,
    the time panel following the newest data.

    The camera starts `height_m` above `focus_xy` (default: the middle of the road's ego
    route) looking down, +y up on screen, and follows the ego if `follow_ego`; with neither a
    road nor a focus the viewer frames the scene itself.
    """
    import rerun.blueprint as rrb

    if focus_xy is None and road is not None:
        focus_xy = road.route_path.xy.mean(axis=0)
    eye = None
    if focus_xy is not None:
        x, y = float(focus_xy[0]), float(focus_xy[1])
        # Slightly south of the target so that the orbit's up axis (+z) stays well defined.
        eye = rrb.EyeControls3D(kind=rrb.components.Eye3DKind.Orbital,
                                position=(x, y - 0.02 * height_m, height_m),
                                look_target=(x, y, 0.0), eye_up=(0.0, 0.0, 1.0),
                                tracking_entity='world/ego' if follow_ego else None)
    top_down = rrb.Spatial3DView(name='top down', origin='world', eye_controls=eye,
                                 line_grid=rrb.LineGrid3D(visible=False),
                                 background=rrb.Background(color=(250, 250, 250)))
    return rrb.Blueprint(
        rrb.Horizontal(
            top_down,
            rrb.Vertical(
                rrb.TimeSeriesView(name='speed [m/s]', origin='series/speed'),
                rrb.TimeSeriesView(name='planning time [ms]', origin='series/plan_time'),
                rrb.TimeSeriesView(name='RSS verdict (1 safe, 0 unsafe)', origin='series/rss'),
                rrb.TextLogView(name='decisions', origin='decision'),
            ),
            column_shares=[3, 1]),
        rrb.TimePanel(timeline=TIMELINE, play_state=rrb.components.PlayState.Following,
                      state='collapsed'),
        collapse_panels=True)


def set_time(rec, t_s: float) -> None:
    """Put what follows at simulation time t_s [s]."""
    rec.set_time(TIMELINE, duration=float(t_s))


def _triangles(polygon: np.ndarray) -> np.ndarray:
    """Triangles [T, 3, 2] filling a simple polygon [K, 2] (constrained Delaunay)."""
    import shapely

    tris = shapely.constrained_delaunay_triangles(shapely.Polygon(polygon))
    return np.array([np.asarray(t.exterior.coords)[:3] for t in tris.geoms]).reshape(-1, 3, 2)


def log_map(rec, centerlines: dict[str, np.ndarray], widths_m: dict[str, float]) -> None:
    """Lane centrelines [K, 2] and edges (at half the lane's width [m] either side), by lane
    id, as static data."""
    import rerun as rr

    from padai.world.road import Polyline

    ids = list(centerlines)
    rec.log('world/map/centerlines', rr.LineStrips3D(
        [_lift(centerlines[i], Z_MAP) for i in ids], radii=0.08, colors=_rgba('#999999'),
        labels=ids, show_labels=False), static=True)
    edges = []
    for i in ids:
        path = Polyline(centerlines[i])
        edges += [_lift(path.position(path.s, side * 0.5 * widths_m[i]), Z_MAP)
                  for side in (-1.0, 1.0)]
    rec.log('world/map/edges', rr.LineStrips3D(edges, radii=0.12, colors=_rgba('#555555')),
            static=True)


def log_buildings(rec, buildings: Sequence[np.ndarray]) -> None:
    """Building polygons [B][K, 2], filled, as static data."""
    import rerun as rr

    tris = [_triangles(np.asarray(b)) for b in buildings]
    tris = np.concatenate(tris) if tris else np.zeros((0, 3, 2))
    rec.log('world/buildings', rr.Mesh3D(vertex_positions=_lift(tris.reshape(-1, 2), Z_BUILDING),
                                         albedo_factor=_rgba('#8c6d46')), static=True)


def log_static_scene(rec, road: RoadMap, buildings: Sequence[np.ndarray]) -> None:
    """The map of a core `RoadMap` and the buildings, as static data."""
    lanes = road.lanes.values()
    log_map(rec, {lane.lane_id: lane.path.xy for lane in lanes},
            {lane.lane_id: lane.width_m for lane in lanes})
    log_buildings(rec, buildings)


def _boxes(states: np.ndarray, colour: str, labels: list[str], fill_mode):
    """Boxes3D of footprints [N, 6] (x, y, yaw, v, length, width)."""
    import rerun as rr

    s = np.asarray(states, dtype=np.float64).reshape(-1, 6)
    half_yaw = 0.5 * s[:, 2]
    quats = np.stack([np.zeros_like(half_yaw), np.zeros_like(half_yaw), np.sin(half_yaw),
                      np.cos(half_yaw)], axis=1)  # [N, 4] xyzw about +z
    centers = np.stack([s[:, 0], s[:, 1], np.full(len(s), 0.5 * BOX_HEIGHT_M)], axis=1)
    half = np.stack([0.5 * s[:, 4], 0.5 * s[:, 5], np.full(len(s), 0.5 * BOX_HEIGHT_M)], axis=1)
    return rr.Boxes3D(centers=centers, half_sizes=half, quaternions=quats,
                      colors=_rgba(colour), labels=labels, fill_mode=fill_mode, radii=0.1)


def log_ego(rec, ego: EgoState, length_m: float, width_m: float) -> None:
    """The ego's footprint and its speed series."""
    import rerun as rr

    state = np.array([[ego.x_m, ego.y_m, ego.yaw_rad, ego.v_mps, length_m, width_m]])
    rec.log('world/ego', _boxes(state, EGO, ['ego'], rr.components.FillMode.Solid))
    rec.log('series/speed/ego', rr.Scalars(ego.v_mps))


def log_agents(rec, ids: np.ndarray, states: np.ndarray, observed: np.ndarray) -> None:
    """Ground-truth agents ids [N], states [N, 6] (x, y, yaw, v, length, width): those the
    ego observes now (`observed` [N] bool) solid green, the hidden ones red wireframes."""
    import rerun as rr

    ids = np.asarray(ids).reshape(-1)
    states = np.asarray(states, dtype=np.float64).reshape(-1, 6)
    seen = np.asarray(observed, dtype=bool).reshape(-1)
    rec.log('world/agents/observed', _boxes(states[seen], SEEN, [str(i) for i in ids[seen]],
                                            rr.components.FillMode.Solid))
    rec.log('world/agents/hidden', _boxes(
        states[~seen], HIDDEN, [f'{i} hidden' for i in ids[~seen]],
        rr.components.FillMode.MajorWireframe))


def log_visible_region(rec, polygon: np.ndarray, sensor_xy: np.ndarray) -> None:
    """The visible region [K, 2] (counter-clockwise), filled and outlined.

    It is star-shaped around the sensor (ray casting), so a fan from `sensor_xy` fills it
    exactly and costs nothing beside a triangulation.
    """
    import rerun as rr

    poly = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    fan = np.stack([np.broadcast_to(sensor_xy, poly.shape), poly, np.roll(poly, -1, axis=0)],
                   axis=1) if len(poly) >= 3 else np.zeros((0, 3, 2))  # [K, 3, 2]
    rec.log('world/visibility/area', rr.Mesh3D(
        vertex_positions=_lift(fan.reshape(-1, 2), Z_VISIBLE),
        albedo_factor=_rgba(VISIBLE, 0.3)))
    ring = np.concatenate([poly, poly[:1]]) if len(poly) else poly
    rec.log('world/visibility/boundary', rr.LineStrips3D(
        [_lift(ring, Z_VISIBLE)], radii=0.1, colors=_rgba(VISIBLE)))


def log_predictions(rec, predictions: Sequence[Prediction]) -> None:
    """Predicted trajectories of the observed agents, labelled with their agent ids."""
    import rerun as rr

    rec.log('world/predictions', rr.LineStrips3D(
        [_lift(np.stack([p.x_m, p.y_m], axis=1), Z_LINES) for p in predictions], radii=0.12,
        colors=[_rgba(PREDICTED, 0.4 + 0.6 * p.probability) for p in predictions],
        labels=[str(p.agent_id) for p in predictions], show_labels=False))


def log_plan(rec, chosen: Trajectory | None,
             candidates: Sequence[tuple[Trajectory, bool]] | None = None) -> None:
    """The trajectory the ego follows, and (when given) the candidates the decision considered
    with whether each passed the safety check (grey: safe, red: unsafe)."""
    import rerun as rr

    strips = [] if chosen is None else [_lift(np.stack([chosen.x_m, chosen.y_m], axis=1),
                                              Z_LINES + 0.05)]
    rec.log('world/plan/chosen', rr.LineStrips3D(strips, radii=0.25, colors=_rgba(CHOSEN)))
    if candidates is not None:
        rec.log('world/plan/candidates', rr.LineStrips3D(
            [_lift(np.stack([c.x_m, c.y_m], axis=1), Z_LINES) for c, _ in candidates],
            radii=0.06, colors=[_rgba(CANDIDATE if safe else UNSAFE, 0.8)
                                for _, safe in candidates]))


def log_decision(rec, safe: bool | None, trigger: str = '', target_speed_mps: float | None = None,
                 compute_time_s: float | None = None, detail: str = '') -> None:
    """One decision: the RSS verdict (None: not checked) as a text line and a 1/0 series,
    the target speed [m/s] and the planning time [s] (shown in ms)."""
    import rerun as rr

    if safe is None:
        text, level = 'RSS not checked', 'DEBUG'
    else:
        text = 'RSS safe' if safe else 'RSS UNSAFE' + (f' ({trigger})' if trigger else '')
        level = 'INFO' if safe else 'WARN'
        rec.log('series/rss/safe', rr.Scalars(1.0 if safe else 0.0))
    rec.log('decision/rss', rr.TextLog(text + (f'; {detail}' if detail else ''), level=level))
    if target_speed_mps is not None and math.isfinite(target_speed_mps):
        rec.log('series/speed/target', rr.Scalars(float(target_speed_mps)))
    if compute_time_s is not None:
        rec.log('series/plan_time/ms', rr.Scalars(1e3 * float(compute_time_s)))


def log_text(rec, path: str, text: str, level: str = 'INFO') -> None:
    """One line of text (episode outcomes and the like) in the decision log."""
    import rerun as rr

    rec.log(path, rr.TextLog(text.strip(), level=level))


def log_series_styles(rec) -> None:
    """Names and colours of the scalar series (static)."""
    import rerun as rr

    for path, colour, name in (('series/speed/ego', EGO, 'ego speed'),
                               ('series/speed/target', CHOSEN, 'target speed'),
                               ('series/plan_time/ms', '#444444', 'planning time'),
                               ('series/rss/safe', SEEN, 'RSS safe')):
        rec.log(path, rr.SeriesLines(colors=_rgba(colour), names=name), static=True)


def read_rrd(path) -> dict[str, list]:
    """The recording in an .rrd file as {entity path: [pyarrow RecordBatch per chunk]}, for
    tests and checks (the paths start with '/')."""
    import rerun as rr

    out: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches: list, name: str) -> list:
    """One column of an entity's chunks ('sim_time', 'Boxes3D:labels', ...) as Python
    values, in row order within each chunk, chunks concatenated."""
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


# -- in-process episodes -------------------------------------------------------------------------
def log_world_step(rec, step, sensor_xy: np.ndarray, ego_size_m: tuple[float, float]) -> None:
    """A simulator `StepRecord` (ground truth): time, ego, observed/hidden agents, visible
    region; `ego_size_m` is (length, width)."""
    set_time(rec, step.t_s)
    log_ego(rec, step.ego, *ego_size_m)
    log_agents(rec, step.agent_ids, step.agent_states, step.observed)
    log_visible_region(rec, step.visible_region, sensor_xy)


class LoggingPlanner:
    """Wraps a planner: every plan call logs the world the simulator is in, the predictions of
    the observed agents (the planner's own predictor, or constant velocity for planners that
    keep theirs inside), the plan, and what the planner says it decided (`summarize`): its
    target, its RSS verdict (none for planners that do not check) and the candidates it
    considered (Pad-AI: the primitive the policy proposed, red when the mechanism refused or
    terminated it)."""

    def __init__(self, rec, sim, planner):
        from padai.prediction.predictor import ConstantVelocityPredictor

        self.rec, self.sim, self.inner = rec, sim, planner
        self.name = planner.name
        self.predictor = getattr(planner, 'predictor', None) or ConstantVelocityPredictor()

    def reset(self, scenario) -> None:
        self.inner.reset(scenario)

    def plan(self, obs) -> Trajectory:
        from padai.decision.primitives import SmpConfig
        from padai.planners.base import summarize

        t0 = time.perf_counter()
        traj = self.inner.plan(obs)
        plan_s = time.perf_counter() - t0
        rec, spec = self.rec, obs.scenario.ego
        log_world_step(rec, self.sim.record.steps[-1], obs.sensor_xy,
                       (spec.length_m, spec.width_m))
        log_predictions(rec, self.predictor.predict(obs.agents, obs.t_s, SmpConfig().horizon_s,
                                                    obs.scenario.dt_s, observation=obs))
        summary = summarize(self.inner, traj)
        log_plan(rec, traj, summary.candidates or None)
        log_decision(rec, summary.safe, summary.trigger, summary.target_speed_mps, plan_s,
                     detail=self.name)
        return traj


def log_episode(rec, sim, planner, mode: str | None = None, seed: int = 0,
                until_s: float | None = None):
    """Run one episode of `sim` with `planner` in process (`rollout.run_episode`, to its end
    or to sim time `until_s`) and log it to `rec`; returns its `EpisodeRecord`."""
    from padai.evaluation.rollout import run_episode

    log_static_scene(rec, sim.road, sim.buildings)
    log_series_styles(rec)
    record = run_episode(sim, LoggingPlanner(rec, sim, planner), mode, seed, until_s=until_s)
    spec = sim.scenario.ego
    log_world_step(rec, record.steps[-1], sim.sensor_xy(), (spec.length_m, spec.width_m))
    log_text(rec, 'decision/episode', f'{record.scenario} mode {record.mode} seed '
             f'{record.seed}: {record.outcome.name} {record.reason}')
    return record


def add_arguments(p) -> None:
    """The arguments of `padai rerun` on an argparse parser."""
    p.add_argument('--scenario', required=True, help='shipped name or path to a YAML file')
    p.add_argument('--mode', default=None, help='mode (default: drawn from the seed)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--planner', default='constant_speed')
    p.add_argument('--checkpoint', default=None, help='learned weights (planner padai)')
    p.add_argument('--until', type=float, default=None, help='stop at this sim time [s]')
    p.add_argument('--focus', type=float, nargs=2, metavar=('X', 'Y'), default=None,
                   help='keep the camera above this point [m] (default: follow the ego)')
    p.add_argument('--height', type=float, default=90.0, help='camera height [m]')
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument('--save', metavar='PATH', help='write an .rrd file')
    out.add_argument('--spawn', action='store_true', help='a live viewer on 127.0.0.1')
    out.add_argument('--connect', metavar='URL', help='a running viewer (rerun+http://...)')


def cmd_rerun(args) -> int:
    """`padai rerun`: log one in-process episode to a viewer or an .rrd file."""
    if args.save:
        sink = RerunSink('save', path=args.save)
    elif args.connect:
        sink = RerunSink('connect', connect_url=args.connect)
    else:
        sink = RerunSink('spawn')
    from padai.planners import make_planner
    from padai.sim.simulator import Simulator
    from padai.world.scenario import load_scenario

    sim = Simulator(load_scenario(args.scenario))
    planner = make_planner(args.planner, args.checkpoint)
    rec, _ = open_recording(sink, blueprint(sim.road, args.focus, args.height,
                                            follow_ego=args.focus is None))
    record = log_episode(rec, sim, planner, args.mode, args.seed, args.until)
    rec.flush()
    rec.disconnect()
    print(f'{record.scenario} {record.mode} seed {record.seed}: {record.outcome.name} after '
          f'{record.steps[-1].t_s:.1f} s' + (f'; wrote {sink.path}' if args.save else ''))
    return 0
