"""The vectorised and grid observations: only what the ego perceives, ego-centric and invariant
to where the scene lies in the world, masks that match the real counts."""

import dataclasses
import math

import numpy as np
import pytest

from padai.decision.primitives import frenet_state, generate
from padai.learning.env import execute
from padai.perception.grid import cell_of
from padai.perception.observe import observe
from padai.perception.sensor import PerceptionConfig
from padai.perception.vectors import lane_key_points, ObservationConfig, PolylineType, to_ego_frame
from padai.sim.simulator import Simulator
from padai.types import Observation, Outcome
from padai.world.road import Lane, Polyline, RoadMap
from padai.world.scenario import load_scenario

CFG = ObservationConfig()


def rollout(name, mode, seed, t_exec_s=0.5):
    """Decisions every t_exec_s at the entry speed, in lane, with no mechanism; yields
    (sim, observation, ego history) before each decision."""
    sc = load_scenario(name)
    sim = Simulator(sc)
    obs = sim.reset(mode, seed)
    v0 = obs.ego.v_mps
    while True:
        yield sim, obs, [st.ego for st in sim.record.steps[-(CFG.ego_history_steps + 1):]]
        path = obs.road.route_path
        prim = generate(frenet_state(obs.ego, path), min(v0, obs.ego.v_mps + 3.0), 0.0, path,
                        obs.t_s, sc.ego.limits)
        ex = execute(sim, obs, prim, t_exec_s, None)
        obs = ex.result.observation
        if ex.result.outcome is not Outcome.RUNNING:
            return


def polylines(o, kind):
    """Valid vectors [n, F] of each polyline of a type."""
    idx = np.flatnonzero(o['polyline_type'] == kind)
    return [o['vectors'][i][o['vector_mask'][i]] for i in idx]


@pytest.mark.parametrize('name, mode, seed', [('crossroad', 'both', 1),
                                              ('t_intersection', 'late', 2),
                                              ('overtake', 'early', 5)])
def test_a_hidden_agent_never_appears(name, mode, seed):
    saw_hidden = saw_observed = 0
    grid_cfg = dataclasses.replace(CFG, representation='grid')
    for sim, obs, hist in rollout(name, mode, seed):
        o = observe(obs, hist, CFG)
        grid = observe(obs, hist, grid_cfg)['grid']
        tracks = polylines(o, PolylineType.AGENT)
        assert len(tracks) == len(obs.agents)
        # Each agent polyline ends at the last observed point of one observed agent.
        for track, agent in zip(tracks, obs.agents):
            last = to_ego_frame(obs.ego, agent.history[-1, 1:3]) / CFG.range_m
            np.testing.assert_allclose(track[-1, 2:4], last, atol=1e-6)
        step = sim.record.steps[-1]
        seen_ids = {a.agent_id for a in obs.agents}
        points = np.concatenate([t[:, 0:4].reshape(-1, 2) for t in tracks] or [np.zeros((0, 2))])
        for agent_id, state in zip(step.agent_ids, step.agent_states):
            if agent_id in seen_ids:
                saw_observed += 1
                continue
            saw_hidden += 1
            assert not step.observed[list(step.agent_ids).index(agent_id)]
            local = to_ego_frame(obs.ego, state[:2])
            if len(points):
                assert np.hypot(*(points * CFG.range_m - local).T).min() > 2.0
            cell = cell_of(grid_cfg, *local)
            if cell is not None and not obs.agents:
                assert grid[2][cell] == 0.0 and grid[3][cell] == 0.0
    assert saw_hidden and saw_observed, 'the rollout never had both a hidden and a seen agent'


def moved(obs, history, angle, shift):
    """The same scene rotated by `angle` and shifted by `shift` in the world."""
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])

    def f(xy):
        return np.asarray(xy, dtype=np.float64) @ rot.T + shift

    def ego(e):
        x, y = f([e.x_m, e.y_m])
        return dataclasses.replace(e, x_m=float(x), y_m=float(y), yaw_rad=e.yaw_rad + angle)

    lanes = [Lane(lane.lane_id, Polyline(f(lane.path.xy), spacing_m=lane.path.step * (1 + 1e-9)),
                  lane.width_m, lane.speed_limit_mps, lane.successors)
             for lane in obs.road.lanes.values()]
    road = RoadMap(lanes, obs.road.ego_route, [f(j) for j in obs.scenario.junctions])
    agents = []
    for a in obs.agents:
        h = a.history.copy()
        h[:, 1:3], h[:, 4] = f(h[:, 1:3]), h[:, 4] + angle
        x, y = f([a.x_m, a.y_m])
        agents.append(dataclasses.replace(a, x_m=float(x), y_m=float(y),
                                          yaw_rad=a.yaw_rad + angle, history=h))
    return (Observation(obs.t_s, ego(obs.ego), f(obs.sensor_xy), f(obs.visible_region),
                        tuple(agents), road, obs.scenario), [ego(e) for e in history])


@pytest.mark.parametrize('angle, shift', [(0.7, (123.4, -56.7)), (-2.9, (-1000.0, 250.0)),
                                          (math.pi / 2, (0.0, 0.0))])
def test_invariant_to_a_global_rotation_and_translation(angle, shift):
    with_agents = 0
    for sim, obs, hist in rollout('crossroad', 'both', 1):
        if obs.t_s < 1.0:  # a full ego history
            continue
        a = observe(obs, hist, CFG)
        b = observe(*moved(obs, hist, angle, np.array(shift)), CFG)
        assert a.keys() == b.keys()
        for key in a:
            assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape
            np.testing.assert_allclose(a[key], b[key], atol=1e-5, err_msg=key)
        with_agents += bool(obs.agents)
    assert with_agents >= 2


@pytest.mark.parametrize('cfg', [CFG, dataclasses.replace(CFG, lane_edges=True, max_polylines=64)])
def test_masks_match_the_counts_and_padding_is_zero(cfg):
    for sim, obs, hist in rollout('crossroad', 'both', 1, t_exec_s=1.0):
        o = observe(obs, hist, cfg)
        vec, vm, pt, pm = o['vectors'], o['vector_mask'], o['polyline_type'], o['polyline_mask']
        assert vec.shape == (cfg.max_polylines, cfg.max_vectors, 9) and vec.dtype == np.float32
        assert vm.dtype == np.bool_ and pm.dtype == np.bool_ and pt.dtype == np.int64
        np.testing.assert_array_equal(vm, vec[..., 8] == 1.0)
        np.testing.assert_array_equal(pm, vm.any(axis=1))
        np.testing.assert_array_equal(pm, pt != PolylineType.PAD)
        assert (vec[~vm] == 0.0).all() and (pt[~pm] == 0).all()
        # Valid vectors and polylines come first.
        assert (np.diff(vm.astype(int), axis=1) <= 0).all()
        assert (np.diff(pm.astype(int)) <= 0).all()
        # Visible region: vr_vectors vectors of equal length, a closed loop within sensor range.
        vr = np.concatenate(polylines(o, PolylineType.VISIBLE_REGION))
        assert len(vr) == cfg.vr_vectors and (pt == 1).sum() == cfg.vr_polylines
        np.testing.assert_allclose(vr[1:, 0:2], vr[:-1, 2:4], atol=1e-6)
        np.testing.assert_allclose(vr[0, 0:2], vr[-1, 2:4], atol=1e-6)
        # Equal arc length along the boundary: chords of that length, shorter across corners.
        ring = np.concatenate([obs.visible_region, obs.visible_region[:1]])
        step = np.hypot(*np.diff(ring, axis=0).T).sum() / cfg.vr_vectors / cfg.range_m
        lengths = np.hypot(*(vr[:, 2:4] - vr[:, 0:2]).T)
        assert lengths.max() <= step * (1 + 1e-5)
        assert np.median(lengths) == pytest.approx(step, rel=1e-3)
        sensor = to_ego_frame(obs.ego, obs.sensor_xy) / cfg.range_m
        reach = obs.scenario.sensor.range_m / cfg.range_m
        assert np.hypot(*(vr[:, 0:2] - sensor).T).max() <= reach + 1e-4
        # Ego history: one polyline ending at the origin, heading +x, at the ego's speed.
        (ego_track,) = polylines(o, PolylineType.EGO)
        assert len(ego_track) == max(1, min(len(hist) - 1, cfg.ego_history_steps))
        np.testing.assert_allclose(ego_track[-1, 2:8],
                                   [0, 0, obs.ego.v_mps / cfg.speed_scale_mps, 1, 0, 0],
                                   atol=1e-6)
        # Agents: one polyline each, times in the past, at most history_steps vectors.
        tracks = polylines(o, PolylineType.AGENT)
        assert len(tracks) == min(len(obs.agents), cfg.max_agents)
        for t in tracks:
            assert 1 <= len(t) <= cfg.history_steps
            oldest = max(cfg.history_steps * obs.scenario.dt_s, PerceptionConfig().memory_s)
            assert (t[:, 7] <= 1e-6).all() and (t[:, 7] >= -oldest - 1e-6).all()
        # Lanes: every pair of consecutive key points in sensor range is one vector.
        n_pairs = 0
        for pts in lane_key_points(obs.road, cfg.lane_spacing_m, cfg.lane_edges):
            inside = np.hypot(*(pts - obs.sensor_xy).T) <= obs.scenario.sensor.range_m
            n_pairs += int((inside[1:] & inside[:-1]).sum())
        lanes = polylines(o, PolylineType.LANE)
        assert sum(len(t) for t in lanes) == n_pairs
        for t in lanes:
            np.testing.assert_allclose(np.hypot(t[:, 5], t[:, 6]), 1.0, atol=1e-5)
            np.testing.assert_allclose(t[1:, 0:2], t[:-1, 2:4], atol=1e-6)
            assert (t[:, 4] == 0).all() and (t[:, 7] == 0).all()
        assert (pt == PolylineType.LANE).sum() == len(lanes) > 0
        np.testing.assert_allclose(o['ego_state'][:3], [obs.ego.v_mps / 15.0,
                                                        obs.ego.a_mps2 / 8.0, 0.0], atol=1e-6)


def test_without_the_visible_region_there_is_no_vr_polyline():
    off = dataclasses.replace(CFG, use_visible_region=False)
    sim, obs, hist = next(rollout('overtake', 'early', 5))
    a, b = observe(obs, hist, CFG), observe(obs, hist, off)
    assert (b['polyline_type'] != PolylineType.VISIBLE_REGION).all()
    n = CFG.vr_polylines
    # Everything else is the same, moved up by the visible region's polylines.
    np.testing.assert_array_equal(b['vectors'][:-n], a['vectors'][n:])
    np.testing.assert_array_equal(b['polyline_type'][:-n], a['polyline_type'][n:])
    grid = observe(obs, hist, dataclasses.replace(off, representation='grid'))['grid']
    assert (grid[0] == 0).all()


def test_grid_shape_and_observed_agents_light_up_their_cells():
    cfg = dataclasses.replace(CFG, representation='grid')
    lit = 0
    for sim, obs, hist in rollout('crossroad', 'both', 1):
        o = observe(obs, hist, cfg)
        assert set(o) == {'grid', 'ego_state'}
        grid = o['grid']
        assert grid.shape == (4, cfg.grid_cells, cfg.grid_cells) and grid.dtype == np.float32
        ego_cell = cell_of(cfg, 0.0, 0.0)
        assert grid[0][ego_cell] == 1.0 and grid[1][ego_cell] == 1.0  # seen, on the road
        assert set(np.unique(grid[:3])) <= {0.0, 1.0}
        for a in obs.agents:
            cell = cell_of(cfg, *to_ego_frame(obs.ego, np.array([a.x_m, a.y_m])))
            if cell is not None:
                assert grid[2][cell] == 1.0
                assert grid[3][cell] == pytest.approx(a.v_mps / cfg.speed_scale_mps, rel=1e-6)
                lit += 1
        if not obs.agents:
            assert (grid[2:] == 0).all()
    assert lit


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match='representation'):
        ObservationConfig(representation='image')
    with pytest.raises(ValueError, match='history_steps'):
        ObservationConfig(history_steps=30, max_vectors=20)
    with pytest.raises(ValueError, match='max_polylines'):
        ObservationConfig(max_polylines=10)
