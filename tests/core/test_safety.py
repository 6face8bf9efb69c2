"""The safety interaction mechanism: RSS on short-term predictions, termination, fallback."""

import numpy as np
import pytest

from padai.decision.primitives import frenet_state, generate
from padai.decision.safety import proper_response, SafetyMechanism
from padai.learning.env import execute
from padai.prediction.predictor import ConstantVelocityPredictor
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario


def drive_at_constant_speed(name, mode, seed, mechanism, t_exec_s=1.0):
    """Decisions every t_exec_s: back to the entry speed in lane (as fast as a feasible
    primitive allows), under the mechanism or not."""
    sc = load_scenario(name)
    sim = Simulator(sc)
    obs = sim.reset(mode, seed)
    v0 = obs.ego.v_mps
    decisions = []
    while True:
        target = min(v0, obs.ego.v_mps + 3.0)
        prim = generate(frenet_state(obs.ego, obs.road.route_path), target, 0.0,
                        obs.road.route_path, obs.t_s, sc.ego.limits)
        ex = execute(sim, obs, prim, t_exec_s, mechanism)
        decisions.append(ex)
        obs = ex.result.observation
        if ex.result.outcome is not Outcome.RUNNING:
            return sim, decisions


def first_collision_seed(name, mode):
    for seed in range(30):
        sim, dec = drive_at_constant_speed(name, mode, seed, None)
        if dec[-1].result.outcome is Outcome.COLLISION:
            return seed
    raise AssertionError('no collision to construct the case from')


@pytest.mark.parametrize('name, mode', [('crossroad', 'right'), ('t_intersection', 'late')])
def test_mechanism_terminates_the_primitive_when_an_agent_emerges(name, mode):
    seed = first_collision_seed(name, mode)
    mech = SafetyMechanism(ConstantVelocityPredictor())
    sim, decisions = drive_at_constant_speed(name, mode, seed, mech)
    risky = [d for d in decisions if d.risky]
    assert risky, 'the emerging agent never triggered the mechanism'
    first = risky[0]
    hidden_id = max(a.agent_id for a in sim.traffic.agents)
    assert first.verdict.agent_id == hidden_id
    assert first.verdict.rule == 'crossing_conflict'
    assert first.reason.startswith('RSS') and not first.fully_executed
    # Before the agent emerged every decision ran in full and was not risky.
    k = decisions.index(first)
    assert all(d.fully_executed and not d.risky for d in decisions[:k])
    # After the termination the ego brakes (proper response).
    steps = sim.record.steps
    t_trigger = first.result.observation.t_s
    after = [st.ego.v_mps for st in steps if t_trigger - 0.05 <= st.t_s <= t_trigger + 1.0]
    assert after[-1] < after[0] - 1.0


def test_no_agents_means_nothing_to_check():
    sc = load_scenario('crossroad')
    sim = Simulator(sc)
    obs = sim.reset('none', 0)
    mech = SafetyMechanism(ConstantVelocityPredictor())
    prim = generate(frenet_state(obs.ego, obs.road.route_path), 12.0, 0.0, obs.road.route_path,
                    obs.t_s, sc.ego.limits)
    assert mech.check(prim.trajectory(), obs, 4.8, 1.9).safe
    ex = execute(sim, obs, prim, 1.0, mech)
    assert ex.fully_executed and not ex.risky and ex.steps == 10


def test_closing_on_the_truck_is_unsafe_and_following_it_is_not():
    sc = load_scenario('overtake')
    sim = Simulator(sc)
    obs = sim.reset('none', 0)
    mech = SafetyMechanism(ConstantVelocityPredictor())
    path = obs.road.route_path
    fast = generate(frenet_state(obs.ego, path), 15.0, 0.0, path, obs.t_s, sc.ego.limits)
    # Drive up to the truck first, then ask again.
    for _ in range(12):
        obs = sim.step(fast.trajectory()).observation if _ == 0 else sim.step(
            generate(frenet_state(obs.ego, path), 15.0, 0.0, path, obs.t_s,
                     sc.ego.limits).trajectory()).observation
    closing = generate(frenet_state(obs.ego, path), 15.0, 0.0, path, obs.t_s, sc.ego.limits)
    verdict = mech.check(closing.trajectory(), obs, 4.8, 1.9)
    assert not verdict.safe and verdict.rule == 'longitudinal_same_direction'
    assert verdict.agent_id == 1
    stop = proper_response(obs, mech.params.brake_min_mps2)
    assert np.all(np.diff(stop.v_mps) <= 1e-9)


def test_infeasible_primitive_is_never_executed():
    sc = load_scenario('crossroad')
    sim = Simulator(sc)
    obs = sim.reset('none', 0)
    prim = generate(frenet_state(obs.ego, obs.road.route_path), 40.0, 0.0, obs.road.route_path,
                    obs.t_s, sc.ego.limits)
    assert prim.infeasible is not None
    ex = execute(sim, obs, prim, 1.0, SafetyMechanism(ConstantVelocityPredictor()))
    assert ex.risky and ex.reason == prim.infeasible
    assert ex.result.observation.ego.v_mps < obs.ego.v_mps  # it braked instead


@pytest.mark.slow
def test_mechanism_never_adds_collisions_to_the_blind_ego():
    """It cannot save an ego that is already committed when a car emerges late, but braking on
    its verdicts must never cause a collision that driving on would have avoided."""
    mech = SafetyMechanism(ConstantVelocityPredictor())
    for mode in ('left', 'right'):
        for seed in range(6):
            with_mech = drive_at_constant_speed('crossroad', mode, seed, mech)[1]
            without = drive_at_constant_speed('crossroad', mode, seed, None)[1]
            if with_mech[-1].result.outcome is Outcome.COLLISION:
                assert without[-1].result.outcome is Outcome.COLLISION, (mode, seed)


def test_stopping_trajectory_brakes_to_a_standstill_along_its_placement():
    from padai.decision.trajectory import stopping_trajectory

    seen = {}

    def along_x(tau, s, v):
        seen.update(tau=tau, s=s, v=v)
        return 5.0 + s, np.zeros_like(s), np.zeros_like(s)

    traj = stopping_trajectory(2.0, 6.0, 4.0, along_x, s0_m=1.0)  # stops after 1.5 s
    assert traj.t_s[0] == 2.0 and traj.t_s[-1] == pytest.approx(5.0) and len(traj) == 31
    np.testing.assert_allclose(traj.v_mps, np.maximum(6.0 - 4.0 * seen['tau'], 0.0))
    assert seen['s'][0] == 1.0 and seen['s'][-1] == pytest.approx(1.0 + 6.0 ** 2 / (2 * 4.0))
    np.testing.assert_array_equal(traj.x_m, 5.0 + seen['s'])
    assert (traj.a_mps2[:15] == -4.0).all() and (traj.a_mps2[15:] == 0.0).all()
    with pytest.raises(ValueError, match='deceleration > 0'):
        stopping_trajectory(0.0, 6.0, 0.0, along_x)


def _crossing_zone_whole_ray(path, d_ego, pred, look_m):
    """The crossing zone as it was computed before the chunked projection: the whole ray."""
    c, s = np.cos(pred.yaw_rad[0]), np.sin(pred.yaw_rad[0])
    ray = np.arange(0.0, look_m, 0.5)
    s_r, d_r = path.project(np.stack([pred.x_m[0] + c * ray, pred.y_m[0] + s * ray], axis=1))
    side = np.sign(d_r - d_ego)
    change = np.flatnonzero(side[:-1] * side[1:] <= 0)
    if len(change) == 0:
        return None
    k = int(change[0])
    w = (d_ego - d_r[k]) / (d_r[k + 1] - d_r[k]) if d_r[k + 1] != d_r[k] else 0.0
    return float(s_r[k] + w * (s_r[k + 1] - s_r[k]))


@pytest.mark.parametrize('name', ['t_intersection', 'crossroad', 'overtake'])
def test_the_chunked_crossing_zone_equals_the_whole_ray(name):
    """Same float for every start, heading and look distance, crossing or not, including
    crossings at chunk boundaries."""
    from padai.decision.safety import _crossing_zone
    from padai.prediction.predictor import Prediction
    from padai.world.road import build_road

    sc = load_scenario(name)
    path = build_road(sc).route_path
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(300):
        x, y = path.position(rng.uniform(0.0, path.length), rng.uniform(-40.0, 40.0))
        yaw = rng.uniform(-np.pi, np.pi)
        pred = Prediction(1, np.zeros(1), np.array([x]), np.array([y]), np.array([yaw]),
                          np.array([10.0]), 4.5, 1.8)
        d_ego, look = rng.uniform(-2.0, 2.0), float(rng.choice([0.5, 12.0, 12.5, 60.0]))
        want = _crossing_zone_whole_ray(path, d_ego, pred, look)
        assert _crossing_zone(path, d_ego, x, y, yaw, look) == want
        found += want is not None
    assert found > 30


# --- The proper response in a conflict zone (issue 14): never stop inside a crossing ----------

def _junction(ego_before_zone_m, v_mps, agent_back_m=15.0):
    """A T-intersection observation with the ego `ego_before_zone_m` before the point where a
    crossing car's straight path cuts the ego's route, the car `agent_back_m` from it."""
    from dataclasses import replace

    from padai.types import ObservedAgent

    sc = load_scenario('t_intersection')
    obs = Simulator(sc).reset('none', 0)
    path = obs.road.route_path
    s_z = 150.0
    h = float(path.heading(s_z))
    zx, zy = path.position(s_z, 0.0)
    side = h + np.pi / 2
    car = ObservedAgent(7, 'car', float(zx - agent_back_m * np.cos(side)),
                        float(zy - agent_back_m * np.sin(side)), side, 10.0, 0.0, 4.8, 1.9,
                        np.zeros((1, 5)), 0.0)
    s = s_z - ego_before_zone_m
    ex, ey = path.position(s, 0.0)
    ego = replace(obs.ego, x_m=float(ex), y_m=float(ey), yaw_rad=float(path.heading(s)),
                  v_mps=v_mps, s_m=s, d_m=0.0)
    return sc, replace(obs, ego=ego, agents=(car,))


def _stop_s(traj, obs):
    return float(obs.road.route_path.project_point(traj.x_m[-1], traj.y_m[-1], obs.ego.s_m)[0])


def test_conflict_zone_of_a_crossing_car_spans_the_ego_body_and_the_car_width():
    from padai.decision.safety import ConflictZone

    sc, obs = _junction(20.0, 8.0)
    (zone,) = SafetyMechanism(ConstantVelocityPredictor()).conflict_zones(obs, 4.8, 1.9)
    half = 0.5 * 4.8 + 0.5 * 1.9
    assert isinstance(zone, ConflictZone) and zone.agent_id == 7 and not zone.occupied
    assert zone.enter_s_m == pytest.approx(150.0 - half, abs=0.3)
    assert zone.leave_s_m - zone.enter_s_m == pytest.approx(2 * half)
    _, inside = _junction(20.0, 8.0, agent_back_m=1.0)
    (zone,) = SafetyMechanism(ConstantVelocityPredictor()).conflict_zones(inside, 4.8, 1.9)
    assert zone.occupied


@pytest.mark.parametrize('before_m, v_mps, back_m, expect', [
    (20.0, 8.0, 15.0, 'brake'),      # stops before the zone at b_min: the response is unchanged
    (9.5, 8.0, 15.0, 'brake_max'),   # b_min would stop inside, the ego's limit stops before it
    (5.0, 8.0, 30.0, 'clear'),       # committed: no braking stops it before the zone
    (0.0, 0.5, 30.0, 'clear'),       # at a crawl inside the zone: it drives out
    (5.0, 8.0, 15.0, 'enter'),       # committed, but the car arrives before it could clear
])
def test_the_proper_response_never_stops_inside_a_conflict_zone_it_can_clear(
        before_m, v_mps, back_m, expect):
    from padai.decision.safety import response_plan, ZONE_MARGIN_M
    from padai.decision.trajectory import check_trajectory, step_reach_m

    sc, obs = _junction(before_m, v_mps, back_m)
    mech = SafetyMechanism(ConstantVelocityPredictor())
    (zone,) = zones = mech.conflict_zones(obs, sc.ego.length_m, sc.ego.width_m)
    b_min, limits = mech.params.brake_min_mps2, sc.ego.limits
    old = proper_response(obs, b_min)
    new = proper_response(obs, b_min, zones=zones, limits=limits)
    decel, clear = response_plan(obs.ego.s_m, v_mps, b_min, zones, limits)
    stop = _stop_s(new, obs)
    assert new.v_mps[-1] == 0.0
    if expect != 'enter':
        assert (stop <= zone.enter_s_m - ZONE_MARGIN_M + 1e-6
                or stop >= zone.leave_s_m + ZONE_MARGIN_M)
    xy = np.array([obs.ego.x_m, obs.ego.y_m])
    assert check_trajectory(new, obs.t_s, sc.dt_s, xy, limits,
                            reach_m=step_reach_m(v_mps, sc.dt_s, limits)) is None
    if expect == 'brake':
        assert (decel, clear) == (b_min, None)
        for a, b in zip(old.__dict__.values(), new.__dict__.values()):
            np.testing.assert_array_equal(a, b)
    elif expect == 'brake_max':
        assert (decel, clear) == (limits.brake_max_mps2, None)
        assert zone.enter_s_m - ZONE_MARGIN_M < _stop_s(old, obs) < zone.leave_s_m  # the old flaw
    elif expect == 'enter':  # braking at the limit enters it least
        assert (decel, clear) == (limits.brake_max_mps2, None)
        assert zone.enter_s_m - ZONE_MARGIN_M < stop < _stop_s(old, obs)
    else:
        assert decel == b_min and clear == pytest.approx(zone.leave_s_m + ZONE_MARGIN_M)
        braking = int(np.argmax(new.a_mps2 < 0.0))
        s_brake = obs.road.route_path.project_point(new.x_m[braking], new.y_m[braking],
                                                    obs.ego.s_m)[0]
        assert s_brake >= clear - 0.35  # within a sample's travel of the clearing point
        assert np.all(np.diff(new.v_mps[:braking]) >= -1e-9)  # no speed lost before it
        assert _stop_s(old, obs) < zone.leave_s_m  # braking alone stops inside it


def test_an_occupied_zone_is_never_driven_into():
    from padai.decision.safety import response_plan

    sc, obs = _junction(5.0, 8.0, agent_back_m=1.0)
    mech = SafetyMechanism(ConstantVelocityPredictor())
    zones = mech.conflict_zones(obs, sc.ego.length_m, sc.ego.width_m)
    assert response_plan(obs.ego.s_m, 8.0, mech.params.brake_min_mps2, zones,
                         sc.ego.limits) == (sc.ego.limits.brake_max_mps2, None)


def test_chained_zones_are_cleared_together():
    """The braking after the first zone would end in the second: both are cleared."""
    from padai.decision.safety import ConflictZone, response_plan, ZONE_MARGIN_M
    from padai.world.scenario import VehicleLimits

    limits = VehicleLimits(3.5, 8.0, 0.3, 4.0)
    first, second = ConflictZone(1, 10.0, 16.0, 5.0), ConflictZone(2, 20.0, 26.0, 5.0)
    assert response_plan(9.0, 8.0, 4.0, (second, first), limits) == \
        (4.0, 26.0 + ZONE_MARGIN_M)
    assert response_plan(9.0, 8.0, 4.0, (first, ConflictZone(2, 60.0, 66.0, 0.0)), limits) == \
        (4.0, 16.0 + ZONE_MARGIN_M)
    # The second car arrives before the ego could leave its zone (2.1 s at 8 m/s): the limit.
    assert response_plan(9.0, 8.0, 4.0, (first, ConflictZone(2, 20.0, 26.0, 2.3)), limits) == \
        (8.0, None)
    assert response_plan(30.0, 8.0, 4.0, (first, second), limits) == (4.0, None)  # behind it


def test_clearing_trajectory_accelerates_holds_then_brakes():
    from padai.decision.trajectory import clearing_trajectory

    def along_x(tau, s, v):
        return s, np.zeros_like(s), np.zeros_like(s)

    traj = clearing_trajectory(1.0, 1.0, 3.0, 2.0, 10.0, 4.0, along_x, s0_m=0.0)
    # 1 s of acceleration to 3 m/s (2 m), 8 m at 3 m/s (2.67 s), 0.75 s of braking (1.125 m).
    assert traj.t_s[-1] >= 1.0 + 1.0 + 8.0 / 3.0 + 0.75
    assert traj.x_m[-1] == pytest.approx(10.0 + 9.0 / 8.0)
    assert traj.v_mps[-1] == 0.0 and traj.v_mps.max() == pytest.approx(3.0)
    np.testing.assert_allclose(np.diff(traj.x_m) / 0.1,
                               0.5 * (traj.v_mps[1:] + traj.v_mps[:-1]), atol=0.06)
    fast = clearing_trajectory(0.0, 9.0, 3.0, 2.0, 10.0, 4.0, along_x)
    assert fast.v_mps[0] == 9.0 and fast.a_mps2[0] == 0.0  # a faster ego keeps its speed
    with pytest.raises(ValueError, match='deceleration > 0'):
        clearing_trajectory(0.0, 1.0, 3.0, 0.0, 10.0, 4.0, along_x)


def test_the_late_car_at_the_t_intersection_no_longer_hits_the_braking_ego():
    """Benchmark v2, `late`, seed 1014: the shipped policy's primitive is terminated 6 m before
    the zone of the car that emerges; braking at b_min stopped the ego at the zone's edge and
    the car hit it (recorded in results/superseded/); the response now brakes at the ego's
    limit and stops before the zone."""
    from padai.evaluation.rollout import run_episode
    from padai.planners import make_planner

    sc = load_scenario('t_intersection')
    record = run_episode(Simulator(sc), make_planner('padai', 'models/t_intersection/policy.pt'),
                         'late', 1014)
    assert record.outcome is Outcome.SUCCESS


def test_a_car_stopped_across_the_ego_lane_past_its_line_is_still_a_conflict():
    """A crossing car whose centre is past the ego's line but whose body is still over the
    ego's lane (a yielding car that overshot and stopped there): its zone is where it is,
    occupied, and driving on towards it is unsafe. Before, its straight path never crossed
    the ego's line ahead of it, so the mechanism ignored it and the ego drove into it."""
    from dataclasses import replace

    from padai.decision.primitives import frenet_state, generate

    sc, obs = _junction(12.0, 8.0, agent_back_m=-1.5)
    obs = replace(obs, agents=(replace(obs.agents[0], v_mps=0.0),))
    mech = SafetyMechanism(ConstantVelocityPredictor())
    (zone,) = mech.conflict_zones(obs, sc.ego.length_m, sc.ego.width_m)
    assert zone.occupied and zone.enter_s_m < 150.0 < zone.leave_s_m
    path = obs.road.route_path
    drive_on = generate(frenet_state(obs.ego, path), 8.0, 0.0, path, obs.t_s, sc.ego.limits)
    verdict = mech.check(drive_on.trajectory(), obs, sc.ego.length_m, sc.ego.width_m)
    assert not verdict.safe and verdict.rule == 'crossing_conflict' and verdict.agent_id == 7
    _, clear = _junction(12.0, 8.0, agent_back_m=-4.0)  # its rear has left the ego's lane
    assert mech.conflict_zones(replace(clear, agents=(replace(clear.agents[0], v_mps=0.0),)),
                               sc.ego.length_m, sc.ego.width_m) == ()


def _pulled_out(d_m, v_mps, truck_ahead_m, yaw_rel_rad=0.1, truck_mps=5.0):
    """An overtake observation with the ego pulled out to `d_m` left of its lane's centre at
    `v_mps`, heading `yaw_rel_rad` left of the road, the truck `truck_ahead_m` ahead (centre to
    centre; negative: behind) in the ego's lane at `truck_mps`, an oncoming car in the other
    lane 60 m ahead."""
    from dataclasses import replace

    from padai.types import ObservedAgent

    sc = load_scenario('overtake')
    obs = Simulator(sc).reset('none', 0)
    path = obs.road.route_path
    s = 120.0
    ex, ey = path.position(s, d_m)
    h = float(path.heading(s))
    ego = replace(obs.ego, x_m=float(ex), y_m=float(ey), yaw_rad=h + yaw_rel_rad, v_mps=v_mps,
                  a_mps2=0.0, s_m=s, d_m=d_m)

    def agent(agent_id, cls, ahead_m, d, yaw, v, length):
        x, y = path.position(s + ahead_m, d)
        return ObservedAgent(agent_id, cls, float(x), float(y), yaw, v, 0.0, length, 2.0,
                             np.zeros((1, 5)), 0.0)

    agents = (agent(1, 'truck', truck_ahead_m, 0.0, h, truck_mps, 12.0),
              agent(3, 'car', 60.0, 3.5, h + np.pi, 15.0, 4.8))
    return sc, replace(obs, ego=ego, agents=agents)


def test_an_ego_in_the_oncoming_lane_steers_back_into_its_free_lane():
    """The overtake variant's collision (`overtake_long_fast_truck`, `several`, seed 1011):
    the response used to stop the ego where it was, half in the oncoming lane. With its own
    lane free up to the truck it now steers back to the lane's centre, braking no harder than
    lets it get there, within the curvature limit, and stands still in its lane."""
    from padai.decision.safety import lane_return
    from padai.decision.trajectory import check_trajectory

    sc, obs = _pulled_out(1.7, 8.0, truck_ahead_m=40.0)
    assert lane_return(obs, sc.ego.limits, 4.0) is not None
    resp = proper_response(obs, 4.0, horizon_s=12.0, limits=sc.ego.limits)
    path = obs.road.route_path
    d = [path.project_point(x, y, obs.ego.s_m)[1] for x, y in zip(resp.x_m, resp.y_m)]
    assert d[0] == pytest.approx(1.7, abs=1e-9)
    assert abs(d[-1]) < 1e-6 and resp.v_mps[-1] == 0.0
    assert np.all(np.diff(resp.v_mps) <= 1e-9)  # it only brakes
    assert check_trajectory(resp, obs.t_s, sc.dt_s, np.array([obs.ego.x_m, obs.ego.y_m]),
                            sc.ego.limits) is None
    # Without the limits (the plain RSS response) the offset only settles: no return.
    plain = proper_response(obs, 4.0, horizon_s=12.0)
    assert path.project_point(plain.x_m[-1], plain.y_m[-1], obs.ego.s_m)[1] > 1.7


def test_no_return_into_a_lane_taken_by_the_truck_or_from_the_own_lane():
    from padai.decision.safety import lane_return

    sc, beside = _pulled_out(2.5, 6.0, truck_ahead_m=5.0)  # alongside the truck
    assert lane_return(beside, sc.ego.limits, 4.0) is None
    sc, in_lane = _pulled_out(0.3, 8.0, truck_ahead_m=40.0, yaw_rel_rad=0.0)
    assert lane_return(in_lane, sc.ego.limits, 4.0) is None
    # Then the response is the one of before, bit for bit.
    for obs in (beside, in_lane):
        a = proper_response(obs, 4.0, limits=sc.ego.limits)
        b = proper_response(obs, 4.0)
        for name in ('t_s', 'x_m', 'y_m', 'yaw_rad', 'v_mps', 'a_mps2'):
            assert np.array_equal(getattr(a, name), getattr(b, name))
    sc, crawling = _pulled_out(1.7, 0.5, truck_ahead_m=40.0)
    assert lane_return(crawling, sc.ego.limits, 4.0) is None
    # Behind a vehicle ahead: only where the ego stops short of where that one could stop.
    sc, standing = _pulled_out(1.7, 8.0, truck_ahead_m=15.0, truck_mps=0.0)
    assert lane_return(standing, sc.ego.limits, 4.0) is None
    sc, moving = _pulled_out(1.7, 8.0, truck_ahead_m=15.0, truck_mps=15.0)
    assert lane_return(moving, sc.ego.limits, 4.0) is not None
    # Passed: back in front of a slow vehicle with room to stop behind the ego, not in front
    # of a fast one.
    sc, passed_slow = _pulled_out(1.7, 8.0, truck_ahead_m=-14.0, truck_mps=5.0)
    assert lane_return(passed_slow, sc.ego.limits, 4.0) is not None
    sc, passed_fast = _pulled_out(1.7, 8.0, truck_ahead_m=-14.0, truck_mps=15.0)
    assert lane_return(passed_fast, sc.ego.limits, 4.0) is None


def test_the_overtake_variant_collision_is_gone():
    """`overtake_long_fast_truck`, `several`, seed 1011 with the shipped policy: a collision
    before the lane return (docs/variants.md), a success with it."""
    from padai.evaluation.rollout import run_episode
    from padai.planners import make_planner

    sc = load_scenario('variants/overtake_long_fast_truck')
    record = run_episode(Simulator(sc), make_planner('padai', 'models/overtake/policy.pt'),
                         'several', 1011)
    assert record.outcome is Outcome.SUCCESS


# --- Phantom vehicles in the hidden space (SafetyConfig.phantom_speed_factor) -----------------

def _phantom_mechanism(factor=1.15):
    from padai.decision.safety import SafetyConfig

    return SafetyMechanism(ConstantVelocityPredictor(), SafetyConfig(phantom_speed_factor=factor))


def test_a_phantom_stands_where_the_side_road_goes_out_of_view():
    from dataclasses import replace

    from padai.decision.safety import PHANTOM_ID

    obs = Simulator(load_scenario('t_intersection')).reset('none', 0)
    (ph,) = _phantom_mechanism().phantoms(obs)
    assert ph.agent_id == PHANTOM_ID and ph.v_mps == pytest.approx(1.15 * 13.9)  # the side road's
    assert ph.x_m == pytest.approx(1.75) and ph.y_m < -5.5  # on the side road, past the corner
    assert ph.yaw_rad == pytest.approx(np.pi / 2)  # northbound, towards the ego lane
    import shapely
    assert not shapely.contains_xy(shapely.Polygon(obs.visible_region), ph.x_m, ph.y_m)
    assert shapely.contains_xy(shapely.Polygon(obs.visible_region), ph.x_m, ph.y_m + 1.0)
    assert _phantom_mechanism(0.0).phantoms(obs) == ()  # the paper's mechanism: none
    everything = np.array([[-500.0, -500.0], [500.0, -500.0], [500.0, 500.0], [-500.0, 500.0]])
    assert _phantom_mechanism().phantoms(replace(obs, visible_region=everything)) == ()


@pytest.mark.parametrize('v_mps, safe', [(12.0, False), (3.0, True)])
def test_a_hidden_side_road_limits_the_speed_into_the_junction(v_mps, safe):
    """8 m before the zone with the side road hidden 5 m below the ego lane and nobody seen: a
    car could come out of the hidden part at 1.15 x 13.9 m/s, so only a speed the ego can
    still stop from (at RSS's b_max) is safe; without phantoms there is nothing to check."""
    from padai.decision.safety import PHANTOM_ID

    sc, obs = _junction(8.0 + 0.5 * 4.8 + 0.5 * 1.8, v_mps)
    obs = type(obs)(**{**obs.__dict__, 'agents': ()})
    prim = generate(frenet_state(obs.ego, obs.road.route_path), v_mps, 0.0, obs.road.route_path,
                    obs.t_s, sc.ego.limits)
    verdict = _phantom_mechanism().check(prim.trajectory(), obs, sc.ego.length_m, sc.ego.width_m)
    assert verdict.safe is safe
    if not safe:
        assert verdict.agent_id == PHANTOM_ID and verdict.rule == 'crossing_conflict'
    assert SafetyMechanism(ConstantVelocityPredictor()).check(
        prim.trajectory(), obs, sc.ego.length_m, sc.ego.width_m).safe
    (zone,) = _phantom_mechanism().conflict_zones(obs, sc.ego.length_m, sc.ego.width_m)
    assert zone.agent_id == PHANTOM_ID and zone.enter_s_m > obs.ego.s_m  # the response sees it


def test_a_policy_trained_with_phantoms_plans_with_them(tmp_path):
    """The checkpoint's env settings carry the option to the Pad-AI planner's mechanism."""
    from dataclasses import replace

    from padai.decision.policy_io import EnvConfig
    from padai.decision.safety import SafetyConfig
    from padai.model.checkpoint import initial_checkpoint
    from padai.planners import PadaiPlanner

    env = replace(EnvConfig(scenario='t_intersection'),
                  safety=SafetyConfig(phantom_speed_factor=1.15))
    planner = PadaiPlanner(str(initial_checkpoint(tmp_path / 'p.pt', env)), backend='torch')
    assert planner.mechanism.config.phantom_speed_factor == 1.15
    sim = Simulator(load_scenario('t_intersection'))
    planner.reset(sim.scenario)
    obs = sim.reset('none', 0)
    sim.step(planner.plan(obs))
    assert len(planner.mechanism.phantoms(obs)) == 1


# --- Phantoms with memory (SafetyConfig.phantom_memory: SOAP's shadows) ----------------------

def _memory_mechanism():
    from padai.decision.safety import SafetyConfig

    return SafetyMechanism(ConstantVelocityPredictor(),
                           SafetyConfig(phantom_speed_factor=1.15, phantom_memory=True))


def test_a_phantom_with_memory_is_hidden_whole_at_the_edge_of_the_view():
    import shapely

    from padai.decision.safety import PHANTOM_LENGTH_M

    obs = Simulator(load_scenario('t_intersection')).reset('none', 0)
    (ph,) = _memory_mechanism().phantoms(obs)
    assert ph.v_mps == pytest.approx(1.15 * 13.9)  # the side road, hidden far out: any speed
    assert ph.x_m == pytest.approx(1.75) and ph.yaw_rad == pytest.approx(np.pi / 2)
    region = shapely.Polygon(obs.visible_region)
    front = ph.y_m + 0.5 * PHANTOM_LENGTH_M  # at the first seen lane sample (0.5 m apart)
    assert shapely.contains_xy(region, ph.x_m, front)
    assert not shapely.contains_xy(region, ph.x_m, front - 0.5)  # the body hidden but for that
    (memoryless,) = _phantom_mechanism().phantoms(obs)
    assert ph.y_m < memoryless.y_m - 0.5  # its centre further back than the memoryless one


def test_hidden_space_seen_empty_stays_empty_until_a_car_could_have_got_there():
    """Everything within the sensor's 80 m seen at t = 0 and the corner hidden again from 0.1 s
    on: no phantom with memory until a car from beyond the range (37 m up the side road) could
    be within 30 m of the crossing, one at once without; a new episode (reset, or an earlier
    time) forgets what was seen."""
    from dataclasses import replace

    obs = Simulator(load_scenario('t_intersection')).reset('none', 0)
    everything = np.array([[-500.0, -500.0], [500.0, -500.0], [500.0, 500.0], [-500.0, 500.0]])
    seen = replace(obs, visible_region=everything)
    memory = _memory_mechanism()
    assert memory.phantoms(seen) == ()
    assert memory.phantoms(replace(obs, t_s=0.1)) == ()  # 1.6 m on from the range's edge
    (late,) = memory.phantoms(replace(obs, t_s=1.0))  # 16 m on: within 30 m of the crossing
    assert late.v_mps == pytest.approx(1.15 * 13.9)
    assert late.y_m + 2.25 == pytest.approx(-37.3 + 16.0, abs=2.0)  # its front
    assert len(_phantom_mechanism().phantoms(replace(obs, t_s=0.1))) == 1
    memory.reset()
    assert len(memory.phantoms(replace(obs, t_s=0.1))) == 1
    fresh = _memory_mechanism()
    fresh.phantoms(seen)
    fresh.phantoms(replace(obs, t_s=0.1))
    assert len(fresh.phantoms(replace(obs, t_s=0.0))) == 1  # time went back: a new episode
