"""Scenario files: typed, validated descriptions of the paper's occlusion scenarios.

A scenario is data (YAML under `padai/world/scenarios/`); this module turns a file into frozen
dataclasses or fails with one line naming the file, the key and what was expected. Besides
each value's type and range it checks what the simulator takes for granted: coordinates within
+-COORD_LIMIT_M, centrelines without repeated points, convex buildings with unique integer ids,
routes through successive lanes, and arc lengths (starts, goal, meeting points, stop lines) on
their routes, the ego starting before its goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from padai.config import ConfigError, load_yaml, quote, read_each, Reader
from padai.world.geometry import convexity_problem, fillet

SCENARIO_DIR = Path(__file__).parent / 'scenarios'
# [m] bound on every coordinate: the road resamples its lanes every metre, so a lane this far
# out still takes megabytes, not gigabytes (and its length stays a float).
COORD_LIMIT_M = 1e5
MIN_STEP_M = 1e-3  # [m] consecutive centreline points closer than this are one point repeated
AGENT_CLASSES = ('car', 'truck')
TIMINGS = ('reset', 'trigger')

Range = tuple[float, float]


def sample(rng: np.random.Generator, r: Range) -> float:
    """Uniform draw from a range; always consumes one draw so streams stay aligned."""
    u = rng.random()
    return float(r[0] + (r[1] - r[0]) * u)


@dataclass(frozen=True)
class LaneSpec:
    lane_id: str
    centerline: tuple[tuple[float, float], ...]
    width_m: float
    speed_limit_mps: float
    successors: tuple[str, ...]
    fillet_m: float  # radius used to round the centreline's corners [m]


@dataclass(frozen=True)
class BuildingSpec:
    building_id: int
    polygon: tuple[tuple[float, float], ...]  # convex, vertices in order either way round


@dataclass(frozen=True)
class SensorSpec:
    range_m: float  # sensor range [m]
    mount_x_m: float  # sensor position ahead of the ego's centre [m]


@dataclass(frozen=True)
class VehicleLimits:
    accel_max_mps2: float
    brake_max_mps2: float
    curvature_max_1pm: float
    fallback_decel_mps2: float  # deceleration when a trajectory is refused [m/s^2]


@dataclass(frozen=True)
class EgoSpec:
    route: tuple[str, ...]
    start_s_m: Range  # start along the route [m]
    start_speed_mps: Range
    goal_s_m: float  # reaching this arc length along the route is success [m]
    length_m: float
    width_m: float
    lateral_offset_range_m: Range  # usable lateral offsets from the route centre [m]
    limits: VehicleLimits


@dataclass(frozen=True)
class IdmSpec:
    accel_mps2: float = 1.5
    decel_mps2: float = 3.0  # comfortable deceleration b [m/s^2]
    brake_max_mps2: float = 8.0  # physical limit on IDM's deceleration [m/s^2]
    time_headway_s: float = 1.5
    min_gap_m: float = 2.0
    delta: float = 4.0


@dataclass(frozen=True)
class ArrivalSpec:
    """Timing of a hidden agent relative to the ego.

    The agent is placed so that, at its desired speed, it reaches the point `at_s_m` of its
    route (default: where its route crosses the ego route) `offset_s` after the ego would reach
    the same place. Offset 0 is a head-on meeting. When the ego "would reach" it depends on the
    scenario's `timing`:

    - `reset` (benchmark v1): at the episode's start, driving at its start speed;
    - `trigger` (benchmark v2): at the trigger, the first step at which the ego's centre is
      within `trigger_within_m` (drawn from the range at reset) of that place along its route,
      keeping its speed of that moment. Until the trigger the agent does not exist; at the
      trigger it starts where its timing puts it, or, where that point is in the ego's view,
      at the nearest point behind it on its route that is hidden (the episode record then
      names it `untimed`).
    """

    at_s_m: float | None
    offset_s: Range
    trigger_within_m: Range | None = None


@dataclass(frozen=True)
class AgentSpec:
    name: str
    agent_class: str
    route: tuple[str, ...]
    length_m: float
    width_m: float
    desired_speed_mps: Range
    start_s_m: Range | None  # where it starts along its route, or None with `arrival`
    arrival: ArrivalSpec | None
    yielding: bool  # waits at its stop line while the ego is about to cross
    reactive: bool  # False: keeps its speed profile whatever the ego does (a scripted actor)
    stop_line_s_m: float | None  # along its route; required when yielding
    gap_acceptance_s: float  # a yielding agent goes when the ego is this far away in time
    idm: IdmSpec


@dataclass(frozen=True)
class ModeSpec:
    name: str
    description: str
    agents: tuple[AgentSpec, ...]


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    file: str
    timing: str  # how hidden agents are timed: 'reset' (v1) or 'trigger' (v2), `ArrivalSpec`
    dt_s: float
    timeout_s: float
    sensor: SensorSpec
    lanes: tuple[LaneSpec, ...]
    buildings: tuple[BuildingSpec, ...]
    junctions: tuple[tuple[tuple[float, float], ...], ...]  # extra drivable polygons
    ego: EgoSpec
    agents: tuple[AgentSpec, ...]  # present in every mode
    modes: dict[str, ModeSpec] = field(hash=False)

    @property
    def mode_names(self) -> tuple[str, ...]:
        return tuple(self.modes)


def _lane(r: Reader) -> LaneSpec:
    centerline = r.points('centerline', limit_m=COORD_LIMIT_M)
    steps = np.linalg.norm(np.diff(np.array(centerline), axis=0), axis=1)  # [N-1] [m]
    repeated = np.flatnonzero(steps < MIN_STEP_M) + 1
    if repeated.size:
        i = repeated[0]
        r.fail(f'{r.key("centerline")}[{i}]', f'a point at least {MIN_STEP_M} m from the one '
               f'before, {list(centerline[i - 1])}', list(centerline[i]))
    return LaneSpec(
        lane_id=r.string('id'),
        centerline=centerline,
        width_m=r.number('width_m', lo=1.0, hi=10.0),
        speed_limit_mps=r.number('speed_limit_mps', lo=0.1, hi=50.0),
        successors=r.strings('successors', []),
        fillet_m=r.number('fillet_m', 0.0, lo=0.0, hi=100.0))


def _building(r: Reader) -> BuildingSpec:
    polygon = r.points('polygon', min_count=3, limit_m=COORD_LIMIT_M)
    problem = convexity_problem(np.array(polygon))
    if problem is not None:
        raise ConfigError(f'{r.file}: {r.key("polygon")}: expected a convex polygon with its '
                          f'vertices in order, got {quote(r.raw("polygon"))}: {problem}')
    return BuildingSpec(building_id=r.integer('id', lo=0, hi=2**31), polygon=polygon)


def _idm(r: Reader) -> IdmSpec:
    d = IdmSpec()
    return IdmSpec(accel_mps2=r.number('accel_mps2', d.accel_mps2, lo=0.1, hi=10.0),
                   decel_mps2=r.number('decel_mps2', d.decel_mps2, lo=0.1, hi=10.0),
                   brake_max_mps2=r.number('brake_max_mps2', d.brake_max_mps2, lo=0.1, hi=15.0),
                   time_headway_s=r.number('time_headway_s', d.time_headway_s, lo=0.0, hi=10.0),
                   min_gap_m=r.number('min_gap_m', d.min_gap_m, lo=0.0, hi=50.0),
                   delta=r.number('delta', d.delta, lo=1.0, hi=10.0))


def _agent(r: Reader) -> AgentSpec:
    start = r.raw('start_s_m', None)
    arrival = None
    if 'arrival' in r.data:
        a = r.child('arrival')
        at = a.raw('at_s_m', None)
        trigger = a.raw('trigger_within_m', None)
        arrival = ArrivalSpec(at_s_m=None if at is None else a.number('at_s_m', lo=0.0),
                              offset_s=a.range('offset_s', lo=-60.0, hi=60.0),
                              trigger_within_m=None if trigger is None else a.range(
                                  'trigger_within_m', lo=0.0, hi=1000.0))
        a.done()
    if (start is None) == (arrival is None):
        raise ConfigError(f'{r.file}: {r.key("start_s_m")}: expected exactly one of start_s_m '
                          f'or arrival, got {"both" if start is not None else "neither"}')
    yielding = r.boolean('yielding', False)
    stop = r.raw('stop_line_s_m', None)
    if yielding and stop is None:
        raise ConfigError(f'{r.file}: {r.key("stop_line_s_m")}: missing (required when '
                          f'yielding is true)')
    idm_r = r.child('idm', {})
    idm = _idm(idm_r)
    idm_r.done()
    return AgentSpec(
        name=r.string('name'),
        agent_class=r.string('class', 'car', choices=AGENT_CLASSES),
        route=r.strings('route'),
        length_m=r.number('length_m', 4.6, lo=1.0, hi=25.0),
        width_m=r.number('width_m', 1.9, lo=0.5, hi=4.0),
        desired_speed_mps=r.range('desired_speed_mps', lo=0.0, hi=50.0),
        start_s_m=None if start is None else r.range('start_s_m', lo=0.0),
        arrival=arrival,
        yielding=yielding,
        reactive=r.boolean('reactive', True),
        stop_line_s_m=None if stop is None else r.number('stop_line_s_m', lo=0.0),
        gap_acceptance_s=r.number('gap_acceptance_s', 4.0, lo=0.0, hi=30.0),
        idm=idm)


def _ego(r: Reader) -> EgoSpec:
    lim = r.child('limits')
    limits = VehicleLimits(
        accel_max_mps2=lim.number('accel_max_mps2', lo=0.1, hi=10.0),
        brake_max_mps2=lim.number('brake_max_mps2', lo=0.1, hi=15.0),
        curvature_max_1pm=lim.number('curvature_max_1pm', lo=0.01, hi=1.0),
        fallback_decel_mps2=lim.number('fallback_decel_mps2', lo=0.1, hi=15.0))
    lim.done()
    return EgoSpec(
        route=r.strings('route'),
        start_s_m=r.range('start_s_m', lo=0.0),
        start_speed_mps=r.range('start_speed_mps', lo=0.0, hi=50.0),
        goal_s_m=r.number('goal_s_m', lo=0.0),
        length_m=r.number('length_m', 4.8, lo=1.0, hi=25.0),
        width_m=r.number('width_m', 1.9, lo=0.5, hi=4.0),
        lateral_offset_range_m=r.range('lateral_offset_range_m', [0.0, 0.0], lo=-20.0, hi=20.0),
        limits=limits)


def _mode(name: str, r: Reader) -> ModeSpec:
    return ModeSpec(name=name, description=r.string('description', ''),
                    agents=read_each(r.items('agents', []), _agent))


def _check_unique(file: str, key: str, ids: list) -> None:
    """Each entry of the list `key` has an id of its own."""
    seen = set()
    for i, entry_id in enumerate(ids):
        if entry_id in seen:
            raise ConfigError(f'{file}: {key}[{i}].id: expected an id no other entry has, got '
                              f'{quote(entry_id)}')
        seen.add(entry_id)


def _check_references(s: Scenario) -> None:
    _check_unique(s.file, 'lanes', [lane.lane_id for lane in s.lanes])
    _check_unique(s.file, 'buildings', [b.building_id for b in s.buildings])
    lanes = {lane.lane_id: lane for lane in s.lanes}
    for i, lane in enumerate(s.lanes):
        for succ in lane.successors:
            if succ not in lanes:
                raise ConfigError(f'{s.file}: lanes[{i}].successors: expected a lane id, got '
                                  f'{quote(succ)}')

    def check_route(key: str, route: tuple[str, ...]) -> None:
        if not route:
            raise ConfigError(f'{s.file}: {key}: expected at least one lane id, got []')
        for i, lane_id in enumerate(route):
            if lane_id not in lanes:
                raise ConfigError(f'{s.file}: {key}: expected lane ids ({", ".join(lanes)}), '
                                  f'got {quote(lane_id)}')
            if i + 1 < len(route) and route[i + 1] not in lanes[lane_id].successors:
                raise ConfigError(f'{s.file}: {key}: expected {quote(route[i + 1])} to be a '
                                  f'successor of {quote(lane_id)}')

    for name, mode in s.modes.items():
        for i, a in enumerate(mode.agents):
            key = f'modes.{name}.agents[{i}].arrival.trigger_within_m'
            if a.arrival is None:
                continue
            if s.timing == 'trigger' and a.arrival.trigger_within_m is None:
                raise ConfigError(f'{s.file}: {key}: missing (required with timing: trigger)')
            if s.timing == 'reset' and a.arrival.trigger_within_m is not None:
                raise ConfigError(f'{s.file}: {key}: expected none with timing: reset (the '
                                  f'arrival is timed at the start)')
    for i, a in enumerate(s.agents):
        if a.arrival is not None and a.arrival.trigger_within_m is not None:
            raise ConfigError(f'{s.file}: agents[{i}].arrival.trigger_within_m: expected none '
                              f'(agents present in every mode are timed at the start)')
    check_route('ego.route', s.ego.route)
    for i, a in enumerate(s.agents):
        check_route(f'agents[{i}].route', a.route)
    for name, mode in s.modes.items():
        for i, a in enumerate(mode.agents):
            check_route(f'modes.{name}.agents[{i}].route', a.route)


def _route_length_m(s: Scenario, route: tuple[str, ...]) -> float:
    """Length [m] of a route as the road builds it: its lanes' centrelines, corners filleted,
    one after the other. The road resamples it every metre, which cuts a fillet's arc by a few
    centimetres at most."""
    lanes = {lane.lane_id: lane for lane in s.lanes}
    points = np.concatenate([fillet(np.array(lanes[i].centerline), lanes[i].fillet_m)
                             for i in route])  # [N, 2]
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _check_positions(s: Scenario) -> None:
    """Every arc length of the file lies on its route; the ego starts before its goal."""
    def check(key: str, s_m: float, route: tuple[str, ...]) -> None:
        length = _route_length_m(s, route)
        if s_m > length:
            raise ConfigError(f'{s.file}: {key}: expected at most the length of the route '
                              f'{"+".join(route)}, {length:.1f} m, got {s_m:g}')

    check('ego.goal_s_m', s.ego.goal_s_m, s.ego.route)
    if s.ego.start_s_m[1] >= s.ego.goal_s_m:
        raise ConfigError(f'{s.file}: ego.start_s_m: expected less than goal_s_m '
                          f'({s.ego.goal_s_m:g} m), got {s.ego.start_s_m[1]:g}')
    agents = [(f'agents[{i}]', a) for i, a in enumerate(s.agents)] + [
        (f'modes.{name}.agents[{i}]', a) for name, mode in s.modes.items()
        for i, a in enumerate(mode.agents)]
    for key, a in agents:
        if a.start_s_m is not None:
            check(f'{key}.start_s_m', a.start_s_m[1], a.route)
        if a.arrival is not None and a.arrival.at_s_m is not None:
            check(f'{key}.arrival.at_s_m', a.arrival.at_s_m, a.route)
        if a.stop_line_s_m is not None:
            check(f'{key}.stop_line_s_m', a.stop_line_s_m, a.route)


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load a scenario by file path or by the name of a shipped scenario."""
    path = Path(path_or_name)
    if not path.suffix:
        path = SCENARIO_DIR / f'{path_or_name}.yaml'
        if not path.exists():
            raise ConfigError(f'{path_or_name}: unknown scenario (shipped: '
                              f'{", ".join(list_scenarios())})')
    r = Reader(path, load_yaml(path))
    modes_r = r.child('modes')
    if not modes_r.data:
        raise ConfigError(f'{path}: modes: expected at least one mode, got none')
    modes = {}
    for name in modes_r.data:
        child = modes_r.child(str(name))
        modes[str(name)] = _mode(str(name), child)
        child.done()
    modes_r.done()
    sensor_r = r.child('sensor')
    sensor = SensorSpec(range_m=sensor_r.number('range_m', lo=1.0, hi=500.0),
                        mount_x_m=sensor_r.number('mount_x_m', 0.0, lo=-10.0, hi=10.0))
    sensor_r.done()
    ego_r = r.child('ego')
    ego = _ego(ego_r)
    ego_r.done()
    scenario = Scenario(
        name=r.string('name'),
        description=r.string('description', ''),
        file=str(path),
        timing=r.string('timing', 'reset', choices=TIMINGS),
        dt_s=r.number('dt_s', 0.1, lo=0.01, hi=1.0),
        timeout_s=r.number('timeout_s', lo=1.0, hi=3600.0),
        sensor=sensor,
        lanes=read_each(r.items('lanes'), _lane),
        buildings=read_each(r.items('buildings', []), _building),
        junctions=read_each(r.items('junctions', []), lambda j: j.points(
            'polygon', min_count=3, limit_m=COORD_LIMIT_M)),
        ego=ego,
        agents=read_each(r.items('agents', []), _agent),
        modes=modes)
    r.done()
    _check_references(scenario)
    _check_positions(scenario)
    return scenario


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml'))
