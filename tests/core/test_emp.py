"""The EM planner baseline: free road, overtaking, yielding, feasibility, obs only, determinism."""

import dataclasses
from functools import lru_cache

import numpy as np
import pytest
from scipy.optimize import minimize

from padai.decision.trajectory import check_trajectory
from padai.evaluation.rollout import run_episode
from padai.planners import ConstantSpeedPlanner, PLANNERS
from padai.planners.emp import EmPlanner
from padai.planners.emp_qp import box_qp, dense_qp
from padai.sim.simulator import Simulator
from padai.types import ObservedAgent, Outcome
from padai.world.scenario import load_scenario

SCENARIOS = ('overtake', 't_intersection', 'crossroad')


@lru_cache(maxsize=None)
def episode(name: str, mode: str, seed: int):
    """One EMP episode (cached: several tests look at the same runs)."""
    return run_episode(Simulator(load_scenario(name)), EmPlanner(), mode, seed)


def lane_limit(name: str) -> float:
    sc = load_scenario(name)
    return next(lane.speed_limit_mps for lane in sc.lanes if lane.lane_id == sc.ego.route[0])


def test_registered():
    assert PLANNERS['emp'].factory is EmPlanner and EmPlanner.name == 'emp'


# Slow: the overtake's episodes (the truck passed at length), shared through `episode`.
@pytest.mark.parametrize('name', [pytest.param('overtake', marks=pytest.mark.slow),
                                  't_intersection', 'crossroad'])
def test_free_road_reaches_goal_at_about_the_speed_limit(name):
    rec = episode(name, 'none', 0)
    assert rec.outcome is Outcome.SUCCESS
    v = np.array([st.ego.v_mps for st in rec.steps])
    limit = lane_limit(name)
    assert v.max() <= limit + 0.1  # never speeds
    cruise = v[len(v) // 2:]  # after speeding up (and, in the overtake, after the truck)
    assert cruise.min() >= 0.93 * limit
    assert all(st.refused is None for st in rec.steps)


@pytest.mark.slow
@pytest.mark.parametrize('seed', [0, 1])
def test_passes_the_slow_truck_in_the_opposing_lane_and_returns(seed):
    rec = episode('overtake', 'none', seed)
    assert rec.outcome is Outcome.SUCCESS
    sc = load_scenario('overtake')
    truck = 0  # the only agent in mode none
    ego_s = np.array([st.ego.s_m for st in rec.steps])
    ego_d = np.array([st.ego.d_m for st in rec.steps])
    truck_x = np.array([st.agent_states[truck, 0] for st in rec.steps])
    truck_s = truck_x + 50.0  # the east lane starts at x = -50
    gap = ego_s - truck_s
    # Ends well ahead of the truck: the ego's rear beyond the truck's front.
    assert gap[-1] > 0.5 * (12.0 + sc.ego.length_m) + 5.0
    # While alongside the truck the ego's centre is in the opposing lane (beyond d = 1.75 m),
    # its side clear of the truck's (half widths 0.95 + 1.25 m).
    alongside = np.abs(gap) < 0.5 * (12.0 + sc.ego.length_m)
    assert alongside.any()
    assert ego_d[alongside].min() > 0.95 + 1.25
    # Back in its own lane, centred, at the end; never beyond the opposing lane's centre much.
    assert abs(ego_d[-1]) < 0.1
    assert ego_d.max() < 3.5 + 0.3
    assert all(st.refused is None for st in rec.steps)


def crossing_case():
    """The crossroad without buildings: a slow car from the left, visible from the start,
    arrives at the conflict 1 s before the ego would at its entry speed and stays ~2.5 s
    (benchmark v1's timing at reset: the car is there from the first step)."""
    sc = load_scenario('v1/crossroad')
    spec = sc.modes['left'].agents[0]
    spec = dataclasses.replace(spec, desired_speed_mps=(3.0, 3.0),
                               arrival=dataclasses.replace(spec.arrival, offset_s=(-1.0, -1.0)))
    mode = dataclasses.replace(sc.modes['left'], agents=(spec,))
    return dataclasses.replace(sc, buildings=(), modes={'left': mode})


def test_yields_to_a_visible_crossing_car():
    sc = crossing_case()
    blind = run_episode(Simulator(sc), ConstantSpeedPlanner(), 'left', 0)
    assert blind.outcome is Outcome.COLLISION  # the car really is in the ego's way
    rec = run_episode(Simulator(sc), EmPlanner(), 'left', 0)
    assert rec.outcome is Outcome.SUCCESS
    assert rec.steps[0].observed.all()
    v = np.array([st.ego.v_mps for st in rec.steps])
    assert v.min() < v[0] - 1.5  # it braked for the car ...
    # ... and crossed the car's path (x = -1.75 +- 1) only once the car was out of its lane.
    ego_x = np.array([st.ego.x_m for st in rec.steps])
    car_y = np.array([st.agent_states[0, 1] for st in rec.steps])
    at_conflict = np.abs(ego_x + 1.75) < 1.0
    assert at_conflict.any()
    assert (car_y[at_conflict] < -1.75 - 0.5 * 4.6 - 0.95).all()


@pytest.mark.slow
@pytest.mark.parametrize('name', SCENARIOS)
def test_never_refused_in_any_mode(name):
    sc = load_scenario(name)
    for mode in sc.mode_names:
        rec = episode(name, mode, 1)
        assert [st.refused for st in rec.steps if st.refused is not None] == []
        assert rec.outcome is not Outcome.RUNNING


def test_uses_only_what_it_observes():
    """With a hidden car (mode left) the ego drives exactly as with none, until it sees it."""
    sc = load_scenario('crossroad')
    a = run_episode(Simulator(sc), EmPlanner(), 'none', 3)
    b = run_episode(Simulator(sc), EmPlanner(), 'left', 3)
    first_seen = next(k for k, st in enumerate(b.steps) if st.observed.any())
    assert first_seen > 10
    for sa, sb in zip(a.steps[:first_seen + 1], b.steps[:first_seen + 1]):
        assert sa.ego == sb.ego
    # Nor does it read the scenario's mode list (where hidden agents are specified).
    sim = Simulator(sc)
    obs = sim.reset('left', 3)
    bare = dataclasses.replace(obs, scenario=dataclasses.replace(sc, modes={}))
    plans = []
    for o in (obs, bare):
        planner = EmPlanner()
        planner.reset(sc)
        plans.append(planner.plan(o))
    np.testing.assert_array_equal(plans[0].x_m, plans[1].x_m)
    np.testing.assert_array_equal(plans[0].v_mps, plans[1].v_mps)


def test_same_seed_same_record():
    sc = load_scenario('t_intersection')
    a = run_episode(Simulator(sc), EmPlanner(), 'early', 4)
    b = run_episode(Simulator(load_scenario('t_intersection')), EmPlanner(), 'early', 4)
    assert [st.ego for st in a.steps] == [st.ego for st in b.steps]
    assert (a.outcome, a.reason) == (b.outcome, b.reason)


def test_plan_starts_at_the_ego_and_brakes_feasibly_when_it_cannot_avoid():
    sc = load_scenario('t_intersection')
    sim = Simulator(sc)
    obs = sim.reset('none', 0)
    planner = EmPlanner()
    planner.reset(sc)
    ego = obs.ego
    traj = planner.plan(obs)
    assert traj.t_s[0] == obs.t_s and len(traj) == 51
    np.testing.assert_allclose(np.diff(traj.t_s), 0.1)
    assert (traj.x_m[0], traj.y_m[0], traj.v_mps[0]) == (ego.x_m, ego.y_m, ego.v_mps)
    assert check_trajectory(traj, obs.t_s, sc.dt_s, np.array([ego.x_m, ego.y_m]),
                            sc.ego.limits) is None
    # A car standing in the ego lane 12 m ahead: stopping takes > 5 m/s^2 from ~9.5 m/s.
    wall = ObservedAgent(9, 'car', ego.x_m + 12.0, ego.y_m, 0.0, 0.0, 0.0, 4.6, 1.9,
                         np.zeros((1, 5)), 0.0)
    traj = planner.plan(dataclasses.replace(obs, agents=(wall,)))
    assert check_trajectory(traj, obs.t_s, sc.dt_s, np.array([ego.x_m, ego.y_m]),
                            sc.ego.limits) is None
    stop = np.flatnonzero(traj.v_mps < 1e-6)
    assert len(stop)  # it stops within the horizon ...
    assert traj.x_m[stop[0]] < wall.x_m - 0.5 * (4.6 + sc.ego.length_m)  # ... short of it
    assert traj.a_mps2.min() < -5.0


def test_box_qp_and_dense_qp_match_scipy():
    rng = np.random.default_rng(0)
    n = 40
    rows = np.concatenate([np.eye(n), 5.0 * np.diff(np.eye(n + 3), 3, axis=0)[:, 3:][:n]])
    hess, g = rows.T @ rows, rng.normal(size=n) * 5.0
    lo, hi = np.full(n, -0.5), np.full(n, 0.5)
    lo[10:20] = 0.3
    x = box_qp(hess, g, lo, hi, 3)
    ref = minimize(lambda z: 0.5 * z @ hess @ z - g @ z, np.clip(np.zeros(n), lo, hi),
                   jac=lambda z: hess @ z - g, bounds=list(zip(lo, hi)), method='L-BFGS-B',
                   options={'ftol': 1e-15, 'gtol': 1e-12, 'maxiter': 10000})
    assert ((x >= lo - 1e-12) & (x <= hi + 1e-12)).all()
    np.testing.assert_allclose(x, ref.x, atol=1e-5)
    m = rng.normal(size=(12, 12))
    hess, g = m @ m.T + np.eye(12), rng.normal(size=12)
    a_mat, b_vec = rng.normal(size=(80, 12)), rng.normal(size=80) - 2.0
    x = dense_qp(hess, g, a_mat, b_vec)
    ref = minimize(lambda z: 0.5 * z @ hess @ z + g @ z, np.zeros(12), method='SLSQP',
                   jac=lambda z: hess @ z + g, options={'ftol': 1e-12, 'maxiter': 500},
                   constraints=[{'type': 'ineq', 'fun': lambda z: a_mat @ z - b_vec}])
    assert (a_mat @ x - b_vec).min() > -1e-9
    np.testing.assert_allclose(x, ref.x, atol=1e-5)
    assert dense_qp(np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [-1.0, 0.0]]),
                    np.array([1.0, 0.0])) is None  # x >= 1 and x <= 0: infeasible
