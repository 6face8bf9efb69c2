"""RSS safe distances, the dangerous-situation rule and the conflict-zone rule.

Hand-computed numbers use NOMINAL (rho_ego 1 s, rho_other 2 s, a_max 3.5, b_min 4, b_max 8,
b_min_correct 3, lateral a_max 0.2, lateral b_min 0.8 [m/s^2], mu 0.1 m) unless said otherwise.
"""

import importlib
import math
import warnings

import numpy as np
import pytest

from padai.decision.rss import (Body, check_crossing, check_pair, LOOSE, NOMINAL,
                                proper_response_accel, rss_preset, RssParams, RssVerdict,
                                safe_distance_opposite_direction, safe_distance_same_direction,
                                safe_lateral_distance, time_to_reach_s)

SPEEDS = np.arange(0.0, 20.5, 1.0)  # m/s
LAT_SPEEDS = np.arange(-2.0, 2.01, 0.25)  # m/s, positive to the left


# ---------------------------------------------------------------------------- parameters

def test_presets_and_unknown_name():
    assert rss_preset('nominal') is NOMINAL and rss_preset('LOOSE') is LOOSE
    assert NOMINAL.response_time_ego_s == 1.0 and NOMINAL.response_time_other_s == 2.0
    assert LOOSE.response_time_ego_s < 0.5 and LOOSE.response_time_other_s < 0.5
    assert LOOSE.brake_min_mps2 == NOMINAL.brake_min_mps2  # only the response times differ
    with pytest.raises(ValueError, match='loose, nominal'):
        rss_preset('aggressive')


def test_params_are_frozen_and_validated():
    with pytest.raises(AttributeError):
        NOMINAL.brake_min_mps2 = 1.0
    with pytest.raises(ValueError, match='response_time_ego_s'):
        RssParams(response_time_ego_s=-0.1)
    with pytest.raises(ValueError, match='brake_min_correct_mps2 <= brake_min_mps2'):
        RssParams(brake_min_mps2=9.0)  # above brake_max


# ------------------------------------------------------------------ hand-computed cases

@pytest.mark.parametrize('v_rear, v_front, rear_is_ego, expected', [
    # rear ego: 10*1 + 3.5/2 + (10 + 3.5)^2/8 = 34.53125; front: 10^2/16 = 6.25
    (10.0, 10.0, True, 28.28125),
    # rear other (rho 2): 20 + 3.5*4/2 + 17^2/8 = 63.125; front standing
    (10.0, 0.0, False, 63.125),
    # both standing, the rear may still creep: 3.5/2 + 3.5^2/8 = 3.28125
    (0.0, 0.0, True, 3.28125),
    # a fast leader: 3.28125 - 20^2/16 < 0, clamped
    (0.0, 20.0, True, 0.0),
])
def test_same_direction_hand_cases(v_rear, v_front, rear_is_ego, expected):
    got = safe_distance_same_direction(v_rear, v_front, NOMINAL, rear_is_ego=rear_is_ego)
    assert got == pytest.approx(expected, abs=1e-12)


def test_same_direction_loose_hand_case():
    # rho 0.2: 10*0.2 + 3.5*0.04/2 + 10.7^2/8 = 2.07 + 14.31125; minus 6.25
    assert safe_distance_same_direction(10.0, 10.0, LOOSE) == pytest.approx(10.13125)


def test_opposite_direction_hand_cases():
    # ego correct (b 3): 11.75 + 13.5^2/6 = 42.125; other (rho 2, b 4): 27 + 17^2/8 = 63.125
    assert safe_distance_opposite_direction(10.0, 10.0, NOMINAL, True) == pytest.approx(105.25)
    # ego wrong lane (b 4): 11.75 + 13.5^2/8 = 34.53125; other correct (b 3): 27 + 17^2/6
    assert safe_distance_opposite_direction(10.0, 10.0, NOMINAL, False) == pytest.approx(
        34.53125 + 27.0 + 289.0 / 6.0)


@pytest.mark.parametrize('v_left, v_right, expected', [
    # both still: left ego 0.2/2 + 0.2^2/1.6 = 0.125; right other 0.4 + 0.4^2/1.6 = 0.5; + mu
    (0.0, 0.0, 0.725),
    # closing: left at 0.5 to the right: 0.5 + 0.1 + 0.7^2/1.6 = 0.90625; right at 0.3 to the
    # left (rho 2): 0.6 + 0.4 + 0.7^2/1.6 = 1.30625; + mu
    (-0.5, 0.3, 2.3125),
    # both moving apart at 1 m/s: -0.9 - 1.6 < 0 -> [.]_+ = 0, leaving mu
    (1.0, -1.0, 0.1),
])
def test_lateral_hand_cases(v_left, v_right, expected):
    assert safe_lateral_distance(v_left, v_right, NOMINAL) == pytest.approx(expected)


# ------------------------------------------------------------------------- monotonicity

def test_same_direction_grows_with_rear_speed_and_shrinks_with_front_speed():
    d = np.array([[safe_distance_same_direction(vr, vf, NOMINAL) for vf in SPEEDS]
                  for vr in SPEEDS])  # [rear, front]
    assert np.all(np.diff(d, axis=0) >= 0.0) and np.all(np.diff(d, axis=1) <= 0.0)
    assert np.all(d >= 0.0)
    # the other's longer response time asks for more room behind the same leader
    for vr, vf in [(0.0, 0.0), (10.0, 5.0), (20.0, 20.0)]:
        assert (safe_distance_same_direction(vr, vf, NOMINAL, rear_is_ego=False)
                > safe_distance_same_direction(vr, vf, NOMINAL, rear_is_ego=True))


def test_opposite_direction_grows_with_both_speeds():
    for correct in (True, False):
        d = np.array([[safe_distance_opposite_direction(ve, vo, NOMINAL, correct)
                       for vo in SPEEDS] for ve in SPEEDS])
        assert np.all(np.diff(d, axis=0) > 0.0) and np.all(np.diff(d, axis=1) > 0.0)


def test_lateral_grows_as_the_vehicles_close():
    d = np.array([[safe_lateral_distance(vl, vr, NOMINAL) for vr in LAT_SPEEDS]
                  for vl in LAT_SPEEDS])
    # left moving left (away) shrinks it; right moving left (towards) grows it
    assert np.all(np.diff(d, axis=0) <= 0.0) and np.all(np.diff(d, axis=1) >= 0.0)
    assert np.all(d >= NOMINAL.lat_margin_m)


# ------------------------------------------------- physics: the worst case just touches

def _travel(t, v0, rho, accel, brake):
    """Distance [m] at times t [s] of a vehicle that accelerates for rho, then brakes to stop."""
    t = np.asarray(t)
    t1 = np.minimum(t, rho)
    x = v0 * t1 + 0.5 * accel * t1 ** 2
    v1 = v0 + accel * rho
    t2 = np.clip(t - rho, 0.0, v1 / brake)
    return x + np.where(t > rho, v1 * t2 - 0.5 * brake * t2 ** 2, 0.0)


@pytest.mark.parametrize('v_rear, v_front', [(5.0, 0.0), (15.0, 5.0), (20.0, 18.0),
                                             (8.0, 8.0)])
def test_same_direction_worst_case_stops_at_the_bumper(v_rear, v_front):
    """Leader brakes at b_max, follower responds (a_max for rho) then brakes at b_min: from
    d_min they never overlap and end touching; 10 % closer they collide."""
    p = NOMINAL
    d_min = safe_distance_same_direction(v_rear, v_front, p)
    t = np.linspace(0.0, 30.0, 300001)
    rear = _travel(t, v_rear, p.response_time_ego_s, p.accel_max_mps2, p.brake_min_mps2)
    front = _travel(t, v_front, 0.0, 0.0, p.brake_max_mps2)
    gap = d_min + front - rear
    assert gap.min() >= -1e-9 and gap[-1] == pytest.approx(0.0, abs=1e-9)
    assert (0.9 * d_min + front - rear).min() < 0.0


def test_opposite_direction_worst_case_meets_exactly():
    p, v_e, v_o = NOMINAL, 12.0, 9.0
    d_min = safe_distance_opposite_direction(v_e, v_o, p, ego_in_correct_lane=True)
    t = 30.0
    ego = _travel(t, v_e, p.response_time_ego_s, p.accel_max_mps2, p.brake_min_correct_mps2)
    other = _travel(t, v_o, p.response_time_other_s, p.accel_max_mps2, p.brake_min_mps2)
    assert float(ego + other) == pytest.approx(d_min)


# --------------------------------------------------------------- comparison with ad-rss

@pytest.fixture(scope='module')
def ad():
    with warnings.catch_warnings():
        # the two wheels both register a boost converter for std::vector<unsigned long>
        warnings.simplefilter('ignore', RuntimeWarning)
        return importlib.import_module('ad_rss')


def _ad_state(ad, p, is_ego, v_lon, v_lat=0.0):
    """An ad-rss RelativeObjectState with our parameters (its brakes are negative numbers)."""
    ph = ad.physics
    s = ad.rss.core.RelativeObjectState()
    s.object_type = ad.rss.world.ObjectType.EgoVehicle if is_ego else \
        ad.rss.world.ObjectType.OtherVehicle
    d = s.dynamics
    d.alpha_lon.accel_max = ph.Acceleration(p.accel_max_mps2)
    d.alpha_lon.brake_max = ph.Acceleration(-p.brake_max_mps2)
    d.alpha_lon.brake_min = ph.Acceleration(-p.brake_min_mps2)
    d.alpha_lon.brake_min_correct = ph.Acceleration(-p.brake_min_correct_mps2)
    d.alpha_lat.accel_max = ph.Acceleration(p.lat_accel_max_mps2)
    d.alpha_lat.brake_min = ph.Acceleration(-p.lat_brake_min_mps2)
    d.lateral_fluctuation_margin = ph.Distance(p.lat_margin_m)
    d.response_time = ph.Duration(p.response_time_ego_s if is_ego else p.response_time_other_s)
    # ad-rss caps the speed reached during the response time here; 100 m/s never binds below
    d.max_speed_on_acceleration = ph.Speed(100.0)
    d.min_longitudinal_safety_distance = ph.Distance(0.0)
    # Unused by these formulas, but the input-range check rejects the NaN defaults (values of
    # ad-rss's own test support).
    u = d.unstructured_settings
    u.pedestrian_turning_radius = ph.Distance(2.0)
    u.drive_away_max_angle = ph.Angle(2.4)
    u.vehicle_yaw_rate_change = ph.AngularAcceleration(0.3)
    u.vehicle_min_radius = ph.Distance(3.5)
    u.vehicle_trajectory_calculation_step = ph.Duration(0.2)
    o = s.unstructured_object_state
    o.yaw, o.steering_angle, o.yaw_rate = ph.Angle(0.0), ph.Angle(0.0), ph.AngularVelocity(0.0)
    o.dimension.length, o.dimension.width = ph.Distance(4.5), ph.Distance(1.8)
    o.center_point.x, o.center_point.y = ph.Distance(0.0), ph.Distance(0.0)
    o.speed_range.minimum = o.speed_range.maximum = ph.Speed(math.hypot(v_lon, v_lat))
    so = s.structured_object_state
    so.distance_to_enter_intersection = ph.Distance(0.0)
    so.distance_to_leave_intersection = ph.Distance(1000.0)
    # ad-rss's lateral axis points to the right: our velocity, positive to the left, flips
    so.velocity.speed_lon_min = so.velocity.speed_lon_max = ph.Speed(v_lon)
    so.velocity.speed_lat_min = so.velocity.speed_lat_max = ph.Speed(-v_lat)
    return s


def _ad_call(ad, fn, first, second):
    out = ad.physics.Distance(0.0)
    assert getattr(ad.rss.structured, fn)(first, second, out), fn
    return out.mDistance


# Both sides evaluate the same closed forms in double precision: the differences are
# round-off, about 1e-14 m on distances up to ~250 m. 1e-9 m is far below anything physical,
# yet any modelling difference (a response time, a brake, a missing term) shows as > 1e-3 m.
TOL_M = 1e-9


@pytest.mark.parametrize('p', [NOMINAL, LOOSE], ids=['nominal', 'loose'])
def test_same_direction_matches_ad_rss(ad, p):
    dev = 0.0
    for rear_is_ego in (True, False):
        for vr in SPEEDS:
            for vf in SPEEDS:
                ref = _ad_call(ad, 'calculateSafeLongitudinalDistanceSameDirection',
                               _ad_state(ad, p, not rear_is_ego, vf),
                               _ad_state(ad, p, rear_is_ego, vr))
                ours = safe_distance_same_direction(vr, vf, p, rear_is_ego=rear_is_ego)
                dev = max(dev, abs(ours - ref))
    assert dev < TOL_M


@pytest.mark.parametrize('p', [NOMINAL, LOOSE], ids=['nominal', 'loose'])
def test_opposite_direction_matches_ad_rss(ad, p):
    dev = 0.0
    for correct in (True, False):
        for ve in SPEEDS:
            for vo in SPEEDS:
                ego, other = _ad_state(ad, p, True, ve), _ad_state(ad, p, False, vo)
                args = (ego, other) if correct else (other, ego)  # (correct lane, opposite)
                ref = _ad_call(ad, 'calculateSafeLongitudinalDistanceOppositeDirection', *args)
                ours = safe_distance_opposite_direction(ve, vo, p, ego_in_correct_lane=correct)
                dev = max(dev, abs(ours - ref))
    assert dev < TOL_M


@pytest.mark.parametrize('p', [NOMINAL, LOOSE], ids=['nominal', 'loose'])
def test_lateral_matches_ad_rss(ad, p):
    """ad-rss clamps [d + mu]_+ where the paper (and we) add mu to [d]_+: the two agree while
    the vehicles close (d >= 0) and ours is mu when they separate, never below ad-rss."""
    dev, differ = 0.0, 0
    for left_is_ego in (True, False):
        for vl in LAT_SPEEDS:
            for vr in LAT_SPEEDS:
                ref = _ad_call(ad, 'calculateSafeLateralDistance',
                               _ad_state(ad, p, left_is_ego, 10.0, vl),
                               _ad_state(ad, p, not left_is_ego, 10.0, vr))
                ours = safe_lateral_distance(vl, vr, p, left_is_ego=left_is_ego)
                dev = max(dev, abs(ours - max(ref, p.lat_margin_m)))
                differ += ours - ref > TOL_M
    assert dev < TOL_M
    assert differ > 0  # the grid does reach the separating case


# -------------------------------------------------------------------------- check_pair

def car(s, d=0.0, vs=10.0, vd=0.0, heading=0.0, length=4.5, width=1.8):
    return Body(s, d, vs, vd, length, width, heading)


def test_closing_on_a_slow_leader_too_close_is_unsafe():
    # gap 20 - 4.5 = 15.5 m; needed 15 + 1.75 + 18.5^2/8 - 5^2/16 = 57.97 m
    verdict = check_pair(car(0.0, vs=15.0), car(20.0, vs=5.0), NOMINAL)
    assert verdict == RssVerdict(False, 'longitudinal_same_direction', verdict.margin_m)
    assert verdict.margin_m < 0.0


def test_same_gap_a_lane_aside_is_safe():
    # lateral gap 3.5 - 1.8 = 1.7 m against 0.725 m needed
    verdict = check_pair(car(0.0, vs=15.0), car(20.0, d=3.5, vs=5.0), NOMINAL)
    assert verdict.safe and verdict.rule == ''
    assert verdict.margin_m == pytest.approx(1.7 - 0.725)


def test_follower_role_sets_the_response_time():
    # ego ahead by a 40 m gap, both at 10 m/s: the other behind needs 56.875 m (rho 2), while
    # the ego in its place would need only 28.28 m
    verdict = check_pair(car(44.5), car(0.0), NOMINAL)
    assert not verdict.safe and verdict.rule == 'longitudinal_same_direction'
    assert check_pair(car(0.0), car(44.5), NOMINAL).safe


def test_oncoming_in_the_same_lane_is_unsafe_and_beside_it_safe():
    oncoming = car(60.0, vs=-10.0, heading=math.pi)
    verdict = check_pair(car(0.0), oncoming, NOMINAL)
    assert not verdict.safe and verdict.rule == 'longitudinal_opposite_direction'
    # 105.25 m needed (hand case above) against a 55.5 m gap; it fits at 110 m
    assert check_pair(car(0.0), car(110.0, vs=-10.0, heading=math.pi), NOMINAL).safe
    assert check_pair(car(0.0), car(60.0, d=3.5, vs=-10.0, heading=math.pi), NOMINAL).safe
    # once passed, the two are moving apart
    assert check_pair(car(0.0), car(-6.0, vs=-10.0, heading=-math.pi), NOMINAL).safe


def test_wrong_lane_needs_more_room():
    # ego 5 m/s, oncoming 15 m/s, 125 m gap. Ego in its lane (brakes at 3): 6.75 + 8.5^2/6 +
    # 37 + 22^2/8 = 116.29 m, safe; ego overtaking (the other brakes at 3): 6.75 + 8.5^2/8 +
    # 37 + 22^2/6 = 133.45 m, unsafe
    ego, oncoming = car(0.0, vs=5.0), car(129.5, vs=-15.0, heading=math.pi)
    right = check_pair(ego, oncoming, NOMINAL, ego_in_correct_lane=True)
    wrong = check_pair(ego, oncoming, NOMINAL, ego_in_correct_lane=False)
    assert right.safe and right.margin_m == pytest.approx(125.0 - 116.2917, abs=1e-4)
    assert not wrong.safe and wrong.rule == 'longitudinal_opposite_direction'


def test_an_angled_car_takes_lateral_room():
    # a 4 x 2 m car at 30 deg spans 0.5 (4 sin 30 + 2 cos 30) = 1.866 m to each side
    ego = car(0.0, width=2.0)
    straight = check_pair(ego, car(5.0, d=3.0, length=4.0, width=2.0), NOMINAL)
    angled = check_pair(ego, car(5.0, d=3.0, length=4.0, width=2.0, heading=math.pi / 6),
                        NOMINAL)
    assert straight.safe and straight.margin_m == pytest.approx(1.0 - 0.725)
    assert not angled.safe


def test_crossing_heading_is_left_to_check_crossing():
    verdict = check_pair(car(0.0), car(3.0, vs=0.0, heading=math.pi / 2), NOMINAL)
    assert verdict == RssVerdict(True, '', math.inf)


# ------------------------------------------------------------------------ check_crossing

def test_far_from_the_zone_and_able_to_stop_is_safe():
    # stopping needs 34.53125 m from 10 m/s; the other is close and fast, which does not matter
    verdict = check_crossing(50.0, 58.5, 10.0, 5.0, 13.5, 12.0, NOMINAL)
    assert verdict.safe and verdict.margin_m == pytest.approx(50.0 - 34.53125)


def test_inside_the_zone_with_the_other_too_close_is_unsafe():
    # ego clears at 6 m / 5 m/s = 1.2 s; the other (10 m/s, 5 m out) can arrive after
    # 2*5 / (10 + sqrt(100 + 35)) = 0.4626 s, when the ego still lacks 6 - 2.313 = 3.687 m
    verdict = check_crossing(-2.0, 6.0, 5.0, 5.0, 13.5, 10.0, NOMINAL)
    assert verdict.rule == 'crossing_conflict' and not verdict.safe
    assert verdict.margin_m == pytest.approx(5.0 * 10.0 / (10.0 + math.sqrt(135.0)) - 6.0)


def test_inside_the_zone_with_the_other_far_is_safe():
    # other 100 m out: 27 m in its 2 s response, then 73 m at 17 m/s -> 6.294 s
    verdict = check_crossing(-2.0, 6.0, 5.0, 100.0, 108.5, 10.0, NOMINAL)
    assert verdict.safe and verdict.margin_m == pytest.approx(5.0 * (2.0 + 73.0 / 17.0) - 6.0)


def test_other_already_past_is_safe():
    verdict = check_crossing(-2.0, 6.0, 0.0, -10.0, -1.0, 10.0, NOMINAL)
    assert verdict == RssVerdict(True, '', 1.0)


def test_too_late_to_stop_but_clears_first_is_safe():
    # cannot stop in 10 m (needs 34.5); clears 18.5 m in 1.85 s, the other (40 m out at 8 m/s)
    # arrives after 2 + (40 - 23) / 15 = 3.133 s
    verdict = check_crossing(10.0, 18.5, 10.0, 40.0, 48.5, 8.0, NOMINAL)
    assert verdict.safe and verdict.margin_m == pytest.approx(10.0 * (2.0 + 17.0 / 15.0) - 18.5)
    # the same ego with the other 15 m out can neither stop nor clear
    assert check_crossing(10.0, 18.5, 10.0, 15.0, 23.5, 10.0, NOMINAL).rule == \
        'crossing_conflict'


def test_standing_ego_needs_its_creep_distance():
    # even standing, the ego may creep during rho: 3.28125 m (NOMINAL), 0.13125 m (LOOSE)
    assert not check_crossing(1.0, 9.5, 0.0, 20.0, 28.5, 10.0, NOMINAL).safe
    assert check_crossing(1.0, 9.5, 0.0, 20.0, 28.5, 10.0, LOOSE).margin_m == pytest.approx(
        1.0 - 0.13125)


def test_time_to_reach_and_inconsistent_zone():
    assert time_to_reach_s(0.0, 5.0, 2.0, 3.5) == 0.0
    assert time_to_reach_s(10.0, 0.0, 1.0, 0.0) == math.inf
    assert time_to_reach_s(10.0, 5.0, 1.0, 0.0) == pytest.approx(2.0)
    with pytest.raises(ValueError):
        check_crossing(10.0, 5.0, 1.0, 5.0, 10.0, 1.0, NOMINAL)


def test_proper_response_brakes_while_moving():
    assert proper_response_accel(10.0, NOMINAL) == -NOMINAL.brake_min_mps2
    assert proper_response_accel(10.0, NOMINAL) >= -NOMINAL.brake_max_mps2
    assert proper_response_accel(0.0, NOMINAL) == 0.0
