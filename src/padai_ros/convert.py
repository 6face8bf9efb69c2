"""Message <-> core conversions, and the checks that turn a malformed message into a clear error.

Every `*_from_msg` raises `BadMessage` naming the field and what was expected; nodes catch it,
log a warning and drop the message (see `padai_ros.node.guarded`).

Exactness: the lockstep run must reach the decisions the in-process run reaches, so the
conversions lose nothing they can keep. Floats travel as float64. Times travel as integer
nanoseconds, which is exact for the simulator's clock (a multiple of 0.1 s rounded to 1e-9,
see `Simulator.step`). Headings travel as quaternions: `yaw_quaternion` nudges the quaternion
by at most one unit in the last place so that `quaternion_yaw` gives back the very same float
(a property test checks it); a heading outside [-pi, pi] comes back wrapped, a subnormal
one (below 1e-300 rad) as 0.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Odometry, Path
from visualization_msgs.msg import Marker, MarkerArray

from padai.decision.trajectory import stopping_trajectory, Trajectory
from padai.perception.sensor import WorldAgents
from padai.prediction.predictor import Prediction
from padai.types import EgoState, ObservedAgent, Outcome
from padai.world.road import RoadMap
from padai_msgs import msg as pm

CLASS_CODES = {'car': pm.AgentState.CAR, 'truck': pm.AgentState.TRUCK}
CLASS_NAMES = {code: name for name, code in CLASS_CODES.items()}
OUTCOME_CODES = {Outcome.RUNNING: pm.EpisodeStatus.RUNNING,
                 Outcome.SUCCESS: pm.EpisodeStatus.SUCCESS,
                 Outcome.COLLISION: pm.EpisodeStatus.COLLISION,
                 Outcome.TIMEOUT: pm.EpisodeStatus.TIMEOUT,
                 Outcome.OFFROAD: pm.EpisodeStatus.OFFROAD}
OUTCOMES = {code: outcome for outcome, code in OUTCOME_CODES.items()}


class BadMessage(ValueError):
    """A message a node cannot use; the text names the field and what was expected."""


# -- time and heading ------------------------------------------------------------------------

def sec_nanosec(t_s: float) -> tuple[int, int]:
    """A time [s] rounded to integer nanoseconds, as a ROS time's (sec, nanosec)."""
    return divmod(int(round(t_s * 1e9)), 1_000_000_000)


def stamp(t_s: float) -> Time:
    """Simulation time [s] as a ROS time (integer nanoseconds)."""
    sec, nanosec = sec_nanosec(t_s)
    return Time(sec=sec, nanosec=nanosec)


def nanoseconds(t: Time | Duration) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def seconds(t: Time | Duration) -> float:
    """A ROS time or duration in seconds; exact for times made by `stamp`."""
    return nanoseconds(t) / 1e9


def quaternion_yaw(q: Quaternion) -> float:
    """The heading [rad] of a rotation about z (x and y components are ignored)."""
    return 2.0 * math.atan2(q.z, q.w)


def _yaw_zw(yaw: float) -> tuple[float, float]:
    """The z and w of a rotation about z by `yaw`, z nudged by at most one unit in the last
    place so that `2 atan2(z, w)` gives back `yaw` exactly."""
    z, w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    if 2.0 * math.atan2(z, w) != yaw:
        for nudged in (math.nextafter(z, math.inf), math.nextafter(z, -math.inf)):
            if 2.0 * math.atan2(nudged, w) == yaw:
                return nudged, w
    return z, w


def yaw_quaternion(yaw: float) -> Quaternion:
    """A rotation about z by `yaw`, chosen so that `quaternion_yaw` returns `yaw` exactly."""
    z, w = _yaw_zw(yaw)
    return Quaternion(x=0.0, y=0.0, z=z, w=w)


def _set_pose(p: Pose, x: float, y: float, yaw: float) -> None:
    """Write (x, y, yaw) into a message's own Pose (z = 0, a rotation about z)."""
    p.position.x, p.position.y = float(x), float(y)
    p.orientation.z, p.orientation.w = _yaw_zw(float(yaw))


def pose(x: float, y: float, yaw: float) -> Pose:
    p = Pose()
    _set_pose(p, x, y, yaw)
    return p


def _set_stamp(t: Time | Duration, t_s: float) -> None:
    t.sec, t.nanosec = sec_nanosec(t_s)


def _doubles(values) -> array.array:
    """A float64[] field's value from a 1-D sequence of floats, in one copy."""
    return array.array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


def _floats(values) -> np.ndarray:
    """A float64[] field's value as a numpy array of its own (a sender may have set a list)."""
    return np.array(values, dtype=float).reshape(-1)


def _finite(field: str, *values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise BadMessage(f'{field}: expected finite numbers, got {values}')


def _pose_xy_yaw(p: Pose, field: str) -> tuple[float, float, float]:
    return _xy_yaw(p.position.x, p.position.y, p.orientation.z, p.orientation.w, field)


def _xy_yaw(x: float, y: float, qz: float, qw: float, field: str) -> tuple[float, float, float]:
    """(x, y, yaw) of a pose given as its position and the z, w of its rotation about z,
    checked: finite numbers and a rotation (BadMessage naming `field`)."""
    _finite(field, x, y, qz, qw)
    if qz == 0.0 and qw == 0.0:
        raise BadMessage(f'{field}.orientation: expected a rotation, got a zero quaternion')
    return x, y, 2.0 * math.atan2(qz, qw)  # quaternion_yaw's formula


# -- ego and ground truth --------------------------------------------------------------------

def ego_state_msg(ego: EgoState, length_m: float, width_m: float,
                  frame_id: str = 'map') -> pm.EgoState:
    m = pm.EgoState()
    m.header.stamp, m.header.frame_id = stamp(ego.t_s), frame_id
    m.pose = pose(ego.x_m, ego.y_m, ego.yaw_rad)
    m.speed_mps, m.acceleration_mps2 = float(ego.v_mps), float(ego.a_mps2)
    m.route_s_m, m.route_d_m = float(ego.s_m), float(ego.d_m)
    m.length_m, m.width_m = float(length_m), float(width_m)
    return m


def ego_state_from_msg(m: pm.EgoState) -> EgoState:
    x, y, yaw = _pose_xy_yaw(m.pose, 'pose')
    _finite('speed_mps/acceleration_mps2/route_s_m/route_d_m', m.speed_mps,
            m.acceleration_mps2, m.route_s_m, m.route_d_m)
    return EgoState(seconds(m.header.stamp), x, y, yaw, m.speed_mps, m.acceleration_mps2,
                    m.route_s_m, m.route_d_m)


def _agent_state(agent_id: int, cls: str, st: np.ndarray, accel: float) -> pm.AgentState:
    a = pm.AgentState()
    a.id, a.agent_class = int(agent_id), CLASS_CODES[cls]
    a.pose = pose(st[0], st[1], st[2])
    a.speed_mps, a.acceleration_mps2 = float(st[3]), float(accel)
    a.length_m, a.width_m = float(st[4]), float(st[5])
    return a


def _agent_row(a: pm.AgentState, field: str) -> list[float]:
    if a.agent_class not in CLASS_NAMES:
        raise BadMessage(f'{field}.agent_class: expected one of {sorted(CLASS_NAMES)}, got '
                         f'{a.agent_class}')
    x, y, yaw = _pose_xy_yaw(a.pose, f'{field}.pose')
    _finite(f'{field} speed/size', a.speed_mps, a.acceleration_mps2, a.length_m, a.width_m)
    if a.length_m <= 0.0 or a.width_m <= 0.0:
        raise BadMessage(f'{field}: expected a positive length_m and width_m, got '
                         f'{a.length_m}, {a.width_m}')
    return [x, y, yaw, a.speed_mps, a.length_m, a.width_m]


def agents_msg(t_s: float, world: WorldAgents, frame_id: str = 'map') -> pm.AgentArray:
    m = pm.AgentArray()
    m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
    m.agents = [_agent_state(i, c, st, a) for i, c, st, a in
                zip(world.ids.tolist(), world.classes, world.states, world.accel.tolist())]
    return m


def agents_from_msg(m: pm.AgentArray, footprints: dict[int, np.ndarray]) -> WorldAgents:
    """The ground truth of an AgentArray; `footprints` by agent id (the dynamic occluders of
    the same step, see `occluders_from_msg`)."""
    if not m.agents:
        return WorldAgents.empty()
    rows = [_agent_row(a, f'agents[{k}]') for k, a in enumerate(m.agents)]
    ids = [a.id for a in m.agents]
    missing = [i for i in ids if i not in footprints]
    if missing:
        raise BadMessage(f'agents: no dynamic occluder (footprint) for agent ids {missing}')
    return WorldAgents(np.array(ids, dtype=np.int64),
                       tuple(CLASS_NAMES[a.agent_class] for a in m.agents), np.array(rows),
                       np.array([a.acceleration_mps2 for a in m.agents], dtype=float),
                       np.stack([footprints[i] for i in ids]))


def occluders_msg(t_s: float, polygons: Sequence[np.ndarray], ids: Sequence[int], kind: int,
                  frame_id: str = 'map') -> pm.OccluderArray:
    m = pm.OccluderArray()
    m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
    for i, poly in zip(ids, polygons):
        o = pm.Occluder(id=int(i), kind=kind)
        o.polygon = [Point(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(poly)]
        m.occluders.append(o)
    return m


def occluders_from_msg(m: pm.OccluderArray) -> dict[int, np.ndarray]:
    """Polygons [K, 2] by occluder id."""
    out = {}
    for k, o in enumerate(m.occluders):
        poly = np.array([[p.x, p.y] for p in o.polygon], dtype=float).reshape(-1, 2)
        if len(poly) < 3:
            raise BadMessage(f'occluders[{k}].polygon: expected at least 3 points, got '
                             f'{len(poly)}')
        if not np.isfinite(poly).all():
            raise BadMessage(f'occluders[{k}].polygon: expected finite coordinates')
        out[int(o.id)] = poly
    return out


def lane_map_msg(road: RoadMap, frame_id: str = 'map') -> pm.LaneMap:
    m = pm.LaneMap()
    m.header.frame_id = frame_id
    for lane in road.lanes.values():
        ln = pm.Lane(id=lane.lane_id, width_m=float(lane.width_m),
                     speed_limit_mps=float(lane.speed_limit_mps),
                     successors=list(lane.successors))
        ln.centerline = [Point(x=float(x), y=float(y), z=0.0) for x, y in lane.path.xy]
        m.lanes.append(ln)
    m.ego_route = list(road.ego_route)
    return m


def lane_map_from_msg(m: pm.LaneMap) -> dict[str, np.ndarray]:
    """Lane centerlines [K, 2] by lane id (for drawing; planners use the scenario's map)."""
    out = {}
    for k, ln in enumerate(m.lanes):
        xy = np.array([[p.x, p.y] for p in ln.centerline], dtype=float).reshape(-1, 2)
        if len(xy) < 2 or not np.isfinite(xy).all():
            raise BadMessage(f'lanes[{k}].centerline: expected at least 2 finite points')
        out[ln.id] = xy
    return out


# -- perception ------------------------------------------------------------------------------

def visible_region_msg(t_s: float, origin: np.ndarray, range_m: float, polygon: np.ndarray,
                       frame_id: str = 'map') -> pm.VisibleRegion:
    m = pm.VisibleRegion()
    m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
    m.sensor_origin = Point(x=float(origin[0]), y=float(origin[1]), z=0.0)
    m.range_m = float(range_m)
    polygon = np.asarray(polygon, dtype=float).reshape(-1, 2)
    m.polygon_x_m, m.polygon_y_m = _doubles(polygon[:, 0]), _doubles(polygon[:, 1])
    return m


def visible_region_from_msg(m: pm.VisibleRegion) -> tuple[np.ndarray, float, np.ndarray]:
    """(sensor origin [2], range [m], polygon [K, 2])."""
    origin = np.array([m.sensor_origin.x, m.sensor_origin.y])
    xs, ys = _floats(m.polygon_x_m), _floats(m.polygon_y_m)
    if len(xs) != len(ys):
        raise BadMessage(f'polygon_x_m/polygon_y_m: expected arrays of one length, got '
                         f'{len(xs)} and {len(ys)}')
    if len(xs) < 3:
        raise BadMessage(f'polygon: expected at least 3 points, got {len(xs)}')
    poly = np.stack([xs, ys], axis=1)
    if not (np.isfinite(poly).all() and np.isfinite(origin).all()):
        raise BadMessage('polygon/sensor_origin: expected finite coordinates')
    return origin, float(m.range_m), poly


# ObservedAgent's history arrays, in the order of the columns of `ObservedAgent.history`.
HISTORY_FIELDS = ('history_time_s', 'history_x_m', 'history_y_m', 'history_speed_mps',
                  'history_yaw_rad')


def observed_agents_msg(t_s: float, agents: Sequence[ObservedAgent],
                        frame_id: str = 'map') -> pm.ObservedAgentArray:
    m = pm.ObservedAgentArray()
    m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
    for a in agents:
        o = pm.ObservedAgent()
        o.state = _agent_state(a.agent_id, a.agent_class, np.array(
            [a.x_m, a.y_m, a.yaw_rad, a.v_mps, a.length_m, a.width_m]), a.a_mps2)
        history = np.asarray(a.history, dtype=float).reshape(-1, len(HISTORY_FIELDS))
        for name, column in zip(HISTORY_FIELDS, history.T):
            setattr(o, name, _doubles(column))
        o.time_since_seen_s = float(a.time_since_seen_s)
        m.agents.append(o)
    return m


def _columns(holder, names: Sequence[str], field: str, least: int) -> list[np.ndarray]:
    """Parallel float64[] fields `names` of `holder`: finite, of one length, at least `least`
    entries, the first of them (a time) strictly increasing."""
    cols = [_floats(getattr(holder, name)) for name in names]
    lengths = [len(c) for c in cols]
    if len(set(lengths)) != 1 or lengths[0] < least:
        raise BadMessage(f'{field}.{"/".join(names)}: expected arrays of one length (at least '
                         f'{least}), got lengths {lengths}')
    if not all(np.isfinite(c).all() for c in cols):
        raise BadMessage(f'{field}.{"/".join(names)}: expected finite numbers')
    if (np.diff(cols[0]) <= 0.0).any():
        raise BadMessage(f'{field}.{names[0]}: expected strictly increasing times (oldest '
                         f'first)')
    return cols


def observed_agents_from_msg(m: pm.ObservedAgentArray) -> tuple[ObservedAgent, ...]:
    out = []
    for k, o in enumerate(m.agents):
        field = f'agents[{k}]'
        row = _agent_row(o.state, f'{field}.state')
        history = np.stack(_columns(o, HISTORY_FIELDS, field, 1), axis=1)
        _finite(f'{field}.time_since_seen_s', o.time_since_seen_s)
        out.append(ObservedAgent(int(o.state.id), CLASS_NAMES[o.state.agent_class], row[0],
                                 row[1], row[2], row[3], float(o.state.acceleration_mps2),
                                 row[4], row[5], history, float(o.time_since_seen_s)))
    return tuple(out)


# PredictedTrajectory's arrays, in the order of `Prediction`'s arguments.
PREDICTION_FIELDS = ('t_s', 'x_m', 'y_m', 'yaw_rad', 'speed_mps')


def predictions_msg(t_s: float, predictions: Sequence[Prediction],
                    frame_id: str = 'map') -> pm.PredictionArray:
    m = pm.PredictionArray()
    m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
    for p in predictions:
        pt = pm.PredictedTrajectory(agent_id=int(p.agent_id), probability=float(p.probability))
        for name, values in zip(PREDICTION_FIELDS, (p.t_s, p.x_m, p.y_m, p.yaw_rad, p.v_mps)):
            setattr(pt, name, _doubles(values))
        m.predictions.append(pt)
    return m


def predictions_from_msg(m: pm.PredictionArray,
                         sizes: dict[int, tuple[float, float]]) -> list[Prediction]:
    """Predictions of a PredictionArray; `sizes` (length, width) by agent id come from the
    observed agents of the same step."""
    out = []
    for k, p in enumerate(m.predictions):
        if p.agent_id not in sizes:
            raise BadMessage(f'predictions[{k}].agent_id: {p.agent_id} is not an observed agent')
        t, x, y, yaw, v = _columns(p, PREDICTION_FIELDS, f'predictions[{k}]', 2)
        out.append(Prediction(int(p.agent_id), t, x, y, yaw, v, *sizes[p.agent_id],
                              probability=float(p.probability)))
    return out


# -- trajectories ----------------------------------------------------------------------------

def _points(tau: np.ndarray, x, y, yaw, v, a) -> list[pm.TrajectoryPoint]:
    pts = []
    for tau_k, x_k, y_k, yaw_k, v_k, a_k in zip(np.asarray(tau).tolist(), np.asarray(x).tolist(),
                                                np.asarray(y).tolist(), np.asarray(yaw).tolist(),
                                                np.asarray(v).tolist(), np.asarray(a).tolist()):
        pt = pm.TrajectoryPoint()
        _set_stamp(pt.time_from_start, tau_k)
        _set_pose(pt.pose, x_k, y_k, yaw_k)
        pt.longitudinal_velocity_mps, pt.acceleration_mps2 = v_k, a_k
        pts.append(pt)
    return pts


def _arrays(points, field: str, t0: float) -> tuple[np.ndarray, ...]:
    return point_arrays([(nanoseconds(pt.time_from_start), pt.pose.position.x,
                          pt.pose.position.y, pt.pose.orientation.z, pt.pose.orientation.w,
                          pt.longitudinal_velocity_mps, pt.acceleration_mps2)
                         for pt in points], field, t0)


def point_arrays(points: list[tuple], field: str, t0: float) -> tuple[np.ndarray, ...]:
    """A trajectory's arrays (t, x, y, yaw, v, a) from its points as plain numbers (time from
    start [ns], x, y, orientation z and w, velocity, acceleration), checked: at least two
    points, finite numbers, a rotation, strictly increasing times (BadMessage naming the
    field). One check for the message's points and for `cdr.trajectory_from_cdr`'s."""
    if len(points) < 2:
        raise BadMessage(f'{field}: expected at least 2 points, got {len(points)}')
    rows = []
    for k, (ns, x, y, qz, qw, v, a) in enumerate(points):
        x, y, yaw = _xy_yaw(x, y, qz, qw, f'{field}[{k}].pose')
        _finite(f'{field}[{k}] velocity/acceleration', v, a)
        rows.append((ns, x, y, yaw, v, a))
    arr = np.array(rows, dtype=float)
    ns = np.array([r[0] for r in rows], dtype=np.int64)
    if (np.diff(ns) <= 0).any():
        raise BadMessage(f'{field}: expected strictly increasing time_from_start')
    t = (nanoseconds(stamp(t0)) + ns) / 1e9
    return t, arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], arr[:, 5]


def trajectory_msg(traj: Trajectory, t_s: float, frame_id: str = 'map') -> pm.Trajectory:
    """A trajectory stamped `t_s` (the step it answers); points timed from there."""
    m = pm.Trajectory()
    m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
    m.points = _points(traj.t_s - t_s, traj.x_m, traj.y_m, traj.yaw_rad, traj.v_mps,
                       traj.a_mps2)
    return m


def trajectory_from_msg(m: pm.Trajectory) -> Trajectory:
    return Trajectory(*_arrays(m.points, 'points', seconds(m.header.stamp)))


def path_msg(traj: Trajectory, t_s: float, frame_id: str = 'map') -> Path:
    """The trajectory as a nav_msgs/Path whose poses carry their own (absolute) stamps."""
    m = Path()
    m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
    for t, x, y, yaw in zip(traj.t_s.tolist(), traj.x_m.tolist(), traj.y_m.tolist(),
                            traj.yaw_rad.tolist()):
        ps = PoseStamped()
        _set_stamp(ps.header.stamp, t)
        ps.header.frame_id = frame_id
        _set_pose(ps.pose, x, y, yaw)
        m.poses.append(ps)
    return m


def trajectory_from_path(m: Path) -> Trajectory:
    """A nav_msgs/Path with per-pose stamps (absolute time) as a trajectory: speed from the
    distance between consecutive poses over their time step (the last repeats the one before),
    acceleration from the speeds."""
    n = len(m.poses)
    if n < 2:
        raise BadMessage(f'poses: expected at least 2 stamped poses, got {n}')
    ns = np.array([nanoseconds(p.header.stamp) for p in m.poses], dtype=np.int64)
    if (np.diff(ns) <= 0).any():
        raise BadMessage('poses[].header.stamp: expected strictly increasing stamps (each pose '
                         'stamped with the time the ego should be there)')
    xyz = np.array([_pose_xy_yaw(p.pose, f'poses[{k}].pose') for k, p in enumerate(m.poses)])
    t = ns / 1e9
    dt = np.diff(t)
    v_seg = np.hypot(np.diff(xyz[:, 0]), np.diff(xyz[:, 1])) / dt
    v = np.append(v_seg, v_seg[-1])
    a = np.append(np.diff(v) / dt, 0.0)
    return Trajectory(t, xyz[:, 0], xyz[:, 1], xyz[:, 2], v, a)


AUTOWARE_TRAJECTORY_TYPE = 'autoware_planning_msgs/msg/Trajectory'


def autoware_trajectory_class(required: bool = False) -> type | None:
    """Autoware's Trajectory message class, imported only now; None when its package is not
    importable, or ValueError naming what to source if `required`. Its points have the field
    names of `padai_msgs/TrajectoryPoint` (float32 scalars), so `trajectory_from_msg` reads it."""
    try:
        from autoware_planning_msgs.msg import Trajectory as AutowareTrajectory
    except ImportError as err:
        if required:
            raise ValueError(f'{AUTOWARE_TRAJECTORY_TYPE} is not importable ({err}); source '
                             'the workspace that builds autoware_planning_msgs') from None
        return None
    return AutowareTrajectory


def odometry_msg(ego: EgoState, yaw_rate_rps: float, frame_id: str = 'map',
                 child_frame_id: str = 'base_link') -> Odometry:
    """The ego state as nav_msgs/Odometry: pose in `frame_id`, twist in the ego's frame
    (forward speed, yaw rate); covariances unknown (zero)."""
    m = Odometry(child_frame_id=child_frame_id)
    m.header.stamp, m.header.frame_id = stamp(ego.t_s), frame_id
    m.pose.pose = pose(ego.x_m, ego.y_m, ego.yaw_rad)
    m.twist.twist.linear.x, m.twist.twist.angular.z = float(ego.v_mps), float(yaw_rate_rps)
    return m


def stop_trajectory(ego: EgoState, decel_mps2: float, dt_s: float = 0.1,
                    horizon_s: float = 3.0) -> Trajectory:
    """Braking along the current heading at `decel_mps2` to a stop (then standing)."""
    c, s = math.cos(ego.yaw_rad), math.sin(ego.yaw_rad)

    def ahead(tau: np.ndarray, dist: np.ndarray, v: np.ndarray):
        return ego.x_m + c * dist, ego.y_m + s * dist, np.full_like(tau, ego.yaw_rad)

    return stopping_trajectory(ego.t_s, ego.v_mps, decel_mps2, ahead, 0.0, horizon_s, dt_s)


def line_strips(t_s: float, strips: Sequence[tuple[str, Sequence, tuple[float, float, float]]],
                frame_id: str = 'map') -> MarkerArray:
    """Line-strip markers for RViz, one per (namespace, points (x, y), colour (r, g, b))."""
    out = MarkerArray()
    for k, (ns, pts, (r, g, b)) in enumerate(strips):
        m = Marker(ns=ns, id=k, type=Marker.LINE_STRIP, action=Marker.ADD)
        m.header.stamp, m.header.frame_id = stamp(t_s), frame_id
        m.pose.orientation.w = 1.0
        m.scale.x = 0.2
        m.color.r, m.color.g, m.color.b, m.color.a = r, g, b, 1.0
        m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in pts]
        out.markers.append(m)
    return out
