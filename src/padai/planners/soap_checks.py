"""SOAP's closed-form safety checks: does the ego win the zero-sum game from a state?

The pursuer is one car anywhere in the shadows (or a tracked car); every player is a 1-D double
integrator (`padai.world.double_integrator`). Times are absolute [s]: `t_sense_s` is when the
shadows and the tracks were sensed, `t_s` when the ego is at the state checked. Positions of the
ego are its centre's arc length along its route [m]; positions of others are along their own lane,
in their direction of travel, unless said otherwise.

- Own lane: stopping is the invariant. The nearest forward shadow counts as a stopped car; a
  tracked leader may brake during its reachable tube (at most `tube_s` after its constant-speed
  prediction).
- Crossings: the ego's occupancy window of each conflict zone, under "fast" (full a_acc) or
  "slow" (full a_dec up to the zone, then a_acc), must miss every object's occupancy (the danger
  zone in the crossing lane's plane). Stopping before the first zone wins outright; after a zone
  group passed under a strategy, its exit state is checked against the next group.
- Overtake: from the opposing lane the ego must be able to shield into an own-lane gap, moving
  back bang-bang at a_dec (so coasting: the friction circle leaves no longitudinal grip), before
  a hidden or tracked oncoming car can reach it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from padai.decision.rss import respond_then_brake_distance_m
from padai.world.double_integrator import (brake_travel_m, cover_s, Dynamics, reach_m,
                                          speed_after_m, stop_distance_m)


@dataclass(frozen=True)
class GameParams:
    """The game's margins."""

    slack_m: float = 2.5
    """Distance kept from a shadow on top of the stopping distance [m]."""
    tube_s: float = 0.5
    """A tracked car follows its constant-speed prediction up to this long before the check,
    and anything its dynamics allow within it [s]."""
    shadow_range_m: float = 200.0
    """Own-lane shadows further ahead than this are ignored [m]."""
    rear_response_s: float = 0.5
    """Response time of a car the ego shields in front of [s]."""


@dataclass(frozen=True)
class Ego:
    """The ego as a player."""

    length_m: float
    width_m: float
    dyn: Dynamics


@dataclass(frozen=True)
class Car:
    """A tracked car on a line: centre position [m] and speed [m/s] along it when sensed."""

    s_m: float
    v_mps: float
    length_m: float
    dyn: Dynamics


@dataclass(frozen=True)
class Hidden:
    """A shadow on a line: a hidden car's front lies in [s_in, s_out], its speed <= v_bound."""

    s_in_m: float
    s_out_m: float
    v_bound_mps: float


def shadow_stop_ok(v_mps: float, gap_m: float, ego: Ego, p: GameParams) -> bool:
    """The ego (centre `gap_m` behind a shadow's near end) can stop short of a car standing
    there: v^2 / (2 a_dec) + L/2 <= gap - L/2 - slack."""
    return stop_distance_m(v_mps, ego.dyn) + 0.5 * ego.length_m <= (
        gap_m - 0.5 * ego.length_m - p.slack_m)


def _tube(car: Car, age_s: float, p: GameParams) -> tuple[float, float, float]:
    """(nearest centre, its speed, furthest centre) a tracked car can have `age_s` after it was
    sensed: its constant-speed prediction up to the tube, then full a_dec or full a_acc."""
    age = max(age_s, 0.0)
    delta = min(age, p.tube_s)
    base = car.s_m + car.v_mps * (age - delta)
    v_lo = max(car.v_mps - car.dyn.a_dec_mps2 * delta, 0.0)
    return (base + brake_travel_m(car.v_mps, delta, car.dyn), v_lo,
            base + reach_m(car.v_mps, delta, car.dyn))


def leader_ok(s_m: float, v_mps: float, t_s: float, leader: Car, t_sense_s: float, ego: Ego,
              p: GameParams) -> bool:
    """The ego at (s, v) at t_s is outside {gap <= (v^2 - v_o^2) / (2 a_dec) + L/2} for every
    state of the leader's tube; gap from the ego's centre to the leader's rear."""
    age = t_s - t_sense_s
    s_lo, v_lo, _ = _tube(leader, age, p)
    start = leader.s_m + leader.v_mps * max(age - p.tube_s, 0.0)
    for s_o, v_o in ((start, leader.v_mps), (s_lo, v_lo)):  # the tube's two ends
        gap = s_o - 0.5 * leader.length_m - s_m
        if gap <= (v_mps ** 2 - v_o ** 2) / (2.0 * ego.dyn.a_dec_mps2) + 0.5 * ego.length_m:
            return False
    return True


# -- crossings ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Conflict:
    """Where a crossing lane meets the ego route."""

    z_in_m: float  # ego centre where its front enters the zone (route arc length) [m]
    z_out_m: float  # ego centre where its rear has left it [m]
    c_in_m: float  # the zone's near edge along the crossing lane [m]
    c_out_m: float  # its far edge [m]
    hidden: tuple[Hidden, ...]
    cars: tuple[Car, ...]


FAST, SLOW = 'fast', 'slow'


def ego_window(s_m: float, v_mps: float, z_in_m: float, z_out_m: float, strategy: str,
               ego: Ego) -> tuple[float, float, float]:
    """(t_in, t_out, v_out): when, from (s, v), the ego enters and leaves the zone [s] and
    its speed on leaving [m/s], under FAST or SLOW (brake up to the zone; inside: FAST)."""
    dyn = ego.dyn
    if strategy == SLOW and s_m < z_in_m:
        t_in = cover_s(z_in_m - s_m, v_mps, -dyn.a_dec_mps2, 0.0)
        v_in = speed_after_m(z_in_m - s_m, v_mps, -dyn.a_dec_mps2, 0.0)
    else:
        t_in = cover_s(z_in_m - s_m, v_mps, dyn.a_acc_mps2, dyn.v_max_mps)
        v_in = speed_after_m(z_in_m - s_m, v_mps, dyn.a_acc_mps2, dyn.v_max_mps)
    d = z_out_m - max(s_m, z_in_m)
    t_out = t_in + cover_s(d, v_in, dyn.a_acc_mps2, dyn.v_max_mps)
    return t_in, t_out, speed_after_m(d, v_in, dyn.a_acc_mps2, dyn.v_max_mps)


def zone_danger(c: Conflict, t_in_s: float, t_out_s: float, t_sense_s: float, hidden: Dynamics,
                p: GameParams) -> bool:
    """Can anything on the crossing lane be in the zone at some time in [t_in, t_out]?

    An object is there at t when its furthest front position has reached c_in and its nearest
    rear has not passed c_out; both grow with t, so the window's ends decide. A hidden car lies
    wholly in its shadow (any part in view would be seen): its rear is past s_in, and it may
    stand there for ever.
    """
    for h in c.hidden:
        hi = h.s_out_m + reach_m(h.v_bound_mps, t_out_s - t_sense_s, hidden)
        if hi >= c.c_in_m and h.s_in_m <= c.c_out_m:
            return True
    for car in c.cars:
        hi = _tube(car, t_out_s - t_sense_s, p)[2] + 0.5 * car.length_m
        lo = _tube(car, t_in_s - t_sense_s, p)[0] - 0.5 * car.length_m  # its rear
        if hi >= c.c_in_m and lo <= c.c_out_m:
            return True
    return False


@dataclass(frozen=True)
class CrossingVerdict:
    safe: bool
    can_stop: bool  # the ego can stop before the next zone
    fast_ok: bool
    slow_ok: bool


def crossing_ok(s_m: float, v_mps: float, t_s: float, conflicts: tuple[Conflict, ...],
                t_sense_s: float, ego: Ego, hidden: Dynamics, p: GameParams) -> CrossingVerdict:
    """The crossing check from the ego at (s, v) at t_s."""
    ahead = sorted((c for c in conflicts if c.z_out_m > s_m), key=lambda c: c.z_in_m)
    if not ahead:
        return CrossingVerdict(True, True, True, True)
    group = [ahead[0]]  # zones the ego occupies at once are passed as one
    for c in ahead[1:]:
        if c.z_in_m < max(g.z_out_m for g in group):
            group.append(c)
    rest = tuple(c for c in ahead if c not in group)
    z_in, z_out = group[0].z_in_m, max(g.z_out_m for g in group)
    # Stopping short of the zone wins (the zone is already padded; the slack is the own lane's).
    if s_m < z_in and stop_distance_m(v_mps, ego.dyn) <= z_in - s_m:
        return CrossingVerdict(True, True, True, True)
    ok = {}
    for strategy in (FAST, SLOW):
        good = True
        for c in group:
            t_in, t_out, _ = ego_window(s_m, v_mps, c.z_in_m, c.z_out_m, strategy, ego)
            if zone_danger(c, t_s + t_in, t_s + t_out, t_sense_s, hidden, p):
                good = False
                break
        if good and rest:
            t_in, t_out, v_out = ego_window(s_m, v_mps, z_in, z_out, strategy, ego)
            good = crossing_ok(z_out, v_out, t_s + t_out, rest, t_sense_s, ego, hidden, p).safe
        ok[strategy] = good
    return CrossingVerdict(ok[FAST] or ok[SLOW], False, ok[FAST], ok[SLOW])


# -- overtaking ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Overtake:
    """What the shielding check needs, all along the ego route (arc length [m])."""

    l_clear_m: float  # at lateral offsets up to this the ego is out of the opposing lane [m]
    own_cars: tuple[Car, ...]  # tracked cars in the ego lane
    own_shadow_m: float  # near end of the nearest own-lane shadow (inf: none)
    oncoming_hidden: tuple[Hidden, ...]  # route arc lengths; s_in is the end nearest the ego
    oncoming_cars: tuple[Car, ...]  # centres along the route, speeds towards the ego


def shield_time_s(l_m: float, l_clear_m: float, ego: Ego) -> float:
    """Time [s] to move back from offset l (at rest laterally) to l_clear, bang-bang at a_dec."""
    return 2.0 * math.sqrt(max(l_m - l_clear_m, 0.0) / ego.dyn.a_dec_mps2)


def shield_ok(s_m: float, l_m: float, v_mps: float, t_s: float, o: Overtake, t_sense_s: float,
              ego: Ego, hidden: Dynamics, p: GameParams) -> bool:
    """From the opposing lane, the ego can shield into an own-lane gap before anything
    oncoming reaches it (True where it is not in the opposing lane)."""
    if l_m <= o.l_clear_m:
        return True
    t_sh = shield_time_s(l_m, o.l_clear_m, ego)
    t_end = t_s + t_sh
    s_end = s_m + v_mps * t_sh  # coasting: the lateral move takes all the grip
    front, rear = s_end + 0.5 * ego.length_m, s_end - 0.5 * ego.length_m
    for h in o.oncoming_hidden:
        if h.s_out_m < s_m - 0.5 * ego.length_m:
            continue  # wholly behind the ego
        if h.s_in_m - reach_m(h.v_bound_mps, t_end - t_sense_s, hidden) <= front + p.slack_m:
            return False
    for car in o.oncoming_cars:
        if car.s_m + 0.5 * car.length_m < s_m - 0.5 * ego.length_m:
            continue  # already passed
        # Its own lane's coordinate runs the other way: its reach comes towards the ego.
        travel = _tube(car, t_end - t_sense_s, p)[2] - car.s_m
        if car.s_m - 0.5 * car.length_m - travel <= front:
            return False
    if not shadow_stop_ok(v_mps, o.own_shadow_m - s_end, ego, p):
        return False
    for car in o.own_cars:
        # Judged on its prediction; a leader's tube is `leader_ok`'s business.
        c_s = car.s_m + car.v_mps * max(t_end - t_sense_s, 0.0)
        c_v = car.v_mps
        if c_s - 0.5 * car.length_m >= front:
            if not leader_ok(s_end, v_mps, t_end, car, t_sense_s, ego, p):
                return False
        elif c_s + 0.5 * car.length_m <= rear:
            need = respond_then_brake_distance_m(c_v, p.rear_response_s, car.dyn.a_acc_mps2,
                                                 car.dyn.a_dec_mps2) - stop_distance_m(
                                                     v_mps, ego.dyn)
            if rear - (c_s + 0.5 * car.length_m) < max(need, 0.0):
                return False
        else:
            return False  # alongside: no gap there
    return True
