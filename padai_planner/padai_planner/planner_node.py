"""`planner_node`: a registered planner (`padai.planners.PLANNERS`) behind ROS topics.

For each step whose ego state, visible region, observed agents and episode status have arrived
(and, for `planner:=padai` with `predictions:=topic`, the prediction node's predictions), builds
the planner's observation, plans, and publishes the trajectory (stamped with the step's time:
that is the answer lockstep waits for), the same as a `nav_msgs/Path`, a MarkerArray for RViz
and the `Decision` debug message. Pad-AI: policy inference (onnxruntime), motion primitive and
RSS gating by the safety interaction mechanism, on the predictions of the prediction node.

With the predictions from the prediction node, a step is started as soon as its ego state,
region, agents and status are in (`start_early`): the observation, and at a decision the
policy call and the primitive (`PadaiPlanner.propose`), run while the prediction node is still
predicting, so that the predictions only wait for the safety check. The step's trajectory is
the same either way (the lockstep tests check it bit for bit, and that every step started
early).

Stale inputs: when the ego state of a step is newer than the newest message of any other input
(visible region, observed agents, and the predictions where they come from the prediction node)
by more than `stale_after_s` (simulation time), or (if `input_timeout_s` > 0) its other inputs
have not come `input_timeout_s` of wall time after it, the node publishes a stopping trajectory
for that step rather than nothing. An ego state older than the one before (a new episode: sim
time starts again) forgets the inputs' stamps.

With `scenario` set, the planner (and its policy) is built before the node creates any
publisher or subscription, so that a stack waiting for the trajectory topic (`padai stack up`'s
readiness) never starts an episode while the model is still loading.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path as FilePath

from nav_msgs.msg import Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from padai.decision.rss import rss_preset
from padai.decision.safety import SafetyConfig
from padai.decision.trajectory import Trajectory
from padai.planners import describe_planners, make_planner, registered, sees_ground_truth
from padai.planners.base import summarize
from padai.planners.padai_planner import PadaiPlanner
from padai.prediction.predictor import GivenPredictor
from padai.shipped import models_dir, shipped_policy
from padai.types import EgoState, Observation
from padai_msgs import msg as pm
from padai_ros import qos, topics
from padai_ros.cdr import trajectory_cdr
from padai_ros.convert import (ego_state_from_msg, line_strips, nanoseconds,
                               observed_agents_from_msg, path_msg, predictions_from_msg, seconds,
                               stamp, stop_trajectory, visible_region_from_msg)
from padai_ros.node import (declare_parameters, param, scenario_and_road, spin_node, StepInputs,
                            subscribe_steps)


@dataclass(frozen=True)
class PlannerParams:
    planner: str = param('padai', f'a registered planner: {describe_planners()}')
    scenario: str = param('', "build the planner for this scenario at start-up, so that the "
                          "first step does not wait for the model to load ('': at the first "
                          'step of each new scenario)')
    checkpoint: str = param('', "the policy for planner:=padai ('': the shipped one of the "
                            "episode's scenario, models/<scenario>/policy.pt)")
    backend: str = param('onnx', 'padai policy inference: onnx or torch')
    predictions: str = param('topic', "padai's predictions: 'topic' (the prediction node) or a "
                             'predictor run in this node (constant_velocity, learned, a path)')
    stale_after_s: float = param(0.3, 'perception older than this (sim time) is stale [s]')
    input_timeout_s: float = param(0.0, 'also stop when the inputs of a step are incomplete '
                                   'this long (wall time) after its ego state [s]; 0: off (a '
                                   'wall-clock rule would make lockstep runs depend on load)')
    frame_id: str = param('map', 'frame of the outputs')


STOP_FIELDS = {'target_speed_mps': 0.0, 'target_lateral_offset_m': 0.0, 'num_candidates': 0,
               'rss_verdict': pm.Decision.NOT_CHECKED, 'risky': True, 'trigger': ''}


# The inputs of a step that its decision needs before the predictions (`start_early`).
EARLY_INPUTS = ('ego', 'region', 'agents', 'status')


VERDICTS = {None: pm.Decision.NOT_CHECKED, True: pm.Decision.SAFE, False: pm.Decision.UNSAFE}


def decision_fields(planner, traj: Trajectory) -> dict:
    """The content of the Decision message after `planner.plan` returned `traj` (the core's
    `summarize`; tests use it on the in-process planner, so both sides describe a step the
    same way)."""
    s = summarize(planner, traj)
    return {'target_speed_mps': s.target_speed_mps,
            'target_lateral_offset_m': s.target_lateral_offset_m,
            'num_candidates': len(s.candidates), 'rss_verdict': VERDICTS[s.safe],
            'risky': s.risky, 'trigger': s.trigger}


class PlannerNode(Node):
    def __init__(self, **node_options):
        super().__init__('planner', **node_options)
        self.p = declare_parameters(self, PlannerParams)
        registered(self.p.planner, self.p.checkpoint or None)  # a bad name: ValueError now
        if sees_ground_truth(self.p.planner):
            raise ValueError(f'planner {self.p.planner!r} plans from the ground truth of '
                             f'the simulator: it runs in-process only (padai eval), not on topics')
        self.given = None
        self.planners: dict[str, object] = {}  # by scenario (padai: its checkpoint)
        self.planner = None
        inputs = ['ego', 'region', 'agents', 'status']
        if self.p.planner == 'padai' and self.p.predictions == 'topic':
            self.given = GivenPredictor()
            inputs.append('predictions')
        self.inputs = StepInputs(tuple(inputs))
        self.newest_ego: tuple[int, float, pm.EgoState] | None = None  # ns, wall, msg
        # The newest stamp of each input but the ego state and status [ns] (-1: none yet).
        self.newest_ns = {name: -1 for name in inputs if name not in ('ego', 'status')}
        self.scenario = None
        self.reset_by = None  # the episode status the planner was last reset at
        self.early: tuple | None = None  # `start_early`'s (stamp, messages, observation)
        self.started_early = 0  # steps planned on the observation made before their predictions
        if self.p.scenario:  # before any topic exists: a stack that sees them sees a loaded model
            self.make(self.p.scenario)
        self.pub_traj = self.create_publisher(pm.Trajectory, topics.TRAJECTORY, qos.STEP)
        self.pub_path = self.create_publisher(Path, topics.PATH, qos.STEP)
        self.pub_decision = self.create_publisher(pm.Decision, topics.DECISION, qos.STEP)
        self.pub_markers = self.create_publisher(MarkerArray, topics.MARKERS, qos.STEP)
        subs = [('ego', pm.EgoState, topics.EGO_STATE),
                ('region', pm.VisibleRegion, topics.VISIBLE_REGION),
                ('agents', pm.ObservedAgentArray, topics.OBSERVED_AGENTS),
                ('status', pm.EpisodeStatus, topics.EPISODE_STATUS)]
        if self.given is not None:
            subs.append(('predictions', pm.PredictionArray, topics.PREDICTIONS))
        subscribe_steps(self, self.inputs, subs, self.plan, qos.STEP, self.note_arrival)
        self.create_timer(0.05, self.check_stale, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def make(self, scenario_name: str):
        """The planner for an episode of this scenario (built once per scenario)."""
        if scenario_name not in self.planners:
            p = self.p
            if p.planner == 'padai':
                sc, _ = scenario_and_road(scenario_name)
                ckpt = FilePath(p.checkpoint) if p.checkpoint else shipped_policy(sc.name)
                if ckpt is None:
                    raise ValueError(f'no shipped policy for {sc.name} in {models_dir()}; set '
                                     f'the checkpoint parameter')
                predictor = self.given if self.given is not None else p.predictions
                self.planners[scenario_name] = PadaiPlanner(str(ckpt), predictor, p.backend)
            else:
                self.planners[scenario_name] = make_planner(p.planner, p.checkpoint or None)
            self.get_logger().info(f'planner {p.planner} ready for {scenario_name}')
        return self.planners[scenario_name]

    def note_arrival(self, name: str, ns: int, msg) -> None:
        """What the stale-input check needs: the newest ego state and input stamps. With
        predictions from the prediction node, a step whose other inputs are all in is started
        on now (`start_early`), while the predictions are still being made."""
        if name == 'ego':
            if self.newest_ego is not None and ns < self.newest_ego[0]:  # a new episode
                self.newest_ns = dict.fromkeys(self.newest_ns, -1)
            self.newest_ego = (ns, time.monotonic(), msg)
        elif name in self.newest_ns:
            self.newest_ns[name] = max(ns, self.newest_ns[name])
        if self.given is not None and name != 'predictions' and ns > self.inputs.done_ns:
            got = {**self.inputs.held(ns), name: msg}
            if 'predictions' not in got and all(n in got for n in EARLY_INPUTS):
                self.start_early(ns, got)

    def start_early(self, ns: int, got: dict) -> None:
        """The observation of a step and the policy's proposal on it (`PadaiPlanner.propose`:
        observation, policy call, primitive), before its predictions arrive; `plan` then only
        checks the proposal. Anything that fails here is left to `plan`, which redoes the step
        from its messages and reports the failure as it always does."""
        try:
            step = self.observation(got)
            self.early = (ns, [got[n] for n in EARLY_INPUTS], step)
            if step is not None:
                self.planner.propose(step[0])
        except Exception:  # noqa: BLE001 (plan, on the same messages, raises it again)
            self.early = None

    def observation(self, got: dict) -> tuple[Observation, float] | None:
        """The planner's observation of a step (and its time [s]), the planner made and reset
        for a new episode, from the step's ego state, region, agents and status; None when the
        episode is over."""
        status = got['status']
        if status.outcome != pm.EpisodeStatus.RUNNING:
            return None  # the episode is over: nothing to drive
        scenario, road = scenario_and_road(status.scenario)
        if ((status.step == 0 and status is not self.reset_by) or self.planner is None
                or status.scenario != self.scenario):
            self.planner = self.make(status.scenario)
            self.scenario = status.scenario
            self.planner.reset(scenario)
            self.reset_by = status
        t = seconds(status.header.stamp)
        agents = observed_agents_from_msg(got['agents'])
        origin, _, polygon = visible_region_from_msg(got['region'])
        ego = ego_state_from_msg(got['ego'])
        return Observation(t, ego, origin, polygon, agents, road, scenario), t

    def plan(self, got: dict) -> None:
        t0 = time.perf_counter()
        early, self.early = self.early, None
        ns = nanoseconds(got['ego'].header.stamp)
        if (early is not None and early[0] == ns
                and all(a is b for a, b in zip(early[1], (got[n] for n in EARLY_INPUTS)))):
            step = early[2]  # made from these very messages when they arrived
            self.started_early += 1
        else:
            step = self.observation(got)
        if step is None:
            return
        obs, t = step
        if self.given is not None:
            sizes = {a.agent_id: (a.length_m, a.width_m) for a in obs.agents}
            self.given.give(t, predictions_from_msg(got['predictions'], sizes))
        try:
            traj = self.planner.plan(obs)
        except Exception as err:  # a planner failure must still answer the step
            self.get_logger().error(f'planner {self.p.planner} failed at t = {t:.1f} s: '
                                    f'{err!r}; stopping')
            self.publish(t, self.stop(obs.ego), STOP_FIELDS | {'trigger': 'planner failed'},
                         0.0, obs.visible_region)
            return
        fields = decision_fields(self.planner, traj)
        self.publish(t, traj, fields, time.perf_counter() - t0, obs.visible_region)

    def check_stale(self) -> None:
        if self.newest_ego is None:
            return
        ns, arrived, msg = self.newest_ego
        if ns <= self.inputs.done_ns:
            return
        oldest = min(self.newest_ns, key=self.newest_ns.get)  # the input furthest behind
        age_ns = ns - max(self.newest_ns[oldest], 0)
        late = age_ns > self.p.stale_after_s * 1e9
        waited = (self.p.input_timeout_s > 0.0
                  and time.monotonic() - arrived > self.p.input_timeout_s)
        if not (late or waited):
            return
        self.inputs.mark_done(ns)
        ego = ego_state_from_msg(msg)
        why = (f'{oldest} is {age_ns / 1e9:.2f} s old' if late
               else f'inputs incomplete after {self.p.input_timeout_s} s')
        self.get_logger().warning(f'stale inputs at t = {ego.t_s:.1f} s ({why}): stopping')
        self.publish(ego.t_s, self.stop(ego), STOP_FIELDS | {'trigger': 'stale inputs'}, 0.0,
                     None)

    def stop(self, ego: EgoState) -> Trajectory:
        """Braking in place of a plan: at the scenario's fallback deceleration (the
        simulator's, for a refused trajectory); before any scenario is known, at the safety
        mechanism's proper-response deceleration."""
        name = self.scenario or self.p.scenario
        if name:
            decel = scenario_and_road(name)[0].ego.limits.fallback_decel_mps2
        else:
            decel = rss_preset(SafetyConfig().rss_preset).brake_min_mps2
        return stop_trajectory(ego, decel)

    def publish(self, t: float, traj: Trajectory, fields: dict, compute_s: float,
                polygon) -> None:
        f = self.p.frame_id
        self.pub_traj.publish(trajectory_cdr(traj, t, f))  # trajectory_msg's bytes, fast
        # The path and the markers (for other stacks, RViz, a bag) only while someone listens:
        # building them costs more than the planning (scripts/profile_nodes.py, docs/ros.md).
        if self.pub_path.get_subscription_count():
            self.pub_path.publish(path_msg(traj, t, f))
        d = pm.Decision(planner=self.p.planner, compute_time_s=compute_s, **fields)
        d.header.stamp, d.header.frame_id = stamp(t), f
        self.pub_decision.publish(d)
        if self.pub_markers.get_subscription_count():
            self.pub_markers.publish(markers(t, traj, polygon, f))


def markers(t: float, traj: Trajectory, polygon, frame_id: str) -> MarkerArray:
    """The trajectory (green) and the visible region (grey) as line strips for RViz."""
    strips = [('trajectory', list(zip(traj.x_m, traj.y_m)), (0.1, 0.8, 0.2))]
    if polygon is not None:
        strips.append(('visible_region', [*map(tuple, polygon), tuple(polygon[0])],
                       (0.6, 0.6, 0.6)))
    return line_strips(t, strips, frame_id)


def main(args: list[str] | None = None) -> int:
    return spin_node(PlannerNode, args, errors=(ValueError,))  # ConfigError too


if __name__ == '__main__':
    raise SystemExit(main())
