"""Responsibility-Sensitive Safety (RSS): safe distances, the dangerous-situation rule, the
proper response, and a conflict-zone rule for crossing routes.

After Shalev-Shwartz, Shammah and Shashua, *On a Formal Model of Safe and Scalable Self-driving
Cars* (arXiv:1708.06374, v6), read the way Intel's ad-rss-lib implements it: each vehicle uses
the response time of its role (ego or other), and a lateral braking term counts only while the
vehicle still closes the gap after its response time. The safety interaction mechanism of the
paper (sec. III.C) uses these checks with the `LOOSE` preset on short-term predictions.

Notation: rho response time [s], a_max worst-case acceleration during it [m/s^2], b_min the
braking the responsible vehicle applies afterwards, b_max the hardest braking of a leader. The
respond-then-brake distance of a vehicle at speed v [m/s] is

    D(v, rho, a, b) = v rho + a rho^2 / 2 + (v + a rho)^2 / (2 b).

All functions are pure and scalar; speeds are clamped at zero where the formula takes a
magnitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class RssParams:
    """RSS parameters; every value is a magnitude (brakes are positive decelerations)."""

    response_time_ego_s: float = 1.0
    """rho of the ego, longitudinal and lateral [s]."""
    response_time_other_s: float = 2.0
    """rho of every other vehicle (assumed human-driven), longitudinal and lateral [s]."""
    accel_max_mps2: float = 3.5
    """Longitudinal acceleration any vehicle may apply during its response time [m/s^2]."""
    brake_min_mps2: float = 4.0
    """Braking the responsible vehicle applies at least after its response time [m/s^2]."""
    brake_max_mps2: float = 8.0
    """Hardest braking a leading vehicle may apply [m/s^2]."""
    brake_min_correct_mps2: float = 3.0
    """Braking of a vehicle in its correct lane facing an oncoming one [m/s^2]."""
    lat_accel_max_mps2: float = 0.2
    """Lateral acceleration towards the other during the response time [m/s^2]."""
    lat_brake_min_mps2: float = 0.8
    """Lateral braking after the response time [m/s^2]."""
    lat_margin_m: float = 0.1
    """Lateral fluctuation margin mu added to the safe lateral distance [m]."""

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'RssParams.{f.name}: expected a finite value >= 0, got {value}')
        if not 0.0 < self.brake_min_correct_mps2 <= self.brake_min_mps2 <= self.brake_max_mps2:
            raise ValueError('RssParams: expected 0 < brake_min_correct_mps2 <= brake_min_mps2 '
                             '<= brake_max_mps2')
        if self.lat_brake_min_mps2 <= 0.0:
            raise ValueError('RssParams.lat_brake_min_mps2: expected > 0')


NOMINAL = RssParams()
"""The values ad-rss-lib suggests (its parameter discussion and test constants)."""

LOOSE = RssParams(response_time_ego_s=0.2, response_time_other_s=0.3)
"""For the safety interaction mechanism in training (paper sec. III.C: "loose RSS parameters
... only extremely dangerous actions are penalized"). Only the response times shrink: 0.2 s for
the ego is two 0.1 s simulation steps, the latency of a primitive being aborted by the check
that runs every step; 0.3 s for the others is an alert driver reacting to a short-term
prediction. The accelerations stay physical, so a flagged action is one that a hard but
ordinary brake could no longer save, not merely a short gap."""

_PRESETS = {'nominal': NOMINAL, 'loose': LOOSE}


def rss_preset(name: str) -> RssParams:
    """The preset called `name` (case-insensitive); ValueError naming the known ones."""
    try:
        return _PRESETS[name.lower()]
    except KeyError:
        raise ValueError(f'unknown RSS preset {name!r}; known: {", ".join(sorted(_PRESETS))}'
                         ) from None


def respond_then_brake_distance_m(v_mps: float, rho_s: float, accel_mps2: float,
                                  brake_mps2: float) -> float:
    """D(v, rho, a, b) [m]: accelerate at `accel` for `rho`, then brake at `brake` to a stop."""
    v = max(v_mps, 0.0)
    v_rho = v + accel_mps2 * rho_s
    return v * rho_s + 0.5 * accel_mps2 * rho_s ** 2 + v_rho ** 2 / (2.0 * brake_mps2)


def _rho(p: RssParams, is_ego: bool) -> float:
    return p.response_time_ego_s if is_ego else p.response_time_other_s


def safe_distance_same_direction(v_rear_mps: float, v_front_mps: float, p: RssParams,
                                 rear_is_ego: bool = True) -> float:
    """RSS Def. 1: minimal bumper-to-bumper gap [m] behind a leader driving the same way.

    d_min = [D(v_r, rho_r, a_max, b_min) - v_f^2 / (2 b_max)]_+ with rho_r the response time
    of the rear vehicle's role. Speeds [m/s] along the lane, negative ones count as 0.
    """
    v_front = max(v_front_mps, 0.0)
    rear = respond_then_brake_distance_m(v_rear_mps, _rho(p, rear_is_ego), p.accel_max_mps2,
                                         p.brake_min_mps2)
    return max(rear - v_front ** 2 / (2.0 * p.brake_max_mps2), 0.0)


def safe_distance_opposite_direction(v_ego_mps: float, v_other_mps: float, p: RssParams,
                                     ego_in_correct_lane: bool) -> float:
    """RSS Def. 2: minimal gap [m] between two vehicles driving towards each other.

    d_min = D(v_c, rho_c, a_max, b_min_correct) + D(v_o, rho_o, a_max, b_min): the vehicle in
    its correct lane (c) brakes gently, the other one (o) with b_min; each uses the response
    time of its role. Speeds [m/s] are magnitudes towards each other.
    """
    b_ego, b_other = ((p.brake_min_correct_mps2, p.brake_min_mps2) if ego_in_correct_lane
                      else (p.brake_min_mps2, p.brake_min_correct_mps2))
    return (respond_then_brake_distance_m(v_ego_mps, p.response_time_ego_s, p.accel_max_mps2,
                                          b_ego)
            + respond_then_brake_distance_m(v_other_mps, p.response_time_other_s,
                                            p.accel_max_mps2, b_other))


def _lateral_approach_m(u_mps: float, rho_s: float, p: RssParams) -> float:
    """Lateral travel [m] towards the other of a vehicle closing at u [m/s] (may be < 0)."""
    u_rho = u_mps + p.lat_accel_max_mps2 * rho_s
    return (u_mps * rho_s + 0.5 * p.lat_accel_max_mps2 * rho_s ** 2
            + max(u_rho, 0.0) ** 2 / (2.0 * p.lat_brake_min_mps2))


def safe_lateral_distance(v_left_lat_mps: float, v_right_lat_mps: float, p: RssParams,
                          left_is_ego: bool = True) -> float:
    """RSS Def. 4: minimal side-to-side gap [m] between a left and a right vehicle.

    Lateral velocities [m/s] are positive to the left, so the left vehicle closes at
    u_l = -v_left and the right one at u_r = v_right. Each accelerates towards the other at
    lat_accel_max for its role's response time, then brakes laterally at lat_brake_min (that
    term only while it still closes, as in ad-rss):
    d_min = mu + [A(u_l, rho_l) + A(u_r, rho_r)]_+ with
    A(u, rho) = u rho + a rho^2 / 2 + max(u + a rho, 0)^2 / (2 b).
    """
    left = _lateral_approach_m(-v_left_lat_mps, _rho(p, left_is_ego), p)
    right = _lateral_approach_m(v_right_lat_mps, _rho(p, not left_is_ego), p)
    return p.lat_margin_m + max(left + right, 0.0)


@dataclass(frozen=True)
class Body:
    """A vehicle in the ego route's Frenet frame."""

    s_m: float
    """Arc length of the centre along the route [m]."""
    d_m: float
    """Lateral offset of the centre, left positive [m]."""
    vs_mps: float
    """Velocity along the route [m/s] (negative when driving against it)."""
    vd_mps: float
    """Velocity across the route, left positive [m/s]."""
    length_m: float
    """Body length [m]."""
    width_m: float
    """Body width [m]."""
    rel_heading_rad: float
    """Heading relative to the route's tangent [rad]."""


@dataclass(frozen=True)
class RssVerdict:
    """Outcome of an RSS check."""

    safe: bool
    """True unless the situation is dangerous."""
    rule: str
    """'' when safe, else the violated rule: 'longitudinal_same_direction',
    'longitudinal_opposite_direction' or 'crossing_conflict'."""
    margin_m: float
    """Actual minus required distance of the binding rule [m]; negative when unsafe."""


def _half_extents(b: Body) -> tuple[float, float]:
    """Half extents [m] of the body's footprint along and across the route."""
    c, s = abs(math.cos(b.rel_heading_rad)), abs(math.sin(b.rel_heading_rad))
    return (0.5 * (b.length_m * c + b.width_m * s), 0.5 * (b.length_m * s + b.width_m * c))


def check_pair(ego: Body, other: Body, p: RssParams,
               ego_in_correct_lane: bool = True) -> RssVerdict:
    """RSS check of the ego against one vehicle on a shared or parallel road.

    The relative heading (other minus ego, wrapped) classifies the pair: same direction below
    45 deg, opposite above 135 deg. Gaps are between the footprints projected on the route
    (half length and half width when aligned with it). The centre further along the route is
    the front one; an opposite-direction vehicle behind the ego is moving away (no longitudinal
    requirement). The situation is dangerous only when both the longitudinal and the lateral
    gap are below their safe distances; margin_m is then the larger (less negative) of the two
    shortfalls, the amount either gap must grow to be safe again.

    Crossing headings (45-135 deg) are always reported safe here, with margin_m = inf: they are
    judged by `check_crossing` on the conflict-zone geometry.
    """
    rel = abs(math.remainder(other.rel_heading_rad - ego.rel_heading_rad, 2.0 * math.pi))
    if math.pi / 4 <= rel <= 3 * math.pi / 4:
        return RssVerdict(True, '', math.inf)
    (lon_e, lat_e), (lon_o, lat_o) = _half_extents(ego), _half_extents(other)
    lon_gap = abs(other.s_m - ego.s_m) - lon_e - lon_o
    lat_gap = abs(other.d_m - ego.d_m) - lat_e - lat_o
    ego_ahead = ego.s_m > other.s_m
    if rel < math.pi / 4:
        rule = 'longitudinal_same_direction'
        rear, front = (other, ego) if ego_ahead else (ego, other)
        lon_need = safe_distance_same_direction(rear.vs_mps, front.vs_mps, p,
                                                rear_is_ego=not ego_ahead)
    else:
        rule = 'longitudinal_opposite_direction'
        lon_need = 0.0 if ego_ahead else safe_distance_opposite_direction(
            ego.vs_mps, -other.vs_mps, p, ego_in_correct_lane)
    ego_left = ego.d_m >= other.d_m
    left, right = (ego, other) if ego_left else (other, ego)
    lat_need = safe_lateral_distance(left.vd_mps, right.vd_mps, p, left_is_ego=ego_left)
    margin = max(lon_gap - lon_need, lat_gap - lat_need)
    return RssVerdict(margin >= 0.0, '' if margin >= 0.0 else rule, margin)


def time_to_reach_s(distance_m: float, v_mps: float, rho_s: float, accel_mps2: float) -> float:
    """Earliest time [s] to cover `distance_m` accelerating at `accel` for `rho`, then at
    constant speed; 0 when already there, inf when it never gets there."""
    if distance_m <= 0.0:
        return 0.0
    v = max(v_mps, 0.0)
    d_rho = v * rho_s + 0.5 * accel_mps2 * rho_s ** 2
    if distance_m <= d_rho:
        # Root of v t + a t^2 / 2 = D, in the form that stays exact as a -> 0.
        return 2.0 * distance_m / (v + math.sqrt(v * v + 2.0 * accel_mps2 * distance_m))
    v_rho = v + accel_mps2 * rho_s
    return math.inf if v_rho <= 0.0 else rho_s + (distance_m - d_rho) / v_rho


def check_crossing(ego_to_entry_m: float, ego_to_exit_m: float, ego_v_mps: float,
                   other_to_entry_m: float, other_to_exit_m: float, other_v_mps: float,
                   p: RssParams) -> RssVerdict:
    """Conflict-zone rule for crossing routes (the RSS intersection idea, ego-conservative).

    Distances [m] run along each vehicle's own path: front bumper to the zone's entry, and
    rear bumper to past its exit (so they include the body length); negative once passed.
    Speeds [m/s]. The ego never counts on the other yielding (hidden cars in these scenarios
    may not), so priority plays no part. The ego is safe if any of these holds:

    - the ego is past the zone (ego_to_exit <= 0) or the other is (other_to_exit <= 0);
    - (a) stop: the ego is short of the entry and
      ego_to_entry >= D(v_e, rho_ego, a_max, b_min), margin ego_to_entry - D;
    - (b) clear: at constant speed the ego's rear passes the exit before the other's front can
      reach the entry, the other's worst case being a_max for rho_other, then constant speed
      (RSS assumes a vehicle stops accelerating once its response time is over). Margin
      v_e t_o - ego_to_exit, with t_o that earliest arrival: how far the ego is past the
      clearing point when the other can arrive.

    Inside the zone only (b) can hold. When unsafe, margin_m is the larger of the (a) and (b)
    margins. Even a standing ego needs D(0) = a_max rho^2/2 + (a_max rho)^2/(2 b_min) before
    the entry (3.28 m with NOMINAL, 0.13 m with LOOSE), so stop lines belong that far back.
    """
    if ego_to_exit_m < ego_to_entry_m or other_to_exit_m < other_to_entry_m:
        raise ValueError('check_crossing: a distance to exit is shorter than that to entry')
    if ego_to_exit_m <= 0.0 or other_to_exit_m <= 0.0:
        return RssVerdict(True, '', -min(ego_to_exit_m, other_to_exit_m))
    margin = -math.inf
    if ego_to_entry_m > 0.0:
        margin = ego_to_entry_m - respond_then_brake_distance_m(
            ego_v_mps, p.response_time_ego_s, p.accel_max_mps2, p.brake_min_mps2)
    t_other = time_to_reach_s(other_to_entry_m, other_v_mps, p.response_time_other_s,
                              p.accel_max_mps2)
    if math.isinf(t_other):
        return RssVerdict(True, '', math.inf)
    margin = max(margin, max(ego_v_mps, 0.0) * t_other - ego_to_exit_m)
    return RssVerdict(margin >= 0.0, '' if margin >= 0.0 else 'crossing_conflict', margin)


def proper_response_accel(v_mps: float, p: RssParams) -> float:
    """The ego's longitudinal proper response [m/s^2]: brake at b_min while moving.

    RSS asks the responsible vehicle to brake with at least b_min; braking harder than b_max
    is never required, and -b_min >= -b_max holds by construction of RssParams. A standing
    ego (v <= 0 [m/s]) holds still: 0.0.
    """
    return -p.brake_min_mps2 if v_mps > 0.0 else 0.0
