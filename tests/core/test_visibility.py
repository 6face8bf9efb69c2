"""The visible region is exact enough, and the occlusion it models is real."""

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from padai.perception.visibility import observed_mask, occluder_edges, visible_region
from padai.sim.simulator import Simulator
from padai.world.geometry import box_corners
from padai.world.scenario import load_scenario


@st.composite
def scenes(draw):
    """A sensor at the origin and up to six boxes around it that do not contain it."""
    n = draw(st.integers(0, 6))
    boxes = []
    for _ in range(n):
        x = draw(st.floats(-40, 40))
        y = draw(st.floats(-40, 40))
        yaw = draw(st.floats(-np.pi, np.pi))
        length = draw(st.floats(0.5, 20))
        width = draw(st.floats(0.5, 10))
        box = box_corners(x, y, yaw, length, width)[0]
        if shapely.Polygon(box).buffer(0.05).contains(shapely.Point(0, 0)):
            continue
        boxes.append(box)
    return boxes, draw(st.floats(5, 100))


@settings(max_examples=150, deadline=None)
@given(scenes())
def test_region_contains_sensor_stays_in_range_and_avoids_occluders(scene):
    boxes, range_m = scene
    region = visible_region(np.zeros(2), range_m, occluder_edges(boxes))
    poly = shapely.Polygon(region)
    assert poly.contains(shapely.Point(0.0, 0.0)) or poly.boundary.distance(
        shapely.Point(0, 0)) < 1e-9
    assert np.hypot(*region.T).max() <= range_m + 1e-9
    for box in boxes:
        inner = shapely.Polygon(box).buffer(-0.01)
        assert poly.intersection(inner).area < 1e-6


def test_region_without_occluders_is_the_range_disc():
    region = visible_region(np.array([3.0, -2.0]), 50.0, occluder_edges([]), 0.05)
    area = shapely.Polygon(region).area
    # Chords at 0.05 m sagitta lose about 4/3 * 0.05 / 50 of the disc.
    assert 0.0 < 1.0 - area / (np.pi * 50.0 ** 2) < 2.0 * 0.05 / 50.0


def test_region_behind_a_wall_is_the_exact_shadow():
    # A wall from (10, -5) to (10, 5) seen from the origin casts the shadow of a cone.
    wall = np.array([[10.0, -5.0], [10.5, -5.0], [10.5, 5.0], [10.0, 5.0]])
    region = shapely.Polygon(visible_region(np.zeros(2), 40.0, occluder_edges([wall]), 0.01))
    assert not region.contains(shapely.Point(30.0, 0.0))
    assert not region.contains(shapely.Point(30.0, 14.0))  # inside the cone (slope 0.5)
    assert region.contains(shapely.Point(30.0, 16.0))  # just outside it
    assert region.contains(shapely.Point(9.9, 0.0))


def _ego_behind_truck(d_ego: float):
    """Sensor behind the overtake's truck at lateral offset d_ego; an oncoming car behind it."""
    truck = box_corners(30.0, 0.0, 0.0, 12.0, 2.5)[0]
    oncoming = box_corners(90.0, 3.5, np.pi, 4.6, 1.9)
    region = visible_region(np.array([14.0, d_ego]), 100.0, occluder_edges([truck, oncoming[0]]))
    return observed_mask(region, oncoming)[0]


def test_truck_hides_an_oncoming_car_until_the_ego_moves_out():
    assert not _ego_behind_truck(0.0)
    assert not _ego_behind_truck(0.5)
    assert _ego_behind_truck(1.5)


def test_side_road_agent_hidden_until_it_passes_the_corner():
    sc = load_scenario('t_intersection')
    sim = Simulator(sc)
    building_edges = occluder_edges(sim.buildings)
    sensor = np.array([-29.0, -1.75])  # the ego 30 m before the junction
    region = visible_region(sensor, sc.sensor.range_m, building_edges)
    ys = np.arange(-60.0, 0.0, 0.5)
    cars = box_corners(np.full_like(ys, 1.75), ys, np.pi / 2, 4.6, 1.9)
    seen = observed_mask(region, cars)
    first = ys[np.argmax(seen)]
    assert not seen[ys < -15.0].any()  # deep in the side road: hidden
    assert seen[ys > first].all()  # once past the corner's sight line it stays visible
    assert -12.0 < first < -5.0  # emerges only near the corner


@pytest.mark.parametrize('name', ['v1/crossroad', 'crossroad'])
def test_hidden_agents_never_reach_the_observation(name):
    """Benchmark v1 places the crossing cars at the start, v2 at their trigger: either way
    an agent is observed only once seen, and present-but-hidden agents stay out."""
    sc = load_scenario(name)
    sim = Simulator(sc)
    obs = sim.reset('both', seed=4)
    from padai.planners import ConstantSpeedPlanner
    planner = ConstantSpeedPlanner()
    planner.reset(sc)
    ever_seen, hidden_steps = set(), 0
    while True:
        rec = sim.record.steps[-1]
        ever_seen |= {int(i) for i, s in zip(rec.agent_ids, rec.observed) if s}
        hidden_steps += int((~rec.observed).any())
        assert {a.agent_id for a in obs.agents} <= ever_seen
        for a in obs.agents:
            assert a.history[-1, 0] <= obs.t_s
            assert a.time_since_seen_s <= sim.perception.config.memory_s
        res = sim.step(planner.plan(obs))
        obs = res.observation
        if res.outcome.name != 'RUNNING':
            break
    assert hidden_steps > 0 and ever_seen  # there was something to hide, and it was seen


def shadow_reference(origin, range_m, boxes):
    """Independent construction: the range disc minus each box's shadow (the hull of the box
    and its vertices pushed radially far enough that the hull has no edge within range)."""
    disc = shapely.Point(*origin).buffer(range_m, quad_segs=256)
    shadows = []
    for box in boxes:
        rel = box - origin
        far = origin + rel / np.linalg.norm(rel, axis=1, keepdims=True) * 1e4 * range_m
        shadows.append(shapely.MultiPoint(np.concatenate([box, far])).convex_hull)
    return disc.difference(shapely.union_all(shadows)) if shadows else disc


@settings(max_examples=100, deadline=None)
@given(scenes())
def test_region_matches_an_independent_shadow_construction(scene):
    boxes, range_m = scene
    tol = 0.01
    region = shapely.Polygon(visible_region(np.zeros(2), range_m, occluder_edges(boxes), tol))
    reference = shadow_reference(np.zeros(2), range_m, boxes)
    # Only the range arcs are approximated, by chords with sagitta <= tol, each losing at most
    # 2/3 * tol * chord of area; along occluders the two agree exactly.
    assert region.symmetric_difference(reference).area <= 0.7 * 2.0 * np.pi * range_m * tol


def test_boxes_overlap_and_skipping_the_crossing_search_when_nothing_overlaps():
    from padai.perception.visibility import boxes_overlap
    lo = np.array([[0.0, 0.0], [2.0, 2.0], [10.0, 0.0]])
    hi = np.array([[1.0, 1.0], [3.0, 3.0], [11.0, 1.0]])
    assert not boxes_overlap(lo, hi)
    assert boxes_overlap(np.vstack([lo, [[0.5, 0.5]]]), np.vstack([hi, [[2.5, 2.5]]]))
    # Against fixed boxes (the buildings), which are not compared with one another.
    fixed = np.array([[[0.0, 5.0], [1.0, 6.0]], [[0.5, 5.5], [1.5, 6.5]]])
    assert not boxes_overlap(lo, hi, fixed)
    assert boxes_overlap(lo[:1], hi[:1], np.array([[[0.9, 0.9], [4.0, 4.0]]]))
    assert not boxes_overlap(lo[:0], hi[:0], fixed)
    # Separate boxes: the region is the same with and without the crossing search.
    boxes = [box_corners(20.0, 0.0, 0.3, 6.0, 2.0)[0], box_corners(-15.0, 8.0, 1.0, 4.0, 2.0)[0]]
    edges = occluder_edges(boxes)
    np.testing.assert_array_equal(visible_region(np.zeros(2), 50.0, edges),
                                  visible_region(np.zeros(2), 50.0, edges, may_overlap=False))
