"""Semantic motion primitives: boundary conditions, continuity, feasibility, action mapping."""

import numpy as np
import pytest

from padai.decision.polynomial import evaluate, evaluate_rows, quintic
from padai.decision.primitives import (_step_difference, _time_derivative, _unwrap, EndConditions,
                                       frenet_state, FrenetState, generate, quartic)
from padai.sim.simulator import Simulator
from padai.world.road import Polyline
from padai.world.scenario import load_scenario, VehicleLimits

LIMITS = VehicleLimits(accel_max_mps2=3.5, brake_max_mps2=8.0, curvature_max_1pm=0.2,
                       fallback_decel_mps2=4.0)
STRAIGHT = Polyline(np.array([[0.0, 0.0], [500.0, 0.0]]))


@pytest.mark.parametrize('x0, v0, a0, v1, T', [(0, 10, 0, 14, 3), (5, 3, -1, 0, 3),
                                               (2, 0, 0.5, 8, 2)])
def test_quartic_meets_its_boundary_conditions(x0, v0, a0, v1, T):
    c = quartic(x0, v0, a0, v1, 0.0, T)
    assert evaluate(c, 0.0) == pytest.approx(x0, abs=1e-6)
    assert evaluate(c, 0.0, 1) == pytest.approx(v0, abs=1e-6)
    assert evaluate(c, 0.0, 2) == pytest.approx(a0, abs=1e-6)
    assert evaluate(c, T, 1) == pytest.approx(v1, abs=1e-6)
    assert evaluate(c, T, 2) == pytest.approx(0.0, abs=1e-6)


def test_quintic_meets_its_boundary_conditions():
    c = quintic(0.3, 0.5, -0.2, 3.5, 0.0, 0.0, 3.0)
    for k, want in enumerate([0.3, 0.5, -0.2]):
        assert evaluate(c, 0.0, k) == pytest.approx(want, abs=1e-6)
    for k, want in enumerate([3.5, 0.0, 0.0]):
        assert evaluate(c, 3.0, k) == pytest.approx(want, abs=1e-6)


def test_primitive_reaches_its_end_conditions_and_is_continuous():
    state = FrenetState(10.0, 11.0, 0.0, 0.0, 0.0, 0.0)
    prim = generate(state, 14.0, 3.5, STRAIGHT, 2.0, LIMITS)
    assert prim.infeasible is None
    assert len(prim.t_s) == 31 and prim.t_s[0] == 2.0
    np.testing.assert_allclose(np.diff(prim.t_s), 0.1)
    assert prim.s_dot_mps[-1] == pytest.approx(14.0, abs=1e-6)
    assert prim.d_m[-1] == pytest.approx(3.5, abs=1e-6)
    assert prim.d_dot_mps[-1] == pytest.approx(0.0, abs=1e-6)
    assert (prim.x_m[0], prim.y_m[0]) == pytest.approx((10.0, 0.0))
    # Continuity: steps in position, speed and acceleration stay small at 0.1 s.
    assert np.abs(np.diff(prim.x_m)).max() < 1.6
    assert np.abs(np.diff(prim.v_mps)).max() < 0.4
    assert np.abs(np.diff(prim.a_mps2)).max() < 0.5
    assert prim.yaw_rad.max() > 0.05  # it turns into the passing lane


def test_primitive_continues_from_a_previous_one():
    first = generate(FrenetState(0.0, 8.0, 0.0, 0.0, 0.0, 0.0), 12.0, 2.0, STRAIGHT, 0.0,
                     LIMITS)
    k = 10  # replan after 1 s from the exact state of the first primitive
    c_lon = quartic(0.0, 8.0, 0.0, 12.0, 0.0, 3.0)
    c_lat = quintic(0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 3.0)
    state = FrenetState(first.s_m[k], first.s_dot_mps[k], float(evaluate(c_lon, 1.0, 2)),
                        first.d_m[k], first.d_dot_mps[k], float(evaluate(c_lat, 1.0, 2)))
    second = generate(state, 12.0, 2.0, STRAIGHT, 1.0, LIMITS)
    assert second.x_m[0] == pytest.approx(first.x_m[k])
    assert second.v_mps[0] == pytest.approx(first.v_mps[k])
    assert second.a_mps2[0] == pytest.approx(first.a_mps2[k], abs=0.1)


@pytest.mark.parametrize('v0, v1, d1, words', [
    (2.0, 30.0, 0.0, 'longitudinal acceleration'),
    (25.0, 0.0, 0.0, 'deceleration'),
    (15.0, 15.0, 12.0, 'lateral acceleration'),
    (3.0, 3.0, 3.5, 'curvature'),
])
def test_infeasible_primitives_are_flagged(v0, v1, d1, words):
    prim = generate(FrenetState(0.0, v0, 0.0, 0.0, 0.0, 0.0), v1, d1, STRAIGHT, 0.0, LIMITS)
    assert prim.infeasible is not None and words in prim.infeasible


@pytest.mark.parametrize('v1, d1', [(0.0, 1.0), (0.5, 1.0), (0.0, 3.5)])
def test_sliding_sideways_from_standstill_is_flagged_as_a_pivot(v1, d1):
    # Below the curvature check's speed floor the primitive's yaw jumps to ~90 degrees while it
    # covers almost no distance: a car cannot do that (it used to be accepted, and the ego
    # turned on the spot in the overtake).
    prim = generate(FrenetState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), v1, d1, STRAIGHT, 0.0, LIMITS)
    assert prim.infeasible is not None and 'yaw turns' in prim.infeasible
    moving = generate(FrenetState(0.0, 8.0, 0.0, 0.0, 0.0, 0.0), 10.0, 3.5, STRAIGHT, 0.0,
                      LIMITS)
    assert moving.infeasible is None


def test_reversing_is_flagged():
    prim = generate(FrenetState(0.0, 1.0, -3.0, 0.0, 0.0, 0.0), 0.0, 0.0, STRAIGHT, 0.0, LIMITS)
    assert prim.infeasible is not None and 'reverses' in prim.infeasible


def test_action_mapping_round_trip_and_scenario_ranges():
    sc = load_scenario('overtake')
    space = EndConditions.of(sc, 15.0)
    assert space.from_action([-1, -1]) == (0.0, 0.0)
    assert space.from_action([1, 1]) == (15.0, 3.5)
    assert space.from_action([5, -5]) == (15.0, 0.0)  # clipped
    v, d = space.from_action([0.2, -0.4])
    np.testing.assert_allclose(space.to_action(v, d), [0.2, -0.4])
    crossing = EndConditions.of(load_scenario('crossroad'), 13.9)
    assert crossing.d_range_m == (0.0, 0.0)
    assert crossing.from_action([0.0, 0.7])[1] == 0.0


def test_simulator_follows_primitives_without_refusal():
    sc = load_scenario('overtake')
    sim = Simulator(sc)
    obs = sim.reset('none', 0)
    for k in range(40):
        if k % 10 == 0:
            prim = generate(frenet_state(obs.ego, obs.road.route_path), 14.0, 3.5,
                            obs.road.route_path, obs.t_s, sc.ego.limits)
            assert prim.infeasible is None
        res = sim.step(prim.trajectory())
        assert res.refused is None
        obs = res.observation
    assert obs.ego.d_m > 2.5  # it moved over towards the passing lane


def test_polynomial_evaluation_is_numpys_bit_for_bit():
    """`evaluate` (hand-rolled Horner) gives numpy.polynomial's values exactly, derivatives
    included, so primitives and every recorded episode stay as they were."""
    rng = np.random.default_rng(0)
    for i in range(500):
        coeffs = rng.normal(size=int(rng.integers(1, 7))) * 10.0 ** int(rng.integers(-3, 3))
        t = np.arange(0.0, 3.05, 0.1) if i % 2 else rng.uniform(-5.0, 5.0, 31)
        for derivative in range(3):
            want = np.polynomial.Polynomial(coeffs).deriv(derivative)(t)
            assert np.array_equal(evaluate(coeffs, t, derivative), want)
def test_polynomials_evaluated_together_are_each_evaluated_alone():
    """`evaluate_rows` (one Horner pass over padded rows, what `generate` runs) gives each
    row's `evaluate` numbers (np.array_equal: a zero may differ in sign only)."""
    rng = np.random.default_rng(1)
    for i in range(300):
        coeffs = [rng.normal(size=int(rng.integers(1, 7))) * 10.0 ** int(rng.integers(-3, 3))
                  for _ in range(int(rng.integers(1, 5)))]
        derivatives = [int(rng.integers(0, 3)) for _ in coeffs]
        if i % 5 == 0:
            coeffs[0][-1] = 0.0  # a zero leading coefficient
        t = np.arange(0.0, 3.05, 0.1) if i % 2 else rng.uniform(-5.0, 5.0, 31)
        got = evaluate_rows(coeffs, derivatives, t)
        for row, c, k in zip(got, coeffs, derivatives):
            assert np.array_equal(row, evaluate(c, t, k))


def test_unwrap_shortcut_has_numpys_steps():
    """`_unwrap` skips np.unwrap where no step reaches pi; the steps (all `generate` uses)
    are numpy's either way."""
    rng = np.random.default_rng(2)
    for i in range(300):
        yaw = np.cumsum(rng.normal(scale=0.05 if i % 2 else 1.5, size=31))
        yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
        want, got = np.unwrap(yaw), _unwrap(yaw)
        assert np.array_equal(np.diff(got), np.diff(want))


def test_position_and_heading_together_are_each_alone():
    path = Polyline(np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 8.0], [25.0, 20.0]]))
    s = np.linspace(-3.0, path.length + 3.0, 57)
    d = np.linspace(-2.0, 2.0, 57)
    xy, heading = path.position_heading(s, d)
    assert np.array_equal(heading, path.heading(s))
    for k in range(len(s)):  # scalars, and one s with many offsets
        assert np.array_equal(xy[k], path.position(s[k], d[k])), k
    np.testing.assert_array_equal(path.position(s[3], d), path.position(np.full(57, s[3]), d))


@pytest.mark.parametrize('horizon_s, dt_s', [(3.0, 0.1), (2.0, 0.1), (3.0, 0.05), (1.0, 0.2)])
def test_hand_written_gradients_are_numpys_to_the_bit(horizon_s, dt_s):
    """`_time_derivative` and `_step_difference` give np.gradient's very numbers (generate
    uses them in its place for speed)."""
    rng = np.random.default_rng(int(horizon_s * 100 + dt_s * 1000))
    tau = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)
    for _ in range(50):
        f = rng.normal(0.0, 10.0, len(tau))
        xy = rng.normal(0.0, 100.0, (len(tau), 2))
        assert np.array_equal(_time_derivative(f, horizon_s, dt_s), np.gradient(f, tau))
        assert np.array_equal(_step_difference(f), np.gradient(f))
        assert np.array_equal(_step_difference(xy), np.gradient(xy, axis=0))
