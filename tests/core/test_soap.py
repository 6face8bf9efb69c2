"""SOAP baseline: shadows, the game's closed-form checks, the planner (hand-computed cases)."""

import math

import numpy as np
import pytest
import shapely

from padai.planners.soap_dynamics import Dynamics, reach_m
from padai.planners.soap_shadows import (CROSSING, FORWARD, ONCOMING, Shadow, ShadowParams,
                                         ShadowState, build_tracks, grow, hidden_points, rescan,
                                         speed_bound_mps, step_shadows)
from padai.scenario import load_scenario
from padai.sim import Simulator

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
