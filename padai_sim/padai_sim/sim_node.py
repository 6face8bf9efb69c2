"""`sim_node`: one scenario episode of the Pad-AI simulator behind ROS topics.

    python -m padai_sim.sim_node --ros-args -p scenario:=crossroad -p lockstep:=true

Publishes, for every simulation step (all stamped with the step's simulation time): /clock,
the ego state (also as `nav_msgs/Odometry`), the ground-truth agents, the vehicles' footprints
(dynamic occluders) and the episode status; once per episode the lane map and the buildings
(latched). Follows the ego trajectory of any publisher: `padai_msgs/Trajectory`, `nav_msgs/Path`
with per-pose stamps, or Autoware's `autoware_planning_msgs/Trajectory` where that package is
importable (`autoware`), each on its topic (see `padai_ros.topics`; remap any).
`reset_episode` starts an episode (scenario, mode, seed), as does `autostart` at start-up.

Lockstep (default): after publishing step k the sim waits for a trajectory stamped with step k's
time, then advances; so a ROS run makes the same decisions as an in-process run. If none comes
within `lockstep_timeout_s` of wall time, the ego brakes for that step (and a warning says so).
Real time: the sim advances at `rate_hz` of wall time on the newest trajectory; one older than
`stale_after_s` (simulation time), or stamped ahead of the sim's clock, is not followed and the
ego brakes in lane. Where the newest plan may not be followed (refused by the simulator's check,
another frame, stale), the newest one that could be followed when it came, if it still can, is
followed instead: a flood of bad plans from one publisher does not push a good planner's plans
out.

A plan whose `header.frame_id` (or a Path pose's, where set) is not `frame_id` is refused. Every
refused step says why in `EpisodeStatus.refused` (the simulator's check, 'stale: ...',
'stamped ... ahead of the clock', 'frame_id ...', 'no trajectory') and in the log
(a warning at most every `REFUSAL_LOG_PERIOD_S` of wall time).
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from padai.decision.trajectory import Trajectory
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai_msgs import msg as pm
from padai_msgs.srv import ResetEpisode
from padai_ros import qos, topics
from padai_ros.convert import (agents_msg, ego_state_msg, lane_map_msg, nanoseconds,
                               occluders_msg, odometry_msg, OUTCOME_CODES, stamp)
from padai_ros.cdr import trajectory_from_cdr
from padai_ros.node import (bounded, declare_parameters, frame_problem, frames_problem, guarded,
                            MAX_PLAN_BYTES, param, plan_inputs, scenario_and_road, spin_node)

REFUSAL_LOG_PERIOD_S = 1.0  # a warning about refused steps at most this often [s of wall time]


@dataclass(frozen=True)
class SimParams:
    scenario: str = param('t_intersection', 'shipped scenario name or path to a YAML file')
    mode: str = param('', "mode of the autostarted episode ('': drawn from the seed)")
    seed: int = param(0, 'seed of the autostarted episode')
    autostart: bool = param(False, 'start an episode at start-up (else wait for reset_episode)')
    lockstep: bool = param(True, 'advance only when the trajectory for the current step came')
    lockstep_timeout_s: float = param(10.0, 'lockstep: wall time to wait for a trajectory '
                                      'before braking for the step [s]')
    rate_hz: float = param(10.0, 'real time: steps per second of wall time')
    stale_after_s: float = param(0.3, 'real time: a trajectory older than this (sim time) is '
                                 'not followed; the ego brakes in lane [s]')
    frame_id: str = param('map', 'frame of every pose')
    autoware: str = param('auto', "follow Autoware's autoware_planning_msgs/Trajectory on "
                          f"{topics.AUTOWARE_TRAJECTORY} too: 'auto' (where that package is "
                          "importable), 'required', 'disabled'")


class SimNode(Node):
    def __init__(self, **node_options):
        super().__init__('sim', **node_options)
        self.p = declare_parameters(self, SimParams)
        if self.p.rate_hz <= 0.0:
            raise ValueError(f'rate_hz: expected > 0, got {self.p.rate_hz}')
        self.sim: Simulator | None = None
        # (stamp ns, newest received or None, why it may not be followed or None)
        self.trajectory: tuple[int, Trajectory | None, str | None] | None = None
        # real time: (stamp ns, plan) of the newest plan that passed every check when it came
        self.followable: tuple[int, Trajectory] | None = None
        self.waiting_since = 0.0  # wall time the current step was published (lockstep)
        pub = self.create_publisher
        self.pub_clock = pub(ClockMsg, topics.CLOCK, qos.CLOCK)
        self.pub_map = pub(pm.LaneMap, topics.MAP, qos.LATCHED)
        self.pub_static = pub(pm.OccluderArray, topics.STATIC_OCCLUDERS, qos.LATCHED)
        self.pub_dynamic = pub(pm.OccluderArray, topics.DYNAMIC_OCCLUDERS, qos.STEP)
        self.pub_agents = pub(pm.AgentArray, topics.AGENTS, qos.STEP)
        self.pub_ego = pub(pm.EgoState, topics.EGO_STATE, qos.STEP)
        self.pub_status = pub(pm.EpisodeStatus, topics.EPISODE_STATUS, qos.STEP)
        self.pub_odometry = pub(Odometry, topics.EGO_ODOMETRY, qos.STEP)
        self.last_yaw: float | None = None  # the previous step's, for the odometry's yaw rate
        inputs = plan_inputs(self.p.autoware)
        for topic, kind, decode in inputs:
            self.create_subscription(kind, topic, guarded(self, topic, self._raw_taker(
                topic, kind, decode)), qos.COMMAND, raw=True)
        self.create_service(ResetEpisode, topics.RESET_EPISODE, self.on_reset)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.p.lockstep:
            self.create_timer(0.05, self.check_lockstep_timeout, clock=wall)
        else:
            self.create_timer(1.0 / self.p.rate_hz, self.tick, clock=wall)
        if self.p.autostart:
            self.start(self.p.scenario, self.p.mode or None, self.p.seed)
        self.get_logger().info(f'following {", ".join(t for t, _, _ in inputs)}')

    # -- episodes ------------------------------------------------------------------------------
    def start(self, scenario: str, mode: str | None, seed: int) -> None:
        """Start an episode. Everything is checked (the scenario loaded, the episode reset) on
        a simulator of its own before it replaces the running one, so a refused request
        leaves the sim as it was."""
        sc, _ = scenario_and_road(scenario)
        new = self.sim is None or self.sim.scenario is not sc
        sim = Simulator(sc) if new else self.sim
        sim.reset(mode, seed)  # checks the mode and seed before it changes anything
        self.sim = sim
        if new:
            self.pub_map.publish(lane_map_msg(sim.road, self.p.frame_id))
            self.pub_static.publish(occluders_msg(
                0.0, sim.buildings, [b.building_id for b in sc.buildings],
                pm.Occluder.STATIC_BUILDING, self.p.frame_id))
        self.scenario_name = scenario
        self.trajectory = self.followable = None
        self.get_logger().info(f'episode {sc.name}/{self.sim.mode} seed {seed}')
        self.publish_step(refused=None)

    def on_reset(self, request: ResetEpisode.Request,
                 response: ResetEpisode.Response) -> ResetEpisode.Response:
        try:
            self.start(request.scenario or self.p.scenario, request.mode or None,
                       int(request.seed))
        except (ValueError, OSError) as err:  # ConfigError is a ValueError
            response.success, response.message = False, str(err)
            self.get_logger().warning(f'{topics.RESET_EPISODE}: refused: {err}')
            return response
        except Exception as err:  # a request must never kill the node: answer, keep serving
            response.success = False
            response.message = f'reset failed: {type(err).__name__}: {str(err)[:200]}'
            self.get_logger().error(f'{topics.RESET_EPISODE}: {response.message}\n'
                                    f'{traceback.format_exc()}')
            return response
        response.success = True
        response.message = f'{self.sim.scenario.name}/{self.sim.mode} seed {self.sim.seed}'
        return response

    @property
    def running(self) -> bool:
        return self.sim is not None and self.sim.outcome is Outcome.RUNNING

    def advance(self, traj: Trajectory | None, missing: str = 'no trajectory') -> None:
        step = self.sim.step_index
        res = self.sim.step(traj, missing)
        if res.refused:
            self.get_logger().warning(f'step {step} (t = {self.sim.t:.1f} s): plan refused, the '
                                      f'ego brakes: {res.refused}',
                                      throttle_duration_sec=REFUSAL_LOG_PERIOD_S)
        self.publish_step(res.refused)

    def publish_step(self, refused: str | None) -> None:
        sim, f = self.sim, self.p.frame_id
        t = sim.t
        st = stamp(t)
        self.pub_clock.publish(ClockMsg(clock=st))
        world = sim.world()
        sc = sim.scenario
        self.pub_ego.publish(ego_state_msg(sim.ego, sc.ego.length_m, sc.ego.width_m, f))
        yaw = sim.ego.yaw_rad
        rate = 0.0 if self.last_yaw is None or sim.step_index == 0 else (
            math.remainder(yaw - self.last_yaw, math.tau) / sc.dt_s)
        self.last_yaw = yaw
        if self.pub_odometry.get_subscription_count():  # for stacks that take Odometry
            self.pub_odometry.publish(odometry_msg(sim.ego, rate, f))
        self.pub_agents.publish(agents_msg(t, world, f))
        self.pub_dynamic.publish(occluders_msg(t, world.footprints, world.ids.tolist(),
                                               pm.Occluder.DYNAMIC_VEHICLE, f))
        status = pm.EpisodeStatus(scenario=self.scenario_name, mode=sim.mode, seed=sim.seed,
                                  step=sim.step_index, sim_time_s=t,
                                  outcome=OUTCOME_CODES[sim.outcome], reason=sim.reason,
                                  refused=refused or '',
                                  untimed=any(tr.untimed for tr in sim.record.triggers))
        status.header.stamp, status.header.frame_id = st, f
        self.pub_status.publish(status)
        self.waiting_since = time.monotonic()

    # -- the ego's command ---------------------------------------------------------------------
    def _raw_taker(self, topic: str, kind: type, decode):
        """The raw-bytes callback of a plan topic. A `padai_msgs/Trajectory` in plain CDR (what
        the planner and the gate publish) is read straight from its bytes
        (`cdr.trajectory_from_cdr`, the same plan and the same checks as through the message);
        anything else, and every other type, goes through rclpy (`bounded`)."""
        slow = bounded(kind, self._plan_taker(topic, decode))
        if kind is not pm.Trajectory:
            return slow

        def take(data: bytes) -> None:
            fast = trajectory_from_cdr(data) if len(data) <= MAX_PLAN_BYTES else None
            if fast is None:
                return slow(data)
            stamp_ns, frame_id, trajectory = fast
            why = frames_problem([frame_id], self.p.frame_id)
            self.take(stamp_ns, None if why else trajectory(), why and f'{topic}: {why}')
        return take

    def _plan_taker(self, topic: str, decode):
        """The callback of a plan topic: the decoded plan, or why it may not be followed."""
        def take(msg) -> None:
            why = frame_problem(msg, self.p.frame_id)
            self.take(nanoseconds(msg.header.stamp), None if why else decode(msg),
                      why and f'{topic}: {why}')
        return take

    def take(self, stamp_ns: int, traj: Trajectory | None, why: str | None = None) -> None:
        """Keep the newest plan (or why it may not be followed); in lockstep, answer the
        waiting step with it; in real time, also keep it as the newest followable plan if it
        passes every check now."""
        self.trajectory = (stamp_ns, traj, why)
        if not self.running:
            return
        if self.p.lockstep:
            if stamp_ns == nanoseconds(stamp(self.sim.t)):
                self.advance(traj, why or 'no trajectory')
        elif why is None and self._age_problem(stamp_ns) is None and self.sim.check(traj) is None:
            self.followable = (stamp_ns, traj)
    def check_lockstep_timeout(self) -> None:
        if not self.running:
            return
        if time.monotonic() - self.waiting_since > self.p.lockstep_timeout_s:
            self.get_logger().warning(
                f'no trajectory for t = {self.sim.t:.1f} s within {self.p.lockstep_timeout_s} '
                f's (lockstep_timeout_s); the ego brakes for this step')
            self.advance(None)

    def tick(self) -> None:
        if self.running:
            self.advance(*self.choose())

    def choose(self) -> tuple[Trajectory | None, str | None]:
        """Real time: the plan to follow now, or None and why: the newest plan if it is fresh
        and passes the simulator's check, else the newest plan that passed when it came if it
        still passes, else none, with the newest plan's reason."""
        if self.trajectory is None:
            return None, 'no trajectory'
        stamp_ns, newest, why = self.trajectory
        why = self._age_problem(stamp_ns) or why or self.sim.check(newest)
        if why is None:
            return newest, None
        if self.followable is not None:
            f_stamp, f_plan = self.followable
            if self._age_problem(f_stamp) is None and self.sim.check(f_plan) is None:
                return f_plan, None
        return None, why

    def _age_problem(self, stamp_ns: int) -> str | None:
        """Why a plan of this stamp may not be followed now (stamped ahead, stale), or None."""
        age_ns = nanoseconds(stamp(self.sim.t)) - stamp_ns
        if age_ns < 0:  # a stamp ahead of the clock would never go stale
            return (f'newest plan stamped {-age_ns / 1e9:.3f} s ahead of the clock '
                    f'(t = {self.sim.t:.3f} s)')
        if age_ns > self.p.stale_after_s * 1e9:
            return (f'stale: the newest plan is {age_ns / 1e9:.3f} s old (stale_after_s '
                    f'{self.p.stale_after_s:g})')
        return None


def main(args: list[str] | None = None) -> int:
    return spin_node(SimNode, args, errors=(ValueError,))  # ConfigError too


if __name__ == '__main__':
    raise SystemExit(main())
