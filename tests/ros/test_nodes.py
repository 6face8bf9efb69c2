"""The ROS nodes: lockstep equals in-process, bad input is dropped, stale input stops the ego,
another stack can drive the ego with nav_msgs/Path."""

import dataclasses
import math
from pathlib import Path as FilePath

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from harness import NodeStack
from nav_msgs.msg import Path

from padai.evaluation.rollout import run_episode
from padai.planners import make_planner
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario
from padai_msgs import msg as pm
from padai_msgs.srv import ResetEpisode
from padai_ros import convert, qos, topics

REPO = FilePath(__file__).resolve().parents[2]


def in_process(planner_name, scenario, mode, seed):
    """The episode as `padai eval` runs it, with the Decision fields of every step."""
    from padai_planner.planner_node import decision_fields

    checkpoint = f'models/{scenario}/policy.pt' if planner_name == 'padai' else None
    planner = make_planner(planner_name, checkpoint)
    fields = []

    class Recording:
        name = planner.name

        def reset(self, sc):
            planner.reset(sc)

        def plan(self, obs):
            traj = planner.plan(obs)
            fields.append(decision_fields(planner, traj))
            return traj

    record = run_episode(Simulator(load_scenario(scenario)), Recording(), mode, seed)
    return record, fields


@pytest.mark.parametrize('planner,scenario,mode,seed', [
    ('emp', 'crossroad', 'both', 1000),
    ('rsa', 't_intersection', 'late', 1001),
    ('constant_speed', 'overtake', 'early', 1002),
    ('padai', 't_intersection', 'early', 1003),
    ('padai', 't_intersection', 'early', 1001),  # diverged by 6e-6 before ns-rounded times
])
def test_lockstep_run_makes_the_in_process_decisions(planner, scenario, mode, seed):
    record, fields = in_process(planner, scenario, mode, seed)
    with NodeStack(planner) as stack:
        stack.wait_connected(4)  # visibility, prediction, planner, probe
        stack.reset(scenario, mode, seed)
        statuses = stack.run_episode()
        started_early = stack.nodes['planner'].started_early
    last = statuses[-1]
    if planner == 'padai':  # the node began every step before its predictions came
        assert started_early == len(statuses) - 1
    assert convert.OUTCOMES[last.outcome] is record.outcome
    assert last.reason == record.reason
    assert last.step == len(record.steps) - 1
    assert [s.refused or None for s in statuses] == [st.refused for st in record.steps]
    assert len(stack.decisions) == len(fields)
    for k, (d, f) in enumerate(zip(stack.decisions, fields)):  # bit for bit
        assert (d.target_speed_mps, d.target_lateral_offset_m, d.rss_verdict, d.risky,
                d.trigger) == (f['target_speed_mps'], f['target_lateral_offset_m'],
                               f['rss_verdict'], f['risky'], f['trigger']), k


class World:
    """Messages of a real episode (crossroad, constant speed), step by step, for feeding nodes
    by hand."""

    def __init__(self, steps=70):
        self.sim = Simulator(load_scenario('crossroad'))
        planner = make_planner('constant_speed')
        planner.reset(self.sim.scenario)
        obs = self.sim.reset('both', 3)
        self.steps = [self.messages(obs)]
        for _ in range(steps):
            res = self.sim.step(planner.plan(obs))
            obs = res.observation
            self.steps.append(self.messages(obs))
            if res.outcome is not Outcome.RUNNING:
                break

    def messages(self, obs):
        sim, sc = self.sim, self.sim.scenario
        world = sim.world()
        status = pm.EpisodeStatus(scenario='crossroad', mode='both', seed=3,
                                  step=sim.step_index, sim_time_s=obs.t_s)
        status.header.stamp = convert.stamp(obs.t_s)
        return {
            'ego': convert.ego_state_msg(obs.ego, sc.ego.length_m, sc.ego.width_m),
            'agents': convert.agents_msg(obs.t_s, world),
            'footprints': convert.occluders_msg(obs.t_s, world.footprints, world.ids.tolist(),
                                                pm.Occluder.DYNAMIC_VEHICLE),
            'status': status,
            'region': convert.visible_region_msg(obs.t_s, obs.sensor_xy, 100.0,
                                                 obs.visible_region),
            'observed': convert.observed_agents_msg(obs.t_s, obs.agents)}

    def buildings(self):
        return convert.occluders_msg(0.0, self.sim.buildings,
                                     [b.building_id for b in self.sim.scenario.buildings],
                                     pm.Occluder.STATIC_BUILDING)


TOPIC = {'ego': (pm.EgoState, topics.EGO_STATE), 'agents': (pm.AgentArray, topics.AGENTS),
         'footprints': (pm.OccluderArray, topics.DYNAMIC_OCCLUDERS),
         'status': (pm.EpisodeStatus, topics.EPISODE_STATUS),
         'region': (pm.VisibleRegion, topics.VISIBLE_REGION),
         'observed': (pm.ObservedAgentArray, topics.OBSERVED_AGENTS)}


class Feeder:
    """Publishers of the given inputs on a NodeStack's probe, and a subscription to one output."""

    def __init__(self, stack, names, out_type, out_topic, latched=None):
        self.stack = stack
        self.pubs = {n: stack.probe.create_publisher(*TOPIC[n], qos.OBSERVER) for n in names}
        if latched is not None:
            self.latched = stack.probe.create_publisher(pm.OccluderArray,
                                                        topics.STATIC_OCCLUDERS, qos.LATCHED)
            self.latched.publish(latched)
        self.got = []
        stack.probe.create_subscription(out_type, out_topic, self.got.append, qos.OBSERVER)
        stack.spin_until(lambda: all(p.get_subscription_count() for p in self.pubs.values()),
                         10.0, 'discovery')

    def send(self, messages, **override):
        for n, pub in self.pubs.items():
            pub.publish(override.get(n, messages[n]))

    def expect(self, count, what):
        self.stack.spin_until(lambda: len(self.got) >= count, 10.0, what)


def test_visibility_node_drops_a_malformed_step_and_uses_the_next():
    world = World()
    with NodeStack(nodes=('visibility',)) as stack:
        feed = Feeder(stack, ('ego', 'agents', 'footprints', 'status'), pm.VisibleRegion,
                      topics.VISIBLE_REGION, latched=world.buildings())
        stack.spin_until(lambda: stack.nodes['visibility'].buildings is not None, 10.0,
                         'buildings')
        bad = world.steps[0]['ego']
        bad.pose.position.x = math.nan
        feed.send(world.steps[0], ego=bad)
        feed.send(world.steps[1])
        feed.expect(1, 'the region of the good step')
        assert [convert.seconds(m.header.stamp) for m in feed.got] == [0.1]
        origin, _, poly = convert.visible_region_from_msg(feed.got[0])
        np.testing.assert_array_equal(poly, convert.visible_region_from_msg(
            world.steps[1]['region'])[2])


def test_prediction_node_drops_a_history_out_of_order():
    world = World()
    k = next(i for i, s in enumerate(world.steps[:-1]) if s['observed'].agents)
    with NodeStack(nodes=('prediction',)) as stack:
        feed = Feeder(stack, ('observed', 'region', 'ego', 'status'), pm.PredictionArray,
                      topics.PREDICTIONS)
        bad = convert.observed_agents_msg(0.0, ())
        bad.header = world.steps[k]['observed'].header
        bad.agents = list(world.steps[k]['observed'].agents)
        for name in convert.HISTORY_FIELDS:  # two entries, the newer first
            setattr(bad.agents[0], name, [1.0, 0.5])
        feed.send(world.steps[k], observed=bad)
        feed.send(world.steps[k + 1])
        feed.expect(1, 'the predictions of the good step')
        assert convert.nanoseconds(feed.got[0].header.stamp) == convert.nanoseconds(
            world.steps[k + 1]['status'].header.stamp)
        assert len(feed.got[0].predictions) == len(world.steps[k + 1]['observed'].agents)


@pytest.mark.parametrize('node, params, words', [
    ('padai_planner.planner_node', ['planner:=padai', 'checkpoint:={bad}', 'scenario:=crossroad'],
     'planner_node: {bad}: cannot be read as a checkpoint'),
    ('padai_planner.planner_node', ['planner:=nope'], "planner_node: unknown planner 'nope'"),
    ('padai_sim.sim_node', ['scenario:=no_such_scenario', 'autostart:=true'],
     'sim_node: no_such_scenario'),
])
def test_a_node_with_a_bad_parameter_exits_with_one_line(tmp_path, node, params, words):
    """A bad checkpoint, planner or scenario: exit status 1 and one line naming it, no
    traceback (the orchestrator quotes that line in its crash report)."""
    import subprocess
    import sys
    bad = tmp_path / 'bad.pt'
    bad.write_bytes(b'not a checkpoint')
    args = [a.format(bad=bad) for p in params for a in ('-p', p)]
    done = subprocess.run([sys.executable, '-m', node, '--ros-args', *args],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1, done.stderr
    assert words.format(bad=bad) in done.stderr and 'Traceback' not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_planner_node_loads_its_model_before_its_topics_exist(monkeypatch):
    """With `scenario` set, the planner is built before any publisher exists, so readiness by
    topics (padai stack up) means a loaded policy."""
    from padai_planner.planner_node import PlannerNode
    seen = []
    make = PlannerNode.make

    def recording_make(node, name):
        seen.append((name, node.get_publisher_names_and_types_by_node(node.get_name(),
                                                                      node.get_namespace())))
        return make(node, name)

    monkeypatch.setattr(PlannerNode, 'make', recording_make)
    with NodeStack('padai', nodes=('planner',), planner_params={'scenario': 'crossroad'}) as stack:
        assert 'crossroad' in stack.nodes['planner'].planners
    assert seen[0][0] == 'crossroad'
    assert not [t for t, _ in seen[0][1] if t.startswith('/padai/')], seen[0][1]


def test_planner_node_stops_the_ego_when_predictions_stop_coming():
    """padai with the prediction node: perception keeps coming but predictions never do; once
    the ego state is more than stale_after_s newer than the newest prediction (none: 0), the
    node publishes a stop for its newest step (before that it waits: lockstep must not depend
    on load)."""
    world = World()
    with NodeStack('padai', nodes=('planner',)) as stack:
        feed = Feeder(stack, ('ego', 'region', 'observed', 'status'), pm.Trajectory,
                      topics.TRAJECTORY)
        for k in range(6):
            feed.send(world.steps[k])
        feed.expect(1, 'a stopping trajectory')
        stack.spin_until(lambda: bool(stack.decisions), 5.0, 'the decision')
    assert convert.seconds(feed.got[0].header.stamp) >= 0.4 - 1e-9  # 0.4 s: predictions -1
    assert stack.decisions[-1].trigger == 'stale inputs'
    assert convert.trajectory_from_msg(feed.got[0]).v_mps[-1] == 0.0


def test_planner_node_drops_an_empty_region_then_plans():
    world = World()
    with NodeStack('emp', nodes=('planner',)) as stack:
        feed = Feeder(stack, ('ego', 'region', 'observed', 'status'), pm.Trajectory,
                      topics.TRAJECTORY)
        empty = pm.VisibleRegion(header=world.steps[0]['region'].header)
        feed.send(world.steps[0], region=empty)
        feed.send(world.steps[1])
        feed.expect(1, 'the trajectory of the good step')
        assert convert.seconds(feed.got[0].header.stamp) == pytest.approx(0.1)
        assert len(feed.got[0].points) > 10


def test_planner_node_stops_the_ego_on_stale_inputs():
    world = World()
    with NodeStack('emp', nodes=('planner',), planner_params={'input_timeout_s': 0.5}) as stack:
        feed = Feeder(stack, ('ego', 'status'), pm.Trajectory, topics.TRAJECTORY)
        feed.send(world.steps[5])  # no visible region, no observed agents
        feed.expect(1, 'a stopping trajectory')
        traj = convert.trajectory_from_msg(feed.got[0])
        ego = world.sim.record.steps[5].ego
        assert traj.v_mps[0] == pytest.approx(ego.v_mps) and traj.v_mps[-1] == 0.0
        stack.spin_until(lambda: bool(stack.decisions), 5.0, 'the decision')
        assert stack.decisions[-1].trigger == 'stale inputs' and stack.decisions[-1].risky


def started_with_a_plan_publisher(stack):
    """A Trajectory publisher on the probe, matched to the sim; a t_intersection `none` seed-0
    episode started; the list that collects the ego states (the first one in)."""
    pub = stack.probe.create_publisher(pm.Trajectory, topics.TRAJECTORY, qos.OBSERVER)
    ego_states = []
    stack.probe.create_subscription(pm.EgoState, topics.EGO_STATE, ego_states.append,
                                    qos.OBSERVER)
    stack.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'discovery')
    stack.reset('t_intersection', 'none', 0)
    stack.spin_until(lambda: bool(ego_states), 5.0, 'the first ego state')
    return pub, ego_states


def test_sim_node_drops_a_bad_trajectory_and_follows_the_next():
    with NodeStack(nodes=('sim',)) as stack:
        pub, ego_states = started_with_a_plan_publisher(stack)
        ego = convert.ego_state_from_msg(ego_states[-1])
        good = convert.trajectory_msg(convert.stop_trajectory(ego, 1.0), ego.t_s)
        bad = convert.trajectory_msg(convert.stop_trajectory(ego, 1.0), ego.t_s)
        bad.points[3].time_from_start = bad.points[2].time_from_start
        pub.publish(bad)
        pub.publish(good)
        stack.spin_until(lambda: len(stack.statuses) >= 2, 5.0, 'the next step')
        assert stack.statuses[1].step == 1 and stack.statuses[1].refused == ''


def test_sim_node_refuses_bad_resets_and_keeps_its_episode():
    """A reset to an unknown mode of another scenario, to a file that is no scenario, or to
    an unknown scenario is answered with the reason; the running episode (and the simulator)
    are untouched and keep stepping."""
    with NodeStack(nodes=('sim',)) as stack:
        pub, ego_states = started_with_a_plan_publisher(stack)
        answers = []
        for request in (ResetEpisode.Request(scenario='crossroad', mode='yielding', seed=1),
                        ResetEpisode.Request(scenario='/etc/hostname', mode='', seed=2 ** 64 - 1),
                        ResetEpisode.Request(scenario='no_such_scenario', mode='', seed=1)):
            future = stack.reset_client.call_async(request)
            stack.spin_until(future.done, 10.0, 'reset response')
            answers.append(future.result())
        ego = convert.ego_state_from_msg(ego_states[-1])
        pub.publish(convert.trajectory_msg(convert.stop_trajectory(ego, 1.0), ego.t_s))
        stack.spin_until(lambda: len(stack.statuses) >= 2, 5.0, 'the next step')
    assert [a.success for a in answers] == [False, False, False]
    assert "unknown mode 'yielding'" in answers[0].message
    assert 'no_such_scenario' in answers[2].message
    assert stack.statuses[1].scenario == 't_intersection' and stack.statuses[1].step == 1
    assert stack.statuses[1].refused == ''


def test_sim_node_drops_a_huge_plan_unread_and_follows_the_next():
    """A 100,000-point plan (about 11 MB) for the waiting step is dropped before it is
    decoded, and the plan after it is the one followed: the ego brakes at the good plan's
    1 m/s^2, not the huge one's 2 m/s^2 (before, the huge plan answered the step)."""
    with NodeStack(nodes=('sim',)) as stack:
        pub, ego_states = started_with_a_plan_publisher(stack)
        ego = convert.ego_state_from_msg(ego_states[-1])
        huge = convert.trajectory_msg(convert.stop_trajectory(ego, 2.0, horizon_s=10_000.0),
                                      ego.t_s)
        assert len(huge.points) > 100_000
        good = convert.trajectory_msg(convert.stop_trajectory(ego, 1.0), ego.t_s)
        pub.publish(huge)
        pub.publish(good)
        stack.spin_until(lambda: len(stack.statuses) >= 2 and len(ego_states) >= 2, 30.0,
                         'the next step')
    assert stack.statuses[1].step == 1 and stack.statuses[1].refused == ''
    assert ego_states[-1].speed_mps == pytest.approx(ego.v_mps - 0.1)


def test_sim_node_refuses_a_plan_in_another_frame_and_says_so():
    """A plan for the waiting step in frame 'odom' answers the step, refused with the reason
    (lockstep), and the ego brakes."""
    with NodeStack(nodes=('sim',)) as stack:
        pub, ego_states = started_with_a_plan_publisher(stack)
        ego = convert.ego_state_from_msg(ego_states[-1])
        pub.publish(convert.trajectory_msg(convert.stop_trajectory(ego, 1.0), ego.t_s, 'odom'))
        stack.spin_until(lambda: len(stack.statuses) >= 2, 5.0, 'the next step')
    assert stack.statuses[1].refused == (f"{topics.TRAJECTORY}: frame_id 'odom', expected "
                                         "'map'")


def test_sim_node_in_real_time_does_not_follow_a_plan_stamped_ahead_or_stale():
    """Real time: a plan stamped 100 s ahead of the clock is never followed (it would never go
    stale); a plan of step 0 is followed until it is older than stale_after_s, then refused as
    stale."""
    with NodeStack(nodes=('sim',), sim={'lockstep': False, 'rate_hz': 20.0}) as stack:
        pub, ego_states = started_with_a_plan_publisher(stack)
        ego = convert.ego_state_from_msg(ego_states[0])
        plan = convert.stop_trajectory(ego, 1.0, horizon_s=200.0)
        ahead = convert.trajectory_msg(plan, ego.t_s)
        ahead.header.stamp = convert.stamp(ego.t_s + 100.0)
        pub.publish(ahead)
        stack.spin_until(lambda: any('ahead of the clock' in s.refused for s in stack.statuses),
                         5.0, 'a step refusing the plan stamped ahead')
        pub.publish(convert.trajectory_msg(plan, ego.t_s))
        stack.spin_until(lambda: any(s.refused.startswith('stale: ') for s in stack.statuses),
                         5.0, 'a step refusing the stale plan')
    reasons = [s.refused for s in stack.statuses[1:]]
    assert all('ahead of the clock' in r or r.startswith('stale: ') or r in ('', 'no trajectory')
               for r in reasons), reasons


def test_sim_node_in_real_time_follows_a_good_planner_through_a_flood_of_bad_plans():
    """Real time: a planner publishes a good plan every step while another publisher floods
    the topic (every 2 ms) with plans that may not be followed, each sent after the good one:
    bytes that do not decode, a plan in frame 'odom', one that starts 30 m ahead of the ego,
    one stamped ahead of the clock. The ego follows the good plans (before, the newest plan
    was always a bad one and every step braked)."""
    with NodeStack(nodes=('sim',), sim={'lockstep': False, 'rate_hz': 10.0}) as stack:
        pub, ego_states = started_with_a_plan_publisher(stack)
        flood = stack.probe.create_publisher(pm.Trajectory, topics.TRAJECTORY, qos.OBSERVER)
        stack.spin_until(lambda: flood.get_subscription_count() > 0, 10.0, 'discovery')
        sent = [0]

        def good():
            ego = convert.ego_state_from_msg(ego_states[-1])
            pub.publish(convert.trajectory_msg(convert.stop_trajectory(ego, 0.5, horizon_s=10.0),
                                               ego.t_s))

        def bad():
            ego = convert.ego_state_from_msg(ego_states[-1])
            kind = sent[0] % 4
            sent[0] += 1
            if kind == 0:
                flood.publish(b'\x00\x01\x00\x00' + bytes(range(40)))
            elif kind == 1:
                flood.publish(convert.trajectory_msg(convert.stop_trajectory(ego, 0.5), ego.t_s,
                                                     'odom'))
            elif kind == 2:
                ahead = dataclasses.replace(ego, x_m=ego.x_m + 30.0 * math.cos(ego.yaw_rad),
                                            y_m=ego.y_m + 30.0 * math.sin(ego.yaw_rad))
                flood.publish(convert.trajectory_msg(convert.stop_trajectory(ahead, 0.5), ego.t_s))
            else:
                plan = convert.trajectory_msg(convert.stop_trajectory(ego, 0.5), ego.t_s)
                plan.header.stamp = convert.stamp(ego.t_s + 0.05)
                flood.publish(plan)

        good()
        stack.probe.create_timer(0.1, good)
        stack.probe.create_timer(0.002, bad)
        stack.spin_until(lambda: len(stack.statuses) >= 25, 20.0, '25 steps')
    assert sent[0] > 300, sent[0]
    refused = [s.refused for s in stack.statuses[5:25]]
    assert sum(r == '' for r in refused) >= 18, refused


def test_sim_node_in_real_time_brakes_without_a_trajectory():
    with NodeStack(nodes=('sim',), sim={'lockstep': False, 'rate_hz': 50.0}) as stack:
        ego_states = []
        stack.probe.create_subscription(pm.EgoState, topics.EGO_STATE, ego_states.append,
                                        qos.OBSERVER)
        stack.reset('t_intersection', 'none', 0)
        stack.spin_until(lambda: len(stack.statuses) >= 10, 10.0, '10 steps')
        assert all(s.refused == 'no trajectory' for s in stack.statuses[1:10])
        speeds = [e.speed_mps for e in ego_states[:10]]
        assert all(b < a for a, b in zip(speeds, speeds[1:]))


def test_a_plain_rclpy_node_drives_the_ego_with_nav_path():
    """Another stack: a node that knows nothing of padai but the topic names and message types
    follows the lane at 8 m/s by publishing nav_msgs/Path with stamped poses."""
    with NodeStack(nodes=('sim',)) as stack:
        other = rclpy.create_node('other_stack', context=stack.context)
        stack.executor.add_node(other)
        path_pub = other.create_publisher(Path, topics.EXTERNAL_PATH, 10)

        def on_ego(msg):
            q = msg.pose.orientation
            yaw = 2.0 * math.atan2(q.z, q.w)
            path = Path()
            path.header = msg.header
            t0 = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            for k in range(31):
                pose = PoseStamped()
                t = t0 + 0.1 * k
                pose.header.stamp.sec = int(t)
                pose.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
                pose.pose.position.x = msg.pose.position.x + 8.0 * 0.1 * k * math.cos(yaw)
                pose.pose.position.y = msg.pose.position.y + 8.0 * 0.1 * k * math.sin(yaw)
                pose.pose.orientation = q
                path.poses.append(pose)
            path_pub.publish(path)

        other.create_subscription(pm.EgoState, topics.EGO_STATE, on_ego, 10)
        stack.spin_until(lambda: path_pub.get_subscription_count() > 0, 10.0, 'discovery')
        stack.reset('t_intersection', 'none', 0)
        statuses = stack.run_episode(60.0)
        other.destroy_node()
    assert convert.OUTCOMES[statuses[-1].outcome] is Outcome.SUCCESS, statuses[-1].reason
    assert sum(bool(s.refused) for s in statuses) <= 2  # the start may be off the 8 m/s plan


def test_episodes_back_to_back_each_match_in_process():
    """A reset takes simulation time back to 0: the nodes must start over, not wait for later
    stamps."""
    with NodeStack('rsa') as stack:
        stack.wait_connected(4)
        for mode, seed in (('early', 7), ('none', 8)):
            record, fields = in_process('rsa', 't_intersection', mode, seed)
            stack.reset('t_intersection', mode, seed)
            statuses = stack.run_episode(60.0)
            assert statuses[-1].step == len(record.steps) - 1
            assert convert.OUTCOMES[statuses[-1].outcome] is record.outcome
            assert [d.target_speed_mps for d in stack.decisions] == [
                f['target_speed_mps'] for f in fields]
