"""SOAP baseline: shadows, the game's closed-form checks, the planner (hand-computed cases)."""

import math
from dataclasses import replace

import numpy as np
import pytest
import shapely

from padai.evaluation.rollout import run_episode
from padai.planners.soap import SoapParams, SoapPlanner
from padai.planners.soap_checks import (Car, Conflict, crossing_ok, Ego, GameParams, Hidden,
                                        leader_ok, Overtake, shadow_stop_ok, shield_ok,
                                        shield_time_s)
from padai.world.double_integrator import Dynamics, reach_m
from padai.perception.shadows import (build_tracks, CROSSING, FORWARD, grow, hidden_points,
                                         ONCOMING, rescan, Shadow, ShadowParams, ShadowState,
                                         speed_bound_mps, step_shadows)
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario

HIDDEN = Dynamics(v_max_mps=15.0, a_acc_mps2=4.0, a_dec_mps2=8.0)
P = ShadowParams()


def closed(s_in, s_out, history, v=5.0):
    return Shadow(s_in, s_out, False, False, (tuple(history),), v)


# -- shadows -------------------------------------------------------------------------------

def test_a_shadow_grows_by_the_reach_of_a_hidden_car():
    # From 5 m/s at a_acc 4 m/s^2 over 0.1 s: 5 * 0.1 + 4 * 0.1^2 / 2 = 0.52 m.
    assert grow(closed(10.0, 20.0, [(0.0, 10.0)], v=5.0), 0.1, HIDDEN).s_out_m == \
        pytest.approx(20.52)
    # From 14.9 m/s it hits v_max after 0.025 s: 14.9 * 0.025 + 2 * 0.025^2 + 15 * 0.075.
    assert reach_m(14.9, 0.1, HIDDEN) == pytest.approx(0.3725 + 0.00125 + 1.125)
    # Re-scanned with everything hidden, it keeps its grown end (not the next sample, 20.5 m)
    # and its upstream bound; hidden space past it stays known empty.
    s = np.arange(5.0, 30.0 + 1e-9, 0.5)
    hidden = s >= 10.0
    sh = grow(closed(10.0, 20.0, [(0.0, 10.0)], v=5.0), 0.1, HIDDEN)
    (new,) = rescan((sh,), s, hidden, 0.1, CROSSING, HIDDEN, P)
    assert (new.s_in_m, new.s_out_m, new.open_in) == (10.0, pytest.approx(20.52), False)


def test_a_shadow_shrinks_and_splits_by_what_becomes_visible():
    s = np.arange(5.0, 25.0 + 1e-9, 0.5)
    old = closed(10.0, 20.0, [(0.0, 10.0)])
    # Its first 4 m come into view: the upstream end moves to the last seen point.
    hidden = s >= 14.5
    (shrunk,) = rescan((old,), s, hidden, 1.0, CROSSING, HIDDEN, P)
    assert (shrunk.s_in_m, shrunk.s_out_m) == (14.0, 20.0)
    assert shrunk.branches == (((0.0, 10.0), (1.0, 14.0)),)
    # Its middle, 14-16 m, comes into view: two shadows, the upstream one keeps its bound, the
    # downstream one starts at the last seen point with that point in its history.
    hidden = ((s >= 10.0) & (s < 14.0)) | (s > 16.0)
    up, down = rescan((old,), s, hidden, 1.0, CROSSING, HIDDEN, P)
    assert (up.s_in_m, up.s_out_m, up.branches) == (10.0, 14.0, (((0.0, 10.0),),))
    assert (down.s_in_m, down.s_out_m, down.branches) == (16.0, 20.0,
                                                          (((0.0, 10.0), (1.0, 16.0)),))


def test_the_speed_bound_from_a_constructed_history():
    # Shadow [12, 22] at t = 1 s, evaluated at 22 - 3 = 19 m.
    # Sample (0 s, 10 m): ds 9, dt 1: v_in = 9 - 8/2 = 5; sqrt(5^2 + 2*4*9) = sqrt(97).
    # Sample (0.5 s, 12 m): ds 7, dt 0.5: v_in = (7 - 1) / 0.5 = 12; sqrt(144 + 56) = 14.14.
    history = ((0.0, 10.0), (0.5, 12.0))
    assert speed_bound_mps((history,), 1.0, 19.0, HIDDEN) == pytest.approx(math.sqrt(97.0))
    # A second branch (0 s, 15 m): ds 4: v_in = 0, sqrt(32) = 5.66: the larger one holds.
    assert speed_bound_mps((history, ((0.0, 15.0),)), 1.0, 19.0, HIDDEN) == \
        pytest.approx(math.sqrt(97.0))
    assert speed_bound_mps((((0.0, 15.0),),), 1.0, 19.0, HIDDEN) == pytest.approx(math.sqrt(32))
    # The same through a re-scan, which records the new bound (1 s, 12 m); under 3 m deep a
    # shadow holds a stopped car at most; history older than v_max / a_acc = 3.75 s is dropped:
    # at 4 s only (1 s, 12 m) is left (ds 7, dt 3: v_in 0, sqrt(56)), at 5 s nothing.
    s = np.arange(5.0, 30.0 + 1e-9, 0.5)
    hidden = (s > 12.0) & (s < 22.0)
    (sh,) = rescan((Shadow(10.0, 22.0, False, False, (((0.0, 10.0),),), 15.0),), s, hidden,
                   1.0, CROSSING, HIDDEN, P)
    assert (sh.s_in_m, sh.s_out_m) == (12.0, 22.0)
    assert sh.v_bound_mps == pytest.approx(math.sqrt(97.0))
    (short,) = rescan((sh,), s, (s > 19.5) & (s < 22.0), 1.5, CROSSING, HIDDEN, P)
    assert short.depth_m == 2.5 and short.v_bound_mps == 0.0
    (old,) = rescan((sh,), s, hidden, 4.0, CROSSING, HIDDEN, P)
    assert old.branches == (((1.0, 12.0),),) and old.v_bound_mps == pytest.approx(math.sqrt(56))
    (older,) = rescan((sh,), s, hidden, 5.0, CROSSING, HIDDEN, P)
    assert older.v_bound_mps == 15.0


def test_the_40_m_rule_and_the_first_scan():
    s = np.arange(0.0, 100.0 + 1e-9, 0.5)
    hidden = (s > 20.0) & (s < 90.0)
    # First scan: every hidden point may hide a car; a backward shadow is cut 40 m upstream
    # of its root (downstream end) and may then hide a car at any speed.
    (back,) = rescan(None, s, hidden, 0.0, CROSSING, HIDDEN, P)
    assert (back.s_in_m, back.s_out_m, back.open_in, back.v_bound_mps) == (50.0, 90.0, True,
                                                                           15.0)
    # A forward shadow keeps its length; deeper than 40 m it is unbounded too.
    (fwd,) = rescan(None, s, hidden, 0.0, FORWARD, HIDDEN, P)
    assert (fwd.s_in_m, fwd.s_out_m, fwd.open_in, fwd.v_bound_mps) == (20.0, 90.0, False,
                                                                       15.0)
    # The cut end stays open: what lies hidden beyond it is not forgotten.
    (again,) = rescan((back,), s, hidden, 0.1, CROSSING, HIDDEN, P)
    assert again.open_in and again.s_out_m == 90.0


def test_lane_points_near_the_sensor_or_inside_a_seen_car_count_as_seen():
    region = shapely.Polygon([(0, -1), (50, -1), (50, 1), (0, 1)])
    shapely.prepare(region)
    xy = np.array([[0.0, 4.0], [10.0, 0.0], [10.0, 5.0], [30.0, 5.0], [60.0, 0.0]])
    car = np.array([[28.0, 4.0], [32.0, 4.0], [32.0, 6.0], [28.0, 6.0]])
    hidden = hidden_points(xy, region, np.zeros(2), 55.0, car[None], P)
    assert hidden.tolist() == [False, False, True, False, True]


def test_scenario_tracks_and_shadows():
    """Overtake: the ego route and the opposing lane; the forward shadow starts at the truck's
    front. T-junction: the side road is a crossing track, hidden up to the building corner."""
    for name, kinds in (('overtake', [FORWARD, ONCOMING]),
                        ('t_intersection', [FORWARD, CROSSING]),
                        ('crossroad', [FORWARD, CROSSING, CROSSING])):
        sc = load_scenario(name)
        sim = Simulator(sc)
        obs = sim.reset('none', 0)
        tracks = build_tracks(obs.road, sc, P)
        assert [t.kind for t in tracks] == kinds
        region = shapely.Polygon(obs.visible_region)
        shapely.prepare(region)
        boxes = sim.traffic.footprints()
        state = step_shadows(tracks, ShadowState(None, ((),) * len(tracks)), obs.t_s,
                             obs.ego.s_m, lambda xy: hidden_points(
                                 xy, region, obs.sensor_xy, sc.sensor.range_m, boxes, P),
                             HIDDEN, P)
        if name == 'overtake':
            truck = obs.agents[0]
            front = truck.x_m + 50.0 + 0.5 * truck.length_m  # route s = x + 50
            assert abs(state.shadows[0][0].s_in_m - front) <= P.sample_step_m
        if name == 't_intersection':
            side = state.shadows[1][-1]
            # The side road is hidden up to y = -5.5 (the buildings' corner): lane s = 114.5.
            assert side.open_in and side.s_out_m == pytest.approx(114.5)
            assert tracks[1].s_conflict_m == pytest.approx(118.25, abs=0.01)


# -- the game's checks ---------------------------------------------------------------------

EGO = Ego(length_m=5.0, width_m=2.0, dyn=HIDDEN)
GAME = GameParams()
CAR = Dynamics(15.0, 4.0, 8.0)
TRUCK = Dynamics(15.0, 2.0, 4.0)


def test_own_lane_stopping_before_a_shadow():
    # 12 m/s: 12^2 / 16 = 9 m to stop; 9 + 2.5 <= gap - 2.5 - 2.5 needs a gap of 16.5 m.
    assert shadow_stop_ok(12.0, 16.5, EGO, GAME)
    assert not shadow_stop_ok(12.0, 16.4, EGO, GAME)


def test_own_lane_stopping_behind_a_tracked_leader():
    # Leader centre 40 m, 10 m/s, 5 m long, sensed now; ego 12 m/s: unsafe where
    # gap = 40 - 2.5 - s <= (144 - 100) / 16 + 2.5 = 5.25, i.e. s >= 32.25.
    car = Car(40.0, 10.0, 5.0, CAR)
    assert leader_ok(32.2, 12.0, 0.0, car, 0.0, EGO, GAME)
    assert not leader_ok(32.3, 12.0, 0.0, car, 0.0, EGO, GAME)
    # Sensed 1 s ago: predicted at 10 m/s for 0.5 s (45 m), then its 0.5 s tube: full braking
    # of a truck (4 m/s^2) ends at 45 + 5 - 0.5 = 49.5 m and 8 m/s. The tube's ends need
    # 42.5 - s > 5.25 (s < 37.25) and 47 - s > (144 - 64) / 16 + 2.5 = 7.5 (s < 39.5).
    truck = Car(40.0, 10.0, 5.0, TRUCK)
    assert leader_ok(37.2, 12.0, 1.0, truck, 0.0, EGO, GAME)
    assert not leader_ok(37.3, 12.0, 1.0, truck, 0.0, EGO, GAME)


def _conflict(hidden=(), cars=(), s_route=100.0):
    # Crossing lane 3.5 m wide at route s 100 (ego L 5 m): the ego's centre is in the zone over
    # [100 - 1.75 - 2.5, 100 + 1.75 + 2.5] = [95.75, 104.25]; along the crossing lane the zone
    # (the 3.5 m ego lane) is [48.25, 51.75].
    return Conflict(s_route - 4.25, s_route + 4.25, 48.25, 51.75, tuple(hidden), tuple(cars))


def test_crossing_slow_and_fast_against_hand_computed_windows():
    # At 89 m and 10 m/s the ego stops in 6.25 m <= 95.75 - 89: safe whatever comes.
    v = crossing_ok(89.0, 10.0, 0.0, (_conflict([Hidden(40.0, 48.0, 15.0)]),), 0.0, EGO,
                    HIDDEN, GAME)
    assert v.safe and v.can_stop
    # At 90 m it cannot stop (5.75 m). FAST (4 m/s^2): enters after 2 * 5.75 / (10 + sqrt(146))
    # = 0.521 s, leaves after 1.157 s. A hidden car at <= 10 m/s reaches 10 * 1.157 +
    # 2 * 1.157^2 = 14.25 m by then: a shadow ending before 48.25 - 14.25 = 34.0 m is too far.
    # SLOW (brake to the zone, then 4 m/s^2) leaves after 2.369 s: every shadow gets there, the
    # hidden car can wait.
    far = crossing_ok(90.0, 10.0, 0.0, (_conflict([Hidden(23.9, 33.9, 10.0)]),), 0.0, EGO,
                      HIDDEN, GAME)
    assert (far.safe, far.can_stop, far.fast_ok, far.slow_ok) == (True, False, True, False)
    near = crossing_ok(90.0, 10.0, 0.0, (_conflict([Hidden(24.1, 34.1, 10.0)]),), 0.0, EGO,
                       HIDDEN, GAME)
    assert not near.safe
    # A tracked car centred at 50 m at 10 m/s (5 m long) is clear of the zone once its rear
    # passes 51.75 m. Under FAST the ego enters at 0.521 s: the car's tube (constant speed to
    # 0.021 s, then 0.5 s of full braking at 8 m/s^2) puts its rear at no less than
    # 50.21 + 4 - 2.5 = 51.71 m: still there. Under SLOW (enters at 0.896 s): 53.96 + 4 - 2.5 =
    # 55.46 m: gone.
    v = crossing_ok(90.0, 10.0, 0.0, (_conflict(cars=[Car(50.0, 10.0, 5.0, CAR)]),), 0.0, EGO,
                    HIDDEN, GAME)
    assert (v.safe, v.fast_ok, v.slow_ok) == (True, False, True)


def test_crossing_exit_state_is_checked_against_the_next_zone():
    # The first zone passes under FAST (as above); the ego leaves it at 104.25 m and 14.63 m/s,
    # needing 13.4 m to stop: a second zone entered at 110.75 m (route s 115) leaves it 6.5 m,
    # so an open shadow at that zone's edge makes the whole crossing unsafe; at route s 130 it
    # could stop (125.75 - 104.25 = 21.5 m).
    first = _conflict([Hidden(23.9, 33.9, 10.0)])
    for s_route, safe in ((115.0, False), (130.0, True)):
        second = _conflict([Hidden(8.25, 48.25, 15.0)], s_route=s_route)
        assert crossing_ok(90.0, 10.0, 0.0, (first, second), 0.0, EGO, HIDDEN, GAME).safe is safe


def test_overtake_shielding():
    # Ego at 100 m, offset 2.75 m, 10 m/s; out of the opposing lane at 1.75 - 1 = 0.75 m: the
    # bang-bang move back takes 2 * sqrt(2 / 8) = 1 s, coasting to 110 m (front 112.5 m).
    assert shield_time_s(2.75, 0.75, EGO) == pytest.approx(1.0)
    base = Overtake(0.75, (), math.inf, (), ())

    def ok(**kw):
        return shield_ok(100.0, 2.75, 10.0, 0.0, replace(base, **kw), 0.0, EGO, HIDDEN, GAME)

    assert ok()
    # A hidden oncoming car at 15 m/s covers 15 m in that second: its near end must stay beyond
    # 112.5 + 2.5 + 15 = 130 m.
    assert ok(oncoming_hidden=(Hidden(130.1, 170.0, 15.0),))
    assert not ok(oncoming_hidden=(Hidden(129.9, 170.0, 15.0),))
    # A tracked oncoming car (5 m long, 12 m/s): constant speed for 0.5 s, then 0.5 s at
    # 4 m/s^2: 6 + 6.5 = 12.5 m: its front must stay beyond 112.5 + 12.5 = 125 m.
    assert ok(oncoming_cars=(Car(127.6, 12.0, 5.0, CAR),))
    assert not ok(oncoming_cars=(Car(127.4, 12.0, 5.0, CAR),))
    # Shielding ahead of the truck (12 m, 5 m/s, a_acc 2, a_dec 4, predicted at 100 m, front
    # 106 m): RSS with 0.5 s response: 2.5 + 0.25 + 6^2 / 8 - 10^2 / 16 = 1 m from its front to
    # the ego's rear at 107.5 m.
    assert ok(own_cars=(Car(95.0, 5.0, 12.0, TRUCK),))
    assert not ok(own_cars=(Car(95.6, 5.0, 12.0, TRUCK),))
    # The own-lane shadow ahead: stopping from 10 m/s needs 6.25 + 2.5 + 2.5 + 2.5 = 13.75 m.
    assert ok(own_shadow_m=123.75) and not ok(own_shadow_m=123.7)
    # In its own lane the check does not apply.
    assert shield_ok(100.0, 0.5, 10.0, 0.0, replace(base, oncoming_hidden=(
        Hidden(101.0, 170.0, 15.0),)), 0.0, EGO, HIDDEN, GAME)


# -- the planner -----------------------------------------------------------------------------

def _run(name, mode, seed, until_s=None, **kw):
    sim = Simulator(load_scenario(name))
    return run_episode(sim, SoapPlanner(SoapParams(**kw)), mode, seed, until_s=until_s)


def test_soap_creeps_at_a_blind_corner_where_the_baseline_stops_dead():
    """Crossroad, nobody coming: the search predicts that edging forward reveals the side
    roads, so it slows down and creeps through, never standing still; without that prediction
    (`baseline`) the ego can only stay able to stop short of the zone it cannot clear in time:
    it stalls there (inching at the 0.25 m grid's 0.5 m/s at most)."""
    rec = _run('crossroad', 'none', 0)
    assert rec.outcome is Outcome.SUCCESS
    assert all(st.refused is None for st in rec.steps)
    v0 = rec.steps[0].ego.v_mps
    corner = [st.ego.v_mps for st in rec.steps if -15.0 < st.ego.x_m < 0.0]
    assert 1.0 < min(corner) < 0.6 * v0  # slowed right down, kept moving
    blind = _run('crossroad', 'none', 0, until_s=15.0, baseline=True)
    assert blind.steps[-1].ego.x_m < -5.0
    assert max(st.ego.v_mps for st in blind.steps[-50:]) < 0.6


@pytest.mark.parametrize('name, mode, seed', [('t_intersection', 'early', 1),
                                              ('crossroad', 'both', 3)])
def test_soap_lets_an_emerging_car_pass(name, mode, seed):
    rec = _run(name, mode, seed)
    assert rec.outcome is Outcome.SUCCESS
    assert all(st.refused is None for st in rec.steps)
