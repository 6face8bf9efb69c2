"""The closed-loop simulator: ego, traffic, the ego's perception, outcomes, per-step records.

    sim = Simulator(load_scenario('crossroad'))
    obs = sim.reset(mode='both', seed=1)
    while True:
        res = sim.step(planner.plan(obs))
        obs = res.observation
        if res.outcome is not Outcome.RUNNING:
            break

All randomness comes from the generator seeded in `reset`; the same (scenario file, mode, seed)
and the same trajectories give a bit-identical run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from padai.decision.trajectory import check_timing, check_trajectory, step_reach_m, Trajectory
from padai.perception.sensor import Perception, PerceptionConfig, sensor_origin, WorldAgents
from padai.types import EgoState, GroundTruth, Observation, ObservedAgent, Outcome
from padai.world.geometry import box_corners_one, convex_overlap
from padai.world.road import build_road
from padai.world.scenario import sample, Scenario
from padai.world.traffic import Agent, spawn_agent, time_at_trigger, Traffic, trigger_due

__all__ = ['EpisodeRecord', 'Simulator', 'StepRecord', 'StepResult']


@dataclass(frozen=True)
class StepRecord:
    """Ground truth of one step, for plots, scoring and replay."""

    t_s: float
    ego: EgoState
    agent_ids: np.ndarray  # [N] active agents
    agent_states: np.ndarray  # [N, 6]: x, y, yaw, v, length, width
    observed: np.ndarray  # [N] bool
    visible_region: np.ndarray  # [K, 2]
    refused: str | None  # why the trajectory given for this step was not followed


@dataclass(frozen=True)
class Triggered:
    """A hidden agent timed at its trigger (benchmark v2)."""

    agent_id: int
    t_s: float  # when the trigger fired [s]
    untimed: bool  # its timed start was in view; it started later on its route


@dataclass
class EpisodeRecord:
    scenario: str
    mode: str
    seed: int
    steps: list[StepRecord] = field(default_factory=list)
    outcome: Outcome = Outcome.RUNNING
    reason: str = ''
    triggers: list[Triggered] = field(default_factory=list)  # benchmark v2 timings, in order


@dataclass(frozen=True)
class StepResult:
    observation: Observation
    outcome: Outcome
    reason: str  # what ended the episode, or '' while running
    refused: str | None  # why the given trajectory was not followed, or None


class Simulator:
    """One scenario; `reset` starts an episode, `step` advances it by dt."""

    def __init__(self, scenario: Scenario, perception: PerceptionConfig = PerceptionConfig()):
        self.scenario = scenario
        self.road = build_road(scenario)
        self.perception = Perception([np.array(b.polygon) for b in scenario.buildings],
                                     scenario.sensor.range_m, perception)
        self.buildings = self.perception.buildings
        # Axis-aligned boxes of the buildings [B, 2, 2], so most steps skip the polygon tests.
        self._building_boxes = self.perception.building_boxes
        self.record: EpisodeRecord | None = None
        self._shape_ok: bytes | None = None  # the arrays of the last trajectory that passed

    # -- episode -------------------------------------------------------------------------------
    def reset(self, mode: str | None = None, seed: int = 0,
              arrival_bias: float = 0.0) -> Observation:
        """Start an episode; arrival_bias in [0, 1] draws hidden agents' arrival offsets
        nearer the most dangerous one (a training curriculum, see `traffic.focused_offset`)."""
        if not 0.0 <= arrival_bias <= 1.0:
            raise ValueError(f'arrival_bias: expected a value in [0, 1], got {arrival_bias}')
        sc = self.scenario
        rng = np.random.default_rng(seed)
        if mode is None:
            mode = sc.mode_names[int(rng.integers(len(sc.modes)))]
        if mode not in sc.modes:
            raise ValueError(f'{sc.file}: unknown mode {mode!r} (modes: '
                             f'{", ".join(sc.mode_names)})')
        self.mode, self.seed = mode, seed
        s0 = sample(rng, sc.ego.start_s_m)
        v0 = sample(rng, sc.ego.start_speed_mps)
        specs = list(sc.agents) + list(sc.modes[mode].agents)
        self.traffic = Traffic([spawn_agent(i + 1, spec, self.road, s0, v0, sc.dt_s, rng,
                                            arrival_bias) for i, spec in enumerate(specs)])
        self.t = 0.0
        self.step_index = 0
        self._shape_ok = None
        xy = self.road.route_path.position(s0)
        yaw = float(self.road.route_path.heading(s0))
        self.ego = EgoState(0.0, float(xy[0]), float(xy[1]), yaw, v0, 0.0, s0, 0.0)
        self.perception.reset()
        self.outcome, self.reason = Outcome.RUNNING, ''
        self.record = EpisodeRecord(sc.name, mode, seed)
        self._fire_triggers()
        self.traffic.activate(self.t)
        return self._observe(refused=None)

    def step(self, trajectory: Trajectory | None, missing: str = 'no trajectory') -> StepResult:
        """Follow `trajectory` for one step (or brake in lane if it is refused); with none,
        brake and report `missing` as the step's refusal (why there is none)."""
        if self.outcome is not Outcome.RUNNING:
            raise RuntimeError('episode is over; call reset()')
        sc, dt = self.scenario, self.scenario.dt_s
        ego = self.ego
        refused = missing if trajectory is None else self.check(trajectory)
        self.traffic.step(dt, np.array([ego.x_m, ego.y_m, ego.yaw_rad]),
                          (sc.ego.length_m, sc.ego.width_m), ego.v_mps, ego.s_m)
        self.ego = self._move_ego(trajectory if refused is None else None)
        self.t = round(self.t + dt, 9)
        self.step_index += 1
        self._fire_triggers()
        self.traffic.activate(self.t)
        self._judge()
        obs = self._observe(refused)
        return StepResult(obs, self.outcome, self.reason, refused)

    def check(self, traj: Trajectory) -> str | None:
        """Why `step` would refuse `traj` now (`check_trajectory`), or None. A trajectory
        followed step after step (a motion primitive) has its shape checked once: while its
        arrays hold the same bytes as the last one that passed, only the moment-dependent part
        (`check_timing`) runs again."""
        ego, dt, limits = self.ego, self.scenario.dt_s, self.scenario.ego.limits
        ego_xy = np.array([ego.x_m, ego.y_m])
        reach = step_reach_m(ego.v_mps, dt, limits)
        arrays = b''.join(np.ascontiguousarray(a).tobytes() for a in (
            traj.t_s, traj.x_m, traj.y_m, traj.yaw_rad, traj.v_mps, traj.a_mps2))
        if self._shape_ok is not None and self._shape_ok == arrays:
            return check_timing(traj, self.t, dt, ego_xy, reach_m=reach)
        why = check_trajectory(traj, self.t, dt, ego_xy, limits, reach_m=reach)
        if why is None:
            self._shape_ok = arrays
        return why

    # -- internals -----------------------------------------------------------------------------
    def _move_ego(self, traj: Trajectory | None) -> EgoState:
        ego, lim, dt = self.ego, self.scenario.ego.limits, self.scenario.dt_s
        path = self.road.route_path
        t1 = self.t + dt
        if traj is not None:
            x, y, yaw, v = traj.sample(t1)
            v = float(np.clip(v, ego.v_mps - lim.brake_max_mps2 * dt,
                              ego.v_mps + lim.accel_max_mps2 * dt))
            s, d, _ = path.project_point(x, y, ego.s_m + ego.v_mps * dt)
        else:  # brake in lane, keeping the lateral offset
            # One step at the mean speed, not `trajectory.stopping_trajectory`: its exact
            # kinematics (and rounding) would move the ego elsewhere and the recorded episodes.
            v = max(0.0, ego.v_mps - lim.fallback_decel_mps2 * dt)
            s = ego.s_m + 0.5 * (ego.v_mps + v) * dt
            d = ego.d_m
            x, y = (float(c) for c in path.position(s, d))
            yaw = float(path.heading(s))
        return EgoState(round(t1, 9), x, y, yaw, v, (v - ego.v_mps) / dt, s, d)

    def _fire_triggers(self) -> None:
        """Time the pending hidden agents whose trigger the ego has reached (benchmark v2,
        `scenario.ArrivalSpec`), out of the view the ego has now."""
        due = [ag for ag in self.traffic.agents if trigger_due(ag, self.ego.s_m)]
        if not due:
            return
        origin = self.sensor_xy()
        region = self.perception.region(origin, self.traffic.footprints())

        def hidden(ag: Agent) -> bool:
            x, y, yaw = ag.pose()
            foot = box_corners_one(x, y, yaw, ag.spec.length_m, ag.spec.width_m)
            return not self.perception.sees(region, foot[None])[0]

        for ag in due:
            time_at_trigger(ag, self.t, self.ego.s_m, self.ego.v_mps, self.scenario.dt_s,
                            hidden)
            self.record.triggers.append(Triggered(ag.agent_id, self.t, ag.untimed))

    def ego_corners(self) -> np.ndarray:
        """Corners [4, 2] of the ego's footprint."""
        e, sp = self.ego, self.scenario.ego
        return box_corners_one(e.x_m, e.y_m, e.yaw_rad, sp.length_m, sp.width_m)

    def sensor_xy(self) -> np.ndarray:
        e = self.ego
        return sensor_origin(e.x_m, e.y_m, e.yaw_rad, self.scenario.sensor.mount_x_m)

    def _judge(self) -> None:
        ego_box = self.ego_corners()
        foot = self.traffic.footprints()
        act = self.traffic.active()
        hit = convex_overlap(ego_box, foot) if len(foot) else np.zeros(0, bool)
        if hit.any():
            self.outcome = Outcome.COLLISION
            self.reason = f'collision with agent {act[int(np.argmax(hit))].agent_id}'
            return
        lo, hi = ego_box.min(axis=0), ego_box.max(axis=0)
        bb = self._building_boxes
        near = ((bb[:, 0] <= hi) & (bb[:, 1] >= lo)).all(axis=1)
        for i in np.flatnonzero(near):
            if convex_overlap(ego_box, self.buildings[i][None])[0]:
                b = self.scenario.buildings[i]
                self.outcome = Outcome.COLLISION
                self.reason = f'collision with building {b.building_id}'
                return
        if not self.road.on_road(ego_box).all():
            self.outcome, self.reason = Outcome.OFFROAD, 'ego left the drivable area'
        elif self.ego.s_m >= self.scenario.ego.goal_s_m:
            self.outcome, self.reason = Outcome.SUCCESS, 'goal reached'
        elif self.t >= self.scenario.timeout_s - 1e-9:
            self.outcome, self.reason = Outcome.TIMEOUT, f'timeout after {self.t:.1f} s'

    def world(self) -> WorldAgents:
        """Ground truth of the active agents now, in `traffic.active()` order."""
        act = self.traffic.active()
        states = np.array([[*pose, ag.v_mps, ag.spec.length_m, ag.spec.width_m]
                           for ag, pose in zip(act, self.traffic.poses)]).reshape(-1, 6)
        return WorldAgents(np.array([ag.agent_id for ag in act], dtype=np.int64),
                           tuple(ag.spec.agent_class for ag in act), states,
                           np.array([ag.a_mps2 for ag in act], dtype=float),
                           self.traffic.footprints())

    def ground_truth(self, perceived: Observation) -> GroundTruth:
        """Everything on the road now, hidden agents included, beside what the ego perceives
        (`perceived`, this step's observation): for the full-information reference planner
        only (`padai.types.GroundTruth`). Histories are the true states of the last
        `history_steps` steps."""
        n = self.perception.config.history_steps
        rows: dict[int, list[tuple[float, float, float, float, float]]] = {}
        for st in self.record.steps[-n:]:
            for agent_id, x in zip(st.agent_ids.tolist(), st.agent_states):
                rows.setdefault(agent_id, []).append((st.t_s, x[0], x[1], x[3], x[2]))
        agents = []
        for ag, (x, y, yaw) in zip(self.traffic.active(), self.traffic.poses.tolist()):
            agents.append(ObservedAgent(
                ag.agent_id, ag.spec.agent_class, x, y, yaw, ag.v_mps, ag.a_mps2,
                ag.spec.length_m, ag.spec.width_m, np.array(rows[ag.agent_id]), 0.0))
        angles = np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False)
        disc = perceived.sensor_xy + self.scenario.sensor.range_m * np.stack(
            [np.cos(angles), np.sin(angles)], axis=1)
        world = dataclasses.replace(perceived, visible_region=disc,
                                    agents=tuple(sorted(agents, key=lambda a: a.agent_id)))
        routes = {ag.agent_id: (ag.route, ag.s_m, ag.speed_profile)
                  for ag in self.traffic.active()}
        return GroundTruth(perceived, world, routes)

    def _observe(self, refused: str | None) -> Observation:
        world = self.world()
        origin = self.sensor_xy()
        percept = self.perception.update(self.t, origin, world)
        self.record.steps.append(StepRecord(
            self.t, self.ego, world.ids, world.states, percept.seen, percept.region, refused))
        if self.outcome is not Outcome.RUNNING:
            self.record.outcome, self.record.reason = self.outcome, self.reason
        return Observation(self.t, self.ego, origin, percept.region, percept.agents, self.road,
                           self.scenario)
