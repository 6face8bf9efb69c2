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
        assert _crossing_zone(path, d_ego, pred, look) == want
        found += want is not None
    assert found > 30
