"""The simulator: determinism, trajectory refusal, outcomes, and traffic that behaves."""

import dataclasses

import numpy as np
import pytest

from padai.decision.trajectory import Trajectory
from padai.evaluation.rollout import run_episode
from padai.planners import ConstantSpeedPlanner
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import IdmSpec, load_scenario
from padai.world.traffic import idm_accel


def records_equal(a, b):
    assert len(a.steps) == len(b.steps)
    for sa, sb in zip(a.steps, b.steps):
        assert sa.ego == sb.ego
        np.testing.assert_array_equal(sa.agent_ids, sb.agent_ids)
        np.testing.assert_array_equal(sa.agent_states, sb.agent_states)
        np.testing.assert_array_equal(sa.observed, sb.observed)
        np.testing.assert_array_equal(sa.visible_region, sb.visible_region)
    assert (a.outcome, a.reason) == (b.outcome, b.reason)


@pytest.mark.parametrize('name', ['overtake', 't_intersection', 'crossroad'])
def test_same_seed_same_run_bit_for_bit(name):
    sc = load_scenario(name)
    mode = sc.mode_names[-1]
    a = run_episode(Simulator(sc), ConstantSpeedPlanner(), mode, seed=7)
    b = run_episode(Simulator(load_scenario(name)), ConstantSpeedPlanner(), mode, seed=7)
    records_equal(a, b)
    c = run_episode(Simulator(sc), ConstantSpeedPlanner(), mode, seed=8)
    assert a.steps[5].ego != c.steps[5].ego  # another seed, another draw
    assert any(x.agent_states.shape != y.agent_states.shape
               or not np.array_equal(x.agent_states, y.agent_states)
               for x, y in zip(a.steps, c.steps))


def test_mode_drawn_from_the_seed_covers_all_modes():
    sim = Simulator(load_scenario('crossroad'))
    drawn = set()
    for seed in range(40):
        sim.reset(None, seed)
        drawn.add(sim.mode)
    assert drawn == set(sim.scenario.mode_names)


def hold(obs, v=None, dy=0.0, horizon=3.0):
    """A straight plan along +x from the ego at speed v (default: current)."""
    v = obs.ego.v_mps if v is None else v
    t = np.arange(0.0, horizon + 1e-9, 0.1)
    x = obs.ego.x_m + v * t
    return Trajectory(obs.t_s + t, x, obs.ego.y_m + dy * t, np.arctan2(dy, v) + 0 * t,
                      np.full_like(t, v), np.zeros_like(t))


def circle(obs, radius):
    """A left turn on a circle of `radius` at the current speed."""
    t = np.arange(0.0, 3.0 + 1e-9, 0.1)
    ang = obs.ego.v_mps * t / radius
    x = obs.ego.x_m + radius * np.sin(ang)
    y = obs.ego.y_m + radius * (1.0 - np.cos(ang))
    return Trajectory(obs.t_s + t, x, y, ang, np.full_like(t, obs.ego.v_mps), 0 * t)


@pytest.mark.parametrize('make, words', [
    (lambda o: None, 'no trajectory'),
    (lambda o: dataclasses.replace(hold(o), t_s=hold(o).t_s[:0], x_m=hold(o).x_m[:0],
                                   y_m=hold(o).y_m[:0], yaw_rad=hold(o).yaw_rad[:0],
                                   v_mps=hold(o).v_mps[:0], a_mps2=hold(o).a_mps2[:0]),
     'has 0 points'),
    (lambda o: dataclasses.replace(hold(o), x_m=np.where(np.arange(31) == 3, np.nan,
                                                         hold(o).x_m)), 'NaN'),
    (lambda o: dataclasses.replace(hold(o), t_s=hold(o).t_s[::-1].copy()), 'not strictly'),
    (lambda o: dataclasses.replace(hold(o), x_m=hold(o).x_m + 5.0), 'starts 5.00 m'),
    (lambda o: dataclasses.replace(hold(o), t_s=hold(o).t_s + 1.0), 'covers'),
    (lambda o: dataclasses.replace(hold(o), v_mps=np.linspace(o.ego.v_mps, 40.0, 31)),
     'acceleration'),
    (lambda o: dataclasses.replace(hold(o), v_mps=-hold(o).v_mps), 'reverses'),
    (lambda o: dataclasses.replace(hold(o), yaw_rad=np.linspace(0, 3, 31)), 'yaw disagrees'),
    (lambda o: circle(o, radius=3.0), 'curvature'),
    # Teleports (issue 15): a jump of 30 m between two samples whose speeds say 1 m; a plan
    # that is self-consistent at 300 m/s; one that starts 0.9 m ahead (within the start
    # tolerance) to gain 0.9 m every step.
    (lambda o: dataclasses.replace(hold(o), x_m=hold(o).x_m + 30.0 * (np.arange(31) >= 2)),
     'samples 1 and 2 are 30.95 m apart'),
    (lambda o: hold(o, v=300.0), 'moves the ego 30.00 m'),
    (lambda o: dataclasses.replace(hold(o), x_m=hold(o).x_m + 0.9), 'moves the ego'),
    (lambda o: dataclasses.replace(  # stands still and turns on the spot
        hold(o, v=0.0), yaw_rad=np.where(np.arange(31) > 0, -1.57, o.ego.yaw_rad)), 'yaw turns'),
])
def test_bad_trajectories_are_refused_and_the_ego_brakes_in_lane(make, words):
    sim = Simulator(load_scenario('crossroad'))
    obs = sim.reset('none', 0)
    v0, y0 = obs.ego.v_mps, obs.ego.y_m
    res = sim.step(make(obs))
    assert res.refused is not None and words in res.refused
    assert res.observation.ego.v_mps == pytest.approx(v0 - 4.0 * 0.1)  # fallback decel
    assert res.observation.ego.y_m == pytest.approx(y0)
    assert sim.record.steps[-1].refused == res.refused


def test_a_good_trajectory_is_followed_exactly():
    sim = Simulator(load_scenario('crossroad'))
    obs = sim.reset('none', 0)
    traj = hold(obs)
    res = sim.step(traj)
    assert res.refused is None
    x, y, _, v = traj.sample(0.1)
    assert (res.observation.ego.x_m, res.observation.ego.y_m) == pytest.approx((x, y))


def drive(name, mode, seed, plan):
    sim = Simulator(load_scenario(name))
    obs = sim.reset(mode, seed)
    while True:
        res = sim.step(plan(obs))
        obs = res.observation
        if res.outcome is not Outcome.RUNNING:
            return sim, res


def test_lane_keeping_ego_rear_ends_the_truck():
    sim, res = drive('overtake', 'none', 0, hold)
    assert res.outcome is Outcome.COLLISION and res.reason == 'collision with agent 1'


def test_stopping_ego_times_out_at_the_intersection():
    sim, res = drive('crossroad', 'none', 0, lambda o: hold(o, v=max(0.0, o.ego.v_mps - 0.5)))
    assert res.outcome is Outcome.TIMEOUT
    assert res.observation.t_s == pytest.approx(sim.scenario.timeout_s)


def test_steering_off_the_road_is_offroad():
    sim, res = drive('crossroad', 'none', 0, lambda o: hold(o, dy=-1.5))
    assert res.outcome is Outcome.OFFROAD


def test_constant_speed_ego_reaches_the_goal_when_nobody_is_hidden():
    for name in ('overtake', 't_intersection', 'crossroad'):
        rec = run_episode(Simulator(load_scenario(name)), ConstantSpeedPlanner(), 'none', 3)
        assert rec.outcome is Outcome.SUCCESS, (name, rec.reason)


def test_following_the_truck_reaches_the_goal_before_the_timeout():
    """The conservative way (stay behind the truck) fits within the overtake's timeout."""
    sc = load_scenario('overtake')
    slowest = sc.agents[0].desired_speed_mps[0]
    truck_rear_start = sc.agents[0].start_s_m[0] - 0.5 * sc.agents[0].length_m
    # The ego's front stays 5 m behind the truck's rear, its centre reaches the goal...
    needed = (sc.ego.goal_s_m + 0.5 * sc.ego.length_m + 5.0 - truck_rear_start) / slowest
    assert needed < sc.timeout_s


def test_idm_stops_its_minimum_gap_behind_a_stopped_obstacle():
    p = IdmSpec()
    s, v, obstacle = 0.0, 12.0, 150.0
    for _ in range(600):
        acc = idm_accel(v, 12.0, obstacle - s, v, p)
        v_new = max(0.0, v + acc * 0.1)
        s += 0.5 * (v + v_new) * 0.1
        v = v_new
    assert v < 0.05
    assert obstacle - s == pytest.approx(p.min_gap_m, abs=0.3)


def test_yielding_agent_waits_at_its_stop_line_while_the_ego_passes():
    sc = load_scenario('t_intersection')
    sim = Simulator(sc)
    for seed in range(4):
        rec = run_episode(sim, ConstantSpeedPlanner(), 'yielding', seed)
        assert rec.outcome is Outcome.SUCCESS
        agent = sim.traffic.agents[0]
        stop_y = agent.route.position(agent.spec.stop_line_s_m)[1]
        # When the ego's centre crosses the agent's lane, the agent's front is behind its line.
        crossing = next(st for st in rec.steps if st.ego.x_m >= 1.75)
        k = list(crossing.agent_ids).index(agent.agent_id)
        front_y = crossing.agent_states[k, 1] + 0.5 * agent.spec.length_m
        assert front_y <= stop_y + 1e-6
        assert crossing.agent_states[k, 3] < 0.6 * agent.desired_speed_mps  # it slowed down
        assert agent.committed  # then it went


def test_a_yielding_driver_over_its_line_while_it_must_wait_stops_there():
    """A yielding driver that has crept past its stop line while the ego is close does not
    take that as leave to go (it used to, and drove into the ego); it goes once the ego is
    through."""
    sim = Simulator(load_scenario('t_intersection'))
    obs = sim.reset('yielding', 0)
    ego = ConstantSpeedPlanner()
    ego.reset(sim.scenario)
    while not sim.traffic.active():
        obs = sim.step(ego.plan(obs)).observation
    agent = sim.traffic.active()[0]
    agent.s_m = agent.spec.stop_line_s_m - 0.5 * agent.spec.length_m + 0.3  # 0.3 m over
    agent.v_mps = 1.5
    s_over = agent.s_m
    while True:
        res = sim.step(ego.plan(obs))
        obs = res.observation
        if obs.ego.x_m < -8.0:  # the ego is close: it waits where it is
            assert not agent.committed and agent.s_m < s_over + 0.5
        if res.outcome is not Outcome.RUNNING:
            break
    assert res.outcome is Outcome.SUCCESS and agent.committed  # and went after the ego


@pytest.mark.slow
def test_hidden_agents_are_dangerous_for_the_blind_ego():
    """In every mode with a hidden agent, the constant-speed ego collides in a clear share."""
    for name in ('overtake', 't_intersection', 'crossroad'):
        sc = load_scenario(name)
        sim = Simulator(sc)
        for mode in sc.mode_names:
            if not sc.modes[mode].agents or mode == 'yielding':
                continue
            hits = sum(run_episode(sim, ConstantSpeedPlanner(), mode, seed).outcome
                       is Outcome.COLLISION for seed in range(10))
            assert hits >= 2, (name, mode, hits)


def test_a_trajectory_changed_in_place_after_it_passed_is_checked_again():
    """The simulator checks a reused trajectory's shape once (`Simulator._check`), its timing
    at every step; writing into its arrays afterwards is seen, as a fresh one would be."""
    sim = Simulator(load_scenario('crossroad'))
    obs = sim.reset('none', 0)
    short = hold(obs, horizon=0.3)  # covers [0, 0.3] s
    assert [sim.step(short).refused for _ in range(3)] == [None, None, None]
    assert sim.step(short).refused.startswith('trajectory covers')  # now 0.3 s: too short
    traj = hold(sim.step(None).observation, horizon=3.0)
    assert sim.step(traj).refused is None
    traj.v_mps[10:] = -1.0  # reversing, written into the arrays it passed with
    assert sim.step(traj).refused == 'trajectory reverses (negative speed)'
