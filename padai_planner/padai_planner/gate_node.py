"""`gate_node`: the safety gate (`padai.decision.gate`) between any planner and the sim.

    python -m padai_planner.gate_node --ros-args -p lockstep:=true
    padai stack up --scenario overtake --planner emp --gate        # in front of a stack planner

Takes another planner's plans (`padai_msgs/Trajectory` on the planner's trajectory topic,
`nav_msgs/Path` with per-pose stamps on the path command topic, Autoware's Trajectory where it
is importable, as the sim takes them) and, for
every simulation step whose ego state, visible region, observed agents and episode status (and,
with `predictions:=topic`, the prediction node's predictions) have arrived, publishes on the
gated trajectory topic either that plan (checked: followable, and RSS-safe against the predicted
agents over the mechanism's horizon) or the RSS proper response, with a `GateVerdict` saying
which and why, and markers (the plan it got, what it passed on).

Which plan: in lockstep (`lockstep:=true`, as the sim) the one stamped with the step, waited
for like any other input of the step; in real time the newest one, replaced as stale when it is
older than `stale_after_s` (or stamped ahead of the step). A plan that cannot be decoded, or is
in another frame than `frame_id`, is no plan: the step gets the proper response with the reason,
never nothing (so a lockstep sim is answered) and never the plan.

The sim must follow the gate's output and nothing else: `padai stack up --gate` remaps the sim's
two inputs (the trajectory to `topics.GATED_TRAJECTORY`, the path command to
`topics.GATE_CLOSED_PATH`, which nobody publishes).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from padai.decision.gate import GateStep, SafetyGate
from padai.decision.trajectory import Trajectory
from padai.planners.padai_planner import make_predictor
from padai.prediction.predictor import GivenPredictor
from padai.types import Observation
from padai_msgs import msg as pm
from padai_ros import qos, topics
from padai_ros.cdr import trajectory_cdr
from padai_ros.convert import (BadMessage, ego_state_from_msg, line_strips, nanoseconds,
                               observed_agents_from_msg, predictions_from_msg, seconds, stamp,
                               visible_region_from_msg)
from padai_ros.node import (bounded, declare_parameters, frame_problem, guarded, param,
                            plan_inputs, scenario_and_road, spin_node, StepInputs,
                            subscribe_steps)


@dataclass(frozen=True)
class GateParams:
    lockstep: bool = param(True, "gate the plan stamped with each step, waiting for it (the "
                           "sim's lockstep); false: the newest plan, at each step")
    stale_after_s: float = param(0.3, 'real time: a plan older than this (sim time) is stale and '
                                 'replaced [s]')
    predictions: str = param('topic', "the agents' predictions: 'topic' (the prediction node) "
                             'or a predictor run in this node (constant_velocity, learned, a '
                             'path)')
    contact_horizon_s: float = param(3.0, "the last resort's look ahead: the plan is kept when "
                                     'braking cannot restore RSS and would touch an agent '
                                     'within this, and the plan would not [s]', range=(0.1, 10.0))
    frame_id: str = param('map', 'frame of the plans taken and of the outputs')
    autoware: str = param('auto', "take Autoware's autoware_planning_msgs/Trajectory on "
                          f"{topics.AUTOWARE_TRAJECTORY} too: 'auto' (where that package is "
                          "importable), 'required', 'disabled'")


@dataclass(frozen=True)
class Plan:
    """A plan as it came: the trajectory (None when it could not be used) and why not."""

    stamp_ns: int
    trajectory: Trajectory | None
    why: str | None
    topic: str


class GateNode(Node):
    def __init__(self, **node_options):
        super().__init__('gate', **node_options)
        self.p = declare_parameters(self, GateParams)
        if self.p.stale_after_s <= 0.0:
            raise ValueError(f'stale_after_s: expected > 0, got {self.p.stale_after_s}')
        self.given = GivenPredictor() if self.p.predictions == 'topic' else None
        self.gate = SafetyGate(self.given or make_predictor(self.p.predictions),
                               contact_horizon_s=self.p.contact_horizon_s)
        self.episode: tuple[str, str, int] | None = None  # scenario, mode, seed gated now
        self.newest: Plan | None = None  # real time: the newest plan
        inputs = ['ego', 'region', 'agents', 'status']
        if self.given is not None:
            inputs.append('predictions')
        if self.p.lockstep:
            inputs.append('plan')
        self.inputs = StepInputs(tuple(inputs))
        self.pub_traj = self.create_publisher(pm.Trajectory, topics.GATED_TRAJECTORY, qos.STEP)
        self.pub_verdict = self.create_publisher(pm.GateVerdict, topics.GATE_VERDICT, qos.STEP)
        self.pub_markers = self.create_publisher(MarkerArray, topics.GATE_MARKERS, qos.STEP)
        subs = [('ego', pm.EgoState, topics.EGO_STATE),
                ('region', pm.VisibleRegion, topics.VISIBLE_REGION),
                ('agents', pm.ObservedAgentArray, topics.OBSERVED_AGENTS),
                ('status', pm.EpisodeStatus, topics.EPISODE_STATUS)]
        if self.given is not None:
            subs.append(('predictions', pm.PredictionArray, topics.PREDICTIONS))
        subscribe_steps(self, self.inputs, subs, self.on_step, qos.STEP)
        inputs = plan_inputs(self.p.autoware)
        for topic, kind, decode in inputs:
            self.create_subscription(kind, topic, guarded(self, topic, bounded(
                kind, self._plan_taker(topic, decode))), qos.COMMAND, raw=True)
        stepping = 'lockstep' if self.p.lockstep else 'real time'
        self.get_logger().info(f'gating {", ".join(t for t, _, _ in inputs)} onto '
                               f'{topics.GATED_TRAJECTORY} ({stepping})')

    def _plan_taker(self, topic: str, decode):
        def take(msg) -> None:
            ns = nanoseconds(msg.header.stamp)
            wrong = frame_problem(msg, self.p.frame_id)
            if wrong is not None:
                plan = Plan(ns, None, f'plan with {wrong}', topic)
            else:
                try:
                    plan = Plan(ns, decode(msg), None, topic)
                except BadMessage as err:
                    plan = Plan(ns, None, f'malformed plan on {topic}: {err}', topic)
            if plan.why is not None:
                self.get_logger().warning(f'{topic}: {plan.why}', throttle_duration_sec=1.0)
            if self.p.lockstep:
                got = self.inputs.put('plan', ns, plan)
                if got is not None:
                    self.on_step(got)
            else:
                self.newest = plan
        return take

    def on_step(self, got: dict) -> None:
        t0 = time.perf_counter()
        status = got['status']
        if status.outcome != pm.EpisodeStatus.RUNNING:
            return
        scenario, road = scenario_and_road(status.scenario)
        episode = (status.scenario, status.mode, status.seed)
        if status.step == 0 or episode != self.episode:
            self.gate.reset(scenario)
            self.episode = episode
            self.newest = None if status.step == 0 else self.newest
        t = seconds(status.header.stamp)
        agents = observed_agents_from_msg(got['agents'])
        origin, _, polygon = visible_region_from_msg(got['region'])
        ego = ego_state_from_msg(got['ego'])
        if self.given is not None:
            sizes = {a.agent_id: (a.length_m, a.width_m) for a in agents}
            self.given.give(t, predictions_from_msg(got['predictions'], sizes))
        obs = Observation(t, ego, origin, polygon, agents, road, scenario)
        plan = got['plan'] if self.p.lockstep else self.newest
        traj, missing = self.plan_now(plan, nanoseconds(status.header.stamp))
        out = self.gate.step(obs, traj, missing)
        self.publish(t, out, plan, time.perf_counter() - t0)

    def plan_now(self, plan: Plan | None, step_ns: int) -> tuple[Trajectory | None, str]:
        """The plan to gate at the step stamped `step_ns`, or None and why there is none."""
        if plan is None:
            return None, 'no plan'
        if plan.trajectory is None:
            return None, plan.why
        age_ns = step_ns - plan.stamp_ns
        if age_ns < 0:
            return None, f'plan stamped {-age_ns / 1e9:.3f} s ahead of the step'
        if age_ns > self.p.stale_after_s * 1e9:
            return None, (f'stale: the newest plan is {age_ns / 1e9:.3f} s old (stale_after_s '
                          f'{self.p.stale_after_s:g})')
        return plan.trajectory, ''

    def publish(self, t: float, out: GateStep, plan: Plan | None, compute_s: float) -> None:
        f, v = self.p.frame_id, out.verdict
        self.pub_traj.publish(trajectory_cdr(out.trajectory, t, f))  # trajectory_msg's bytes, fast
        s = v.safety
        msg = pm.GateVerdict(
            passed=v.passed, reason=v.reason, rss_checked=v.checked,
            agent_id=-1 if s.safe or s.agent_id is None else int(s.agent_id),
            rule=s.rule, violation_in_s=-1.0 if s.t_s is None else s.t_s - t,
            replaced_since_s=-1.0 if v.replaced_since_s is None else v.replaced_since_s,
            plan_topic='' if plan is None else plan.topic, compute_time_s=compute_s)
        msg.header.stamp, msg.header.frame_id = stamp(t), f
        self.pub_verdict.publish(msg)
        if not v.passed:
            self.get_logger().info(f't = {t:.1f} s: plan replaced: {v.reason}',
                                   throttle_duration_sec=1.0)
        self.pub_markers.publish(markers(t, out.trajectory, v.passed,
                                         None if plan is None else plan.trajectory, f))


def markers(t: float, followed: Trajectory, passed: bool, plan: Trajectory | None,
            frame_id: str) -> MarkerArray:
    """What the ego follows (green when it is the plan, red when the replacement) and the plan
    that came (grey), as line strips for RViz."""
    strips = [('gated', list(zip(followed.x_m, followed.y_m)),
               (0.1, 0.8, 0.2) if passed else (0.9, 0.1, 0.1))]
    if plan is not None:
        strips.append(('plan', list(zip(plan.x_m, plan.y_m)), (0.6, 0.6, 0.6)))
    return line_strips(t, strips, frame_id)


def main(args: list[str] | None = None) -> int:
    return spin_node(GateNode, args, errors=(ValueError,))  # ConfigError too


if __name__ == '__main__':
    raise SystemExit(main())
