"""SOAP's `is_safe` for many ego states at one time, in numpy (the `soap_fast` variant).

Each function mirrors its scalar twin in `padai.world.double_integrator`, `soap_checks` or
`soap_game` operation by operation, so that every comparison sees the same floats and the fast
planner makes the faithful one's decisions: squares are taken as Python's `x ** 2` (C `pow`, which
rounds differently from numpy's `x * x` in about one case in 2,000), everything else is the same
IEEE arithmetic in the same order. `tests/core/test_soap_fast.py` holds each against its twin.
Arrays are [C] (one entry per ego state); the time of the states is one scalar.
"""

from __future__ import annotations

import math

import numpy as np

from padai.decision.rss import respond_then_brake_distance_m
from padai.planners import soap_checks
from padai.planners.soap_checks import Car, crossing_ok, Ego, GameParams, Hidden
from padai.world.double_integrator import Dynamics
from padai.planners.soap_game import GameWorld, Snapshot


def _pow2(x) -> np.ndarray:
    """x ** 2 element by element as Python computes it for a float (see the module docstring)."""
    x = np.asarray(x, dtype=np.float64)
    return np.array([e ** 2 for e in x.ravel().tolist()]).reshape(x.shape)


def reach_m(v_mps: float, t_s: np.ndarray, dyn: Dynamics) -> np.ndarray:
    """`double_integrator.reach_m` over times t_s [C] [m]."""
    v = min(max(v_mps, 0.0), dyn.v_max_mps)
    t_acc = np.minimum(t_s, (dyn.v_max_mps - v) / dyn.a_acc_mps2)
    r = v * t_acc + 0.5 * dyn.a_acc_mps2 * t_acc * t_acc + dyn.v_max_mps * (t_s - t_acc)
    return np.where(t_s <= 0.0, 0.0, r)


def brake_travel_m(v_mps: float, t_s: np.ndarray, dyn: Dynamics) -> np.ndarray:
    """`double_integrator.brake_travel_m` over times t_s [C] [m]."""
    v = max(v_mps, 0.0)
    t_b = np.minimum(t_s, v / dyn.a_dec_mps2)
    return np.where(t_s <= 0.0, 0.0, v * t_b - 0.5 * dyn.a_dec_mps2 * t_b * t_b)


def stop_distance_m(v_mps: np.ndarray, dyn: Dynamics) -> np.ndarray:
    """`double_integrator.stop_distance_m` over speeds [C] [m]."""
    return _pow2(np.maximum(v_mps, 0.0)) / (2.0 * dyn.a_dec_mps2)


def shadow_stop_ok(v_mps: np.ndarray, gap_m: np.ndarray, ego: Ego, p: GameParams) -> np.ndarray:
    """`soap_checks.shadow_stop_ok` over states [C]."""
    return stop_distance_m(v_mps, ego.dyn) + 0.5 * ego.length_m <= (
        gap_m - 0.5 * ego.length_m - p.slack_m)


def _tube(car: Car, age_s: np.ndarray, p: GameParams):
    """`soap_checks._tube` over ages [C]: (nearest centre, its speed, furthest centre)."""
    age = np.maximum(age_s, 0.0)
    delta = np.minimum(age, p.tube_s)
    base = car.s_m + car.v_mps * (age - delta)
    v_lo = np.maximum(car.v_mps - car.dyn.a_dec_mps2 * delta, 0.0)
    return (base + brake_travel_m(car.v_mps, delta, car.dyn), v_lo,
            base + reach_m(car.v_mps, delta, car.dyn))


def leader_ok(s_m: np.ndarray, v_mps: np.ndarray, t_s, leader: Car, t_sense_s: float, ego: Ego,
              p: GameParams) -> np.ndarray:
    """`soap_checks.leader_ok` over states [C] (t_s a scalar or [C])."""
    age = t_s - t_sense_s
    if np.ndim(age) == 0:  # one time for all: the scalar twin's own tube
        s_lo, v_lo, _ = soap_checks._tube(leader, float(age), p)
    else:
        s_lo, v_lo, _ = _tube(leader, age, p)
    start = leader.s_m + leader.v_mps * np.maximum(age - p.tube_s, 0.0)
    v2 = _pow2(v_mps)
    ok = np.ones(len(s_m), dtype=bool)
    for s_o, v_o in ((start, leader.v_mps), (s_lo, v_lo)):  # the tube's two ends
        gap = s_o - 0.5 * leader.length_m - s_m
        ok &= ~(gap <= (v2 - _pow2(v_o)) / (2.0 * ego.dyn.a_dec_mps2) + 0.5 * ego.length_m)
    return ok


def shield_ok(s_m: np.ndarray, l_m: np.ndarray, v_mps: np.ndarray, t_s: float,
              own_shadow_m: np.ndarray, world: GameWorld, snap: Snapshot) -> np.ndarray:
    """`soap_checks.shield_ok` over states [C] in the opposing lane (l > l_clear), with the
    own-lane shadow of each state and the oncoming objects of `snap`."""
    ego, game, hidden, t0 = world.ego, world.game, world.hidden, snap.t_sense_s
    t_sh = 2.0 * np.sqrt(np.maximum(l_m - world.l_clear_m, 0.0) / ego.dyn.a_dec_mps2)
    t_end = t_s + t_sh
    s_end = s_m + v_mps * t_sh  # coasting: the lateral move takes all the grip
    front, rear = s_end + 0.5 * ego.length_m, s_end - 0.5 * ego.length_m
    ok = np.ones(len(s_m), dtype=bool)
    h: Hidden
    for h in snap.oncoming_hidden:
        live = ~(h.s_out_m < s_m - 0.5 * ego.length_m)
        ok &= ~(live & (h.s_in_m - reach_m(h.v_bound_mps, t_end - t0, hidden)
                        <= front + game.slack_m))
    for car in snap.tracked.oncoming:
        live = ~(car.s_m + 0.5 * car.length_m < s_m - 0.5 * ego.length_m)
        travel = _tube(car, t_end - t0, game)[2] - car.s_m
        ok &= ~(live & (car.s_m - 0.5 * car.length_m - travel <= front))
    ok &= shadow_stop_ok(v_mps, own_shadow_m - s_end, ego, game)
    stop = stop_distance_m(v_mps, ego.dyn)
    for car, _, _ in snap.tracked.own:
        c_s = car.s_m + car.v_mps * np.maximum(t_end - t0, 0.0)
        ahead = c_s - 0.5 * car.length_m >= front
        behind = ~ahead & (c_s + 0.5 * car.length_m <= rear)
        need = respond_then_brake_distance_m(car.v_mps, game.rear_response_s,
                                             car.dyn.a_acc_mps2, car.dyn.a_dec_mps2) - stop
        room = ~(rear - (c_s + 0.5 * car.length_m) < np.maximum(need, 0.0))
        lead = leader_ok(s_end, v_mps, t_end, car, t0, ego, game)
        ok &= np.where(ahead, lead, behind & room)  # alongside: no gap there
    return ok


def own_shadow_m(snap: Snapshot, p_m: np.ndarray) -> np.ndarray:
    """`soap_game._own_shadow` over positions [C]: the near end of the nearest forward shadow
    not wholly behind each (inf: none)."""
    ends = snap.own_shadow_ends
    if len(ends) == 0:
        return np.full(len(p_m), math.inf)
    above = ends[None, :] > p_m[:, None]  # [C, S]
    return np.where(above.any(axis=1), snap.own_shadow_starts[above.argmax(axis=1)], math.inf)


def is_safe(world: GameWorld, snap: Snapshot, p_m: np.ndarray, l_m: np.ndarray,
            v_mps: np.ndarray, t_s: float) -> np.ndarray:
    """`soap_game.is_safe` for ego states (p, l, v) [C], all at time t_s; bool [C]."""
    ego, game, tr = world.ego, world.game, snap.tracked
    t0 = snap.t_sense_s
    shadow = own_shadow_m(snap, p_m)
    in_own_lane = l_m - 0.5 * ego.width_m < 0.5 * world.lane_width_m
    near = in_own_lane & (shadow - p_m <= game.shadow_range_m)
    ok = ~near | shadow_stop_ok(v_mps, shadow - p_m, ego, game)
    for car, d, width in tr.own:
        live = (np.abs(d - l_m) < 0.5 * (width + ego.width_m)) & (car.s_m > p_m)
        if live.any():
            ok &= ~live | leader_ok(p_m, v_mps, t_s, car, t0, ego, game)
    if snap.conflicts:
        # The crossing check's strategies and zone groups branch per state: scalar, on the
        # states still in (as Python floats, so that its squares are Python's too).
        for i in np.flatnonzero(ok).tolist():
            ok[i] = crossing_ok(float(p_m[i]), float(v_mps[i]), t_s, snap.conflicts, t0, ego,
                                world.hidden, game).safe
    out = ok & (l_m > world.l_clear_m)
    if out.any():
        ok[out] = shield_ok(p_m[out], l_m[out], v_mps[out], t_s, shadow[out], world, snap)
    return ok
