"""The gate node: a lockstep gated run makes the in-process gated decisions; what is malformed,
in another frame or missing is replaced by the proper response with the reason, never passed."""

import pytest
from harness import NodeStack

from padai.evaluation.evaluate import build_planner
from padai.evaluation.rollout import run_episode
from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario
from padai_msgs import msg as pm
from padai_ros import convert, qos, topics

GATED = ('sim', 'visibility', 'prediction', 'planner', 'gate')


@pytest.mark.parametrize('planner,scenario,mode,seed', [
    ('constant_speed', 't_intersection', 'early', 2001),  # the gate brakes for the early car
    ('emp', 'overtake', 'several', 2003),  # it replaces EMP's plans again and again
])
def test_lockstep_gated_run_makes_the_in_process_gated_decisions(planner, scenario, mode, seed):
    gated = build_planner(planner, gate=True)
    record = run_episode(Simulator(load_scenario(scenario)), gated, mode, seed)
    with NodeStack(planner, nodes=GATED) as stack:
        stack.wait_connected(5)  # visibility, prediction, planner, gate, probe
        stack.reset(scenario, mode, seed)
        statuses = stack.run_episode()
        stack.spin_until(lambda: len(stack.verdicts) >= len(statuses) - 1, 5.0, 'verdicts')
    assert [s.step for s in statuses] == list(range(len(record.steps)))
    assert convert.OUTCOMES[statuses[-1].outcome] is record.outcome
    assert [s.refused for s in statuses] == [st.refused or '' for st in record.steps]
    verdicts = {v.header.stamp.sec * 10**9 + v.header.stamp.nanosec: v for v in stack.verdicts}
    got = [(v.passed, v.reason) for _, v in sorted(verdicts.items())]
    assert got == [(v.passed, v.reason) for v in gated.verdicts]
    assert not all(passed for passed, _ in got)


def _gate_alone(sim=None, **gate_params):
    """sim, visibility, prediction and gate, no planner: the probe plans."""
    return NodeStack(nodes=('sim', 'visibility', 'prediction', 'gate'), sim=sim, gate=gate_params)


def _started(stack):
    pub = stack.probe.create_publisher(pm.Trajectory, topics.TRAJECTORY, qos.OBSERVER)
    egos = []
    stack.probe.create_subscription(pm.EgoState, topics.EGO_STATE, egos.append, qos.OBSERVER)
    stack.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'discovery')
    stack.wait_connected(4)  # visibility, prediction, gate, probe
    stack.reset('t_intersection', 'none', 0)
    stack.spin_until(lambda: bool(egos), 5.0, 'the first ego state')
    return pub, egos


def test_a_malformed_or_foreign_plan_is_replaced_with_the_reason():
    """Lockstep: a plan that teleports the ego, then one in frame 'odom': each step is answered
    by the gate with the proper response and the reason (the sim follows it: nothing refused),
    and the ego brakes."""
    with _gate_alone() as stack:
        pub, egos = _started(stack)
        ego = convert.ego_state_from_msg(egos[-1])
        jump = convert.trajectory_msg(convert.stop_trajectory(ego, 1.0), ego.t_s)
        for p in jump.points[1:]:
            p.pose.position.x += 30.0
        pub.publish(jump)
        stack.spin_until(lambda: len(stack.statuses) >= 2 and len(egos) >= 2, 10.0, 'step 1')
        ego1 = convert.ego_state_from_msg(egos[-1])
        pub.publish(convert.trajectory_msg(convert.stop_trajectory(ego1, 1.0), ego1.t_s, 'odom'))
        stack.spin_until(lambda: len(stack.statuses) >= 3 and len(egos) >= 3, 10.0, 'step 2')
        stack.spin_until(lambda: len(stack.verdicts) >= 2, 5.0, 'the verdicts')
    first, second = stack.verdicts[:2]
    assert not first.passed and first.reason.startswith('malformed plan: ')
    assert not second.passed and "frame_id 'odom'" in second.reason
    assert first.plan_topic == topics.TRAJECTORY and not first.rss_checked
    assert [s.refused for s in stack.statuses[1:3]] == ['', '']
    assert egos[2].speed_mps < egos[1].speed_mps < egos[0].speed_mps
    assert abs(egos[1].pose.position.x - egos[0].pose.position.x) < 2.0  # no teleport


def test_in_real_time_no_plan_and_a_stale_plan_are_replaced():
    """Real time: before any plan the gate answers 'no plan'; a plan of step 0 passes until it
    is older than stale_after_s, then is replaced as stale; the sim follows the gate all along
    (it refuses nothing)."""
    with _gate_alone({'lockstep': False, 'rate_hz': 20.0}, lockstep=False) as stack:
        pub, egos = _started(stack)
        stack.spin_until(lambda: any(v.reason == 'no plan' for v in stack.verdicts), 5.0,
                         "a 'no plan' verdict")
        ego = convert.ego_state_from_msg(egos[-1])
        pub.publish(convert.trajectory_msg(convert.stop_trajectory(ego, 0.5, horizon_s=20.0),
                                           ego.t_s))
        stack.spin_until(lambda: any(v.passed for v in stack.verdicts), 5.0, 'a passed plan')
        stack.spin_until(lambda: any(v.reason.startswith('stale: ') for v in stack.verdicts),
                         5.0, 'a stale verdict')
    reasons = {v.reason.split(':')[0] for v in stack.verdicts}
    assert reasons <= {'', 'no plan', 'stale', 'held'}, reasons
    # The first real-time tick (1 / rate_hz after the reset) may come before the gate's first
    # answer; from then on the sim follows the gate.
    assert stack.statuses[1].refused in ('', 'no trajectory')
    assert all(s.refused == '' for s in stack.statuses[2:])
