"""SOAP's vectorised variant (`soap_fast`) makes the faithful planner's decisions."""

import numpy as np
import pytest

from padai.evaluation.rollout import run_episode
from padai.planners import make_planner, PLANNERS, soap_batch
from padai.planners.soap import _Node, SoapPlanner
from padai.planners.soap_checks import Car, Ego, GameParams, leader_ok, Overtake, shield_ok
from padai.world.double_integrator import brake_travel_m, Dynamics, reach_m, stop_distance_m
from padai.planners.soap_fast import SoapFastPlanner
from padai.planners.soap_game import is_safe, snapshot, track_agents
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario

HIDDEN = Dynamics(15.0, 4.0, 8.0)
EGO = Ego(5.0, 2.0, Dynamics(15.0, 3.5, 8.0))
GAME = GameParams()
TRUCK = Car(60.0, 5.0, 12.0, Dynamics(15.0, 2.0, 4.0))


def test_registered_apart_from_the_faithful_planner():
    assert PLANNERS['soap'].factory is SoapPlanner
    assert PLANNERS['soap_fast'].factory is SoapFastPlanner
    assert SoapFastPlanner.name == 'soap_fast'


def test_the_batched_closed_forms_equal_their_scalar_twins_bit_for_bit():
    rng = np.random.default_rng(0)
    v = rng.uniform(-1.0, 16.0, 5000)
    t = rng.uniform(-0.5, 6.0, 5000)
    # Python's v ** 2 (C pow) and numpy's v * v differ in the last bit for some of these:
    # the batched forms must follow Python's.
    assert (v * v != np.array([x ** 2 for x in v.tolist()])).any()
    assert soap_batch.stop_distance_m(v, HIDDEN).tolist() == [stop_distance_m(x, HIDDEN)
                                                              for x in v.tolist()]
    for speed in (0.0, 4.2, 15.0):
        assert soap_batch.reach_m(speed, t, HIDDEN).tolist() == [
            reach_m(speed, x, HIDDEN) for x in t.tolist()]
        assert soap_batch.brake_travel_m(speed, t, HIDDEN).tolist() == [
            brake_travel_m(speed, x, HIDDEN) for x in t.tolist()]


def test_the_batched_game_checks_give_the_scalar_verdicts():
    rng = np.random.default_rng(1)
    n = 4000
    s = rng.uniform(20.0, 80.0, n)
    v = rng.uniform(0.0, 15.0, n)
    t_end = rng.uniform(0.0, 3.0, n)
    got = soap_batch.leader_ok(s, v, t_end, TRUCK, 0.0, EGO, GAME)
    want = [leader_ok(a, b, c, TRUCK, 0.0, EGO, GAME) for a, b, c in zip(s, v, t_end)]
    assert got.tolist() == want and 0 < got.sum() < n  # both verdicts occur


@pytest.fixture(scope='module')
def mid_overtake():
    """A faithful planner 3 s into an overtake episode (the truck and an oncoming car in
    view), and its observation."""
    sc = load_scenario('overtake')
    sim = Simulator(sc)
    planner = SoapPlanner()
    planner.reset(sc)
    obs = sim.reset('early', 1001)
    for _ in range(30):
        obs = sim.step(planner.plan(obs)).observation
    return planner, obs


@pytest.mark.slow
def test_is_safe_over_many_states_equals_the_scalar_check(mid_overtake):
    planner, obs = mid_overtake
    world = planner.world
    tracked = track_agents(obs, world)
    snap = snapshot(world, planner._shadows, tracked)
    assert tracked.own and snap.own_shadow_starts.size and snap.oncoming_hidden
    rng = np.random.default_rng(2)
    n = 3000
    p = obs.ego.s_m + rng.uniform(-5.0, 60.0, n)
    l_m = rng.choice(np.arange(-0.5, 3.76, 0.25), n)
    v = rng.uniform(0.0, 15.0, n)
    t_s = obs.t_s + 1.5
    got = soap_batch.is_safe(world, snap, p, l_m, v, t_s)
    want = [is_safe(world, snap, a, b, c, t_s) for a, b, c in zip(p, l_m, v)]
    assert got.tolist() == want
    opposing = l_m > world.l_clear_m
    assert 0 < got[opposing].sum() < opposing.sum()  # the shielding check decides some
    # The shielding check alone, against its scalar twin, on the opposing-lane states.
    shadow = soap_batch.own_shadow_m(snap, p)
    o = [Overtake(world.l_clear_m, tuple(c for c, _, _ in tracked.own), float(sh),
                  snap.oncoming_hidden, tracked.oncoming) for sh in shadow[opposing]]
    got = soap_batch.shield_ok(p[opposing], l_m[opposing], v[opposing], t_s, shadow[opposing],
                               world, snap)
    want = [shield_ok(a, b, c, t_s, oo, snap.t_sense_s, world.ego, world.hidden, world.game)
            for a, b, c, oo in zip(p[opposing], l_m[opposing], v[opposing], o)]
    assert got.tolist() == want


@pytest.mark.slow
def test_the_children_and_their_verdicts_are_the_faithful_ones(mid_overtake):
    planner, obs = mid_overtake
    fast = SoapFastPlanner()
    fast.reset(planner.scenario)
    world = planner.world
    snap = snapshot(world, planner._shadows, track_agents(obs, world))
    root = planner._plan[0]
    for node in planner._plan[:8]:
        for l_m in (root.l, 0.75, 2.0, 3.25):
            n = _Node(node.p, l_m, node.v, node.t, node.a, node.dl)
            assert fast._safe_children(n, snap) == planner._safe_children(n, snap)


@pytest.mark.slow
@pytest.mark.parametrize('name, mode, seed, steps', [('overtake', 'early', 1001, 45),
                                                     ('overtake', 'several', 1003, 25),
                                                     ('t_intersection', 'early', 1, 400),
                                                     ('crossroad', 'both', 3, 400),
                                                     ('crossroad', 'none', 0, 400)])
def test_soap_fast_plans_the_faithful_trajectories(name, mode, seed, steps):
    """Both planners on the same observations (the faithful one drives): every trajectory and
    fallback equal to 1e-9, every search expanding the same number of nodes."""
    sc = load_scenario(name)
    sim = Simulator(sc)
    faithful, fast = SoapPlanner(), SoapFastPlanner()
    faithful.reset(sc)
    fast.reset(sc)
    obs = sim.reset(mode, seed)
    expansions = []
    for _ in range(steps):
        plans = [faithful.plan(obs), fast.plan(obs)]
        for field in ('t_s', 'x_m', 'y_m', 'yaw_rad', 'v_mps', 'a_mps2'):
            np.testing.assert_allclose(getattr(plans[1], field), getattr(plans[0], field),
                                       rtol=0.0, atol=1e-9)
        assert fast.fallback == faithful.fallback
        assert fast.last_expansions == faithful.last_expansions
        expansions.append(faithful.last_expansions)
        res = sim.step(plans[0])
        obs = res.observation
        if res.outcome is not Outcome.RUNNING:
            break
    assert max(expansions) > (100 if name == 'overtake' else 10)  # real searches were compared
    assert name == 'overtake' or res.outcome is Outcome.SUCCESS


def test_it_runs_as_a_registered_planner():
    sim = Simulator(load_scenario('t_intersection'))
    rec = run_episode(sim, make_planner('soap_fast'), 'late', 2)
    assert rec.outcome is Outcome.SUCCESS
