"""Frenet frame and road geometry."""

import numpy as np
import pytest

from padai.world.road import fillet, Polyline


def arc_points(radius=20.0, n=200):
    a = np.linspace(0.0, np.pi / 2, n)
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)


def test_straight_line_frenet_round_trip():
    line = Polyline(np.array([[0.0, 0.0], [100.0, 0.0]]))
    s, d = line.project(np.array([[10.0, 2.0], [55.5, -1.25]]))
    np.testing.assert_allclose(s, [10.0, 55.5])
    np.testing.assert_allclose(d, [2.0, -1.25])  # left of the direction of travel is positive
    np.testing.assert_allclose(line.position(s, d), [[10.0, 2.0], [55.5, -1.25]], atol=1e-12)


def test_round_trip_on_a_curve_and_curvature():
    path = Polyline(arc_points(), spacing_m=0.5)
    assert path.length == pytest.approx(20.0 * np.pi / 2, rel=1e-3)
    rng = np.random.default_rng(0)
    s = rng.uniform(2.0, path.length - 2.0, 50)
    d = rng.uniform(-2.0, 2.0, 50)
    s2, d2 = path.project(path.position(s, d))
    # Offsets use vertex-interpolated normals, projection the segment's own: on a curve they
    # agree to about |d| * curvature * spacing (here 2 * 0.05 * 0.5 = 0.05 m at worst).
    np.testing.assert_allclose(s2, s, atol=0.03)
    np.testing.assert_allclose(d2, d, atol=0.03)
    # A counter-clockwise circle of radius 20 has curvature +1/20 everywhere inside.
    np.testing.assert_allclose(path.curvature(s), 1.0 / 20.0, rtol=0.02)
    np.testing.assert_allclose(path.heading(5.0), np.pi / 2 + 5.0 / 20.0, atol=0.005)


def test_projection_extends_past_the_ends():
    line = Polyline(np.array([[0.0, 0.0], [10.0, 0.0]]))
    s, d = line.project(np.array([[-5.0, 1.0], [15.0, -1.0]]))
    np.testing.assert_allclose(s, [-5.0, 15.0])
    np.testing.assert_allclose(d, [1.0, -1.0])


def test_windowed_projection_matches_full_search():
    path = Polyline(arc_points(), spacing_m=0.5)
    pts = path.position(np.array([5.0, 12.0]), np.array([0.5, -0.7]))
    full = path.project(pts)
    win = path.project(pts, (0.0, 20.0))
    np.testing.assert_allclose(win, full)


def test_pose_at_agrees_with_vector_functions():
    path = Polyline(arc_points(), spacing_m=0.5)
    for s in (0.0, 3.3, 17.77, path.length):
        x, y, h = path.pose_at(s)
        np.testing.assert_allclose([x, y], path.position(s), atol=1e-12)
        assert h == pytest.approx(float(path.heading(s)), abs=1e-12)


def test_fillet_rounds_a_right_angle_with_the_radius():
    pts = fillet(np.array([[0.0, -20.0], [0.0, 0.0], [-20.0, 0.0]]), 5.0, arc_step_m=0.1)
    path = Polyline(pts, spacing_m=0.25)
    mid = path.length / 2
    assert abs(path.curvature(mid)) == pytest.approx(1 / 5.0, rel=0.05)
    assert path.length == pytest.approx(15 + 15 + 5 * np.pi / 2, rel=1e-3)
