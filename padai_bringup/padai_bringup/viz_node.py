"""Rerun visualisation of a running stack: every stack topic, logged with `padai.tools.rerun_log`.

    ros2 run padai_bringup viz_node --ros-args --params-file config/viz_node.param.yaml
    ros2 run padai_bringup viz_node --ros-args -p mode:=save -p path:=run.rrd

Parameters: the fields of `padai.tools.rerun_log.RerunSink` (`mode` spawn|save|connect, `path`,
`connect_url`); a spawned viewer listens on 127.0.0.1 only.

Everything is logged at its message's stamp on the `sim_time` timeline. Ground-truth agents
are drawn once the agents, their footprints (dynamic occluders) and the observed agents of the
same stamp are in: an agent is observed when it is in the observed agents with
`time_since_seen_s == 0` (inside the visible region now), hidden otherwise. Predictions need the
observed agents of their stamp too (for the footprint sizes). A malformed message is dropped
with a warning naming the topic and the field (`padai_ros.node.guarded`).

Episodes one after the other: sim time starts again at 0 every episode, so on the `sim_time`
timeline each episode is placed `EPISODE_GAP_S` after the end of the one before (`RunTime`);
the episode's own sim time is that minus the offset, and its status line names it.

A spawned viewer is watched (every `VIEWER_CHECK_PERIOD_S`): if it exits while the node runs
(no display, closed window), the node logs why and exits with status 1, one line on stderr,
so that `padai stack up` reports it (and restarts the node if its entry says so).
"""

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from padai.tools import rerun_log as rl
from padai_msgs import msg as pm
from padai_ros import convert, qos, topics
from padai_ros.node import declare_parameters, guarded, spin_node, StepInputs

VIEWER_CHECK_PERIOD_S = 1.0  # how often a spawned viewer is checked [s of wall time]
EPISODE_GAP_S = 1.0  # timeline gap between two episodes [s]


class RunTime:
    """The sim times of a run's episodes on one increasing timeline.

    A stamp more than `NEW_EPISODE_S` earlier than the newest one is a new episode's: it starts
    `EPISODE_GAP_S` after the previous episode's newest stamp. A stamp more than `LATE_S`
    later than the newest one is the previous episode's, still in flight after the new one
    began: None (not drawn). Steps are 0.1 s apart and topics keep their order, so neither
    happens within an episode.
    """

    NEW_EPISODE_S = 0.5
    LATE_S = 5.0

    def __init__(self):
        self.offset_s, self.newest_s = 0.0, None

    def __call__(self, t_s: float) -> float | None:
        if self.newest_s is not None:
            if t_s < self.newest_s - self.NEW_EPISODE_S:
                self.offset_s += self.newest_s + EPISODE_GAP_S
                self.newest_s = t_s
            elif t_s > self.newest_s + self.LATE_S:
                return None
        self.newest_s = t_s if self.newest_s is None else max(self.newest_s, t_s)
        return self.offset_s + t_s


class VizNode(Node):
    """Subscribes to the stack's topics and logs them to one Rerun recording."""

    def __init__(self, **node_options):
        super().__init__('viz', **node_options)
        self.params = declare_parameters(self, rl.RerunSink)
        self.rec, self.viewer = rl.open_recording(self.params, rl.blueprint())
        rl.log_series_styles(self.rec)
        self.world = StepInputs(('agents', 'footprints', 'observed'))
        self.perceived = StepInputs(('observed', 'predictions'))
        self.ego_size_m = None
        self.outcome = pm.EpisodeStatus.RUNNING
        self.run_time = RunTime()
        subs = ((pm.LaneMap, topics.MAP, qos.LATCHED, self.on_map),
                (pm.OccluderArray, topics.STATIC_OCCLUDERS, qos.LATCHED, self.on_buildings),
                (pm.OccluderArray, topics.DYNAMIC_OCCLUDERS, qos.OBSERVER, self.on_footprints),
                (pm.AgentArray, topics.AGENTS, qos.OBSERVER, self.on_agents),
                (pm.EgoState, topics.EGO_STATE, qos.OBSERVER, self.on_ego),
                (pm.VisibleRegion, topics.VISIBLE_REGION, qos.OBSERVER, self.on_visible_region),
                (pm.ObservedAgentArray, topics.OBSERVED_AGENTS, qos.OBSERVER, self.on_observed),
                (pm.PredictionArray, topics.PREDICTIONS, qos.OBSERVER, self.on_predictions),
                (pm.Trajectory, topics.TRAJECTORY, qos.OBSERVER, self.on_trajectory),
                (pm.Decision, topics.DECISION, qos.OBSERVER, self.on_decision),
                (pm.EpisodeStatus, topics.EPISODE_STATUS, qos.OBSERVER, self.on_status))
        self.subs = [self.create_subscription(kind, topic, guarded(self, topic, cb), profile)
                     for kind, topic, profile, cb in subs]
        if self.viewer is not None:
            self.create_timer(VIEWER_CHECK_PERIOD_S, self.check_viewer,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'logging to Rerun: {self.params}')

    def check_viewer(self) -> None:
        """SystemExit (status 1, its message on stderr) once the spawned viewer has exited."""
        code = self.viewer.poll()
        if code is not None:
            why = (f'viz_node: the spawned Rerun viewer exited with code {code} (no display? '
                   'closed?); nothing is shown any more')
            self.get_logger().error(why)
            self.viewer = None
            raise SystemExit(why)

    def at(self, stamp) -> bool:
        """Put what follows at this stamp's place on the run's timeline; False for a message
        of the previous episode that came after the next began (not to be drawn)."""
        t = self.run_time(convert.seconds(stamp))
        if t is not None:
            rl.set_time(self.rec, t)
        return t is not None

    def on_map(self, msg: pm.LaneMap) -> None:
        centerlines = convert.lane_map_from_msg(msg)
        widths = {ln.id: float(ln.width_m) for ln in msg.lanes}
        bad = [i for i, w in widths.items() if not w > 0.0]
        if bad:
            raise convert.BadMessage(f'lanes[].width_m: expected > 0 for lanes {bad}')
        rl.log_map(self.rec, centerlines, widths)
        points = np.concatenate(list(centerlines.values()))
        self.rec.send_blueprint(rl.blueprint(focus_xy=points.mean(axis=0)))

    def on_buildings(self, msg: pm.OccluderArray) -> None:
        rl.log_buildings(self.rec, list(convert.occluders_from_msg(msg).values()))

    def on_ego(self, msg: pm.EgoState) -> None:
        ego = convert.ego_state_from_msg(msg)
        if not self.at(msg.header.stamp):
            return
        rl.log_ego(self.rec, ego, msg.length_m, msg.width_m)

    def on_visible_region(self, msg: pm.VisibleRegion) -> None:
        origin, _, polygon = convert.visible_region_from_msg(msg)
        if not self.at(msg.header.stamp):
            return
        rl.log_visible_region(self.rec, polygon, origin)

    def _step(self, inputs: StepInputs, name: str, msg, then) -> None:
        got = inputs.put(name, convert.nanoseconds(msg.header.stamp), msg)
        if got is not None and self.at(msg.header.stamp):
            then(got)

    def on_agents(self, msg: pm.AgentArray) -> None:
        self._step(self.world, 'agents', msg, self.log_world)

    def on_footprints(self, msg: pm.OccluderArray) -> None:
        self._step(self.world, 'footprints', msg, self.log_world)

    def on_observed(self, msg: pm.ObservedAgentArray) -> None:
        convert.observed_agents_from_msg(msg)  # a malformed one is dropped from both sets
        self._step(self.world, 'observed', msg, self.log_world)
        self._step(self.perceived, 'observed', msg, self.log_predictions)

    def on_predictions(self, msg: pm.PredictionArray) -> None:
        self._step(self.perceived, 'predictions', msg, self.log_predictions)

    def log_world(self, got: dict) -> None:
        world = convert.agents_from_msg(got['agents'],
                                        convert.occluders_from_msg(got['footprints']))
        seen = {a.agent_id for a in convert.observed_agents_from_msg(got['observed'])
                if a.time_since_seen_s == 0.0}
        rl.log_agents(self.rec, world.ids, world.states,
                      [int(i) in seen for i in world.ids])

    def log_predictions(self, got: dict) -> None:
        sizes = {a.agent_id: (a.length_m, a.width_m)
                 for a in convert.observed_agents_from_msg(got['observed'])}
        rl.log_predictions(self.rec, convert.predictions_from_msg(got['predictions'], sizes))

    def on_trajectory(self, msg: pm.Trajectory) -> None:
        traj = convert.trajectory_from_msg(msg)
        if not self.at(msg.header.stamp):
            return
        rl.log_plan(self.rec, traj)

    def on_decision(self, msg: pm.Decision) -> None:
        if msg.rss_verdict not in (pm.Decision.NOT_CHECKED, pm.Decision.SAFE,
                                   pm.Decision.UNSAFE):
            raise convert.BadMessage(f'rss_verdict: expected 0, 1 or 2, got {msg.rss_verdict}')
        if not self.at(msg.header.stamp):
            return
        safe = None if msg.rss_verdict == pm.Decision.NOT_CHECKED else (
            msg.rss_verdict == pm.Decision.SAFE)
        detail = f'{msg.planner}, {msg.num_candidates} candidates' + (
            ', risky (proper response)' if msg.risky else '')
        rl.log_decision(self.rec, safe, msg.trigger, msg.target_speed_mps, msg.compute_time_s,
                        detail)

    def on_status(self, msg: pm.EpisodeStatus) -> None:
        if msg.outcome == self.outcome:
            return
        self.outcome = msg.outcome
        if not self.at(msg.header.stamp):
            return
        outcome = convert.OUTCOMES[msg.outcome].name if msg.outcome in convert.OUTCOMES else (
            str(msg.outcome))
        rl.log_text(self.rec, 'decision/episode',
                    f'{msg.scenario} mode {msg.mode} seed {msg.seed}: {outcome} {msg.reason}')

    def destroy_node(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
        if self.viewer is not None:
            self.get_logger().info('the spawned viewer keeps running; close it when done')
        super().destroy_node()


def main(args=None) -> int:
    return spin_node(VizNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
