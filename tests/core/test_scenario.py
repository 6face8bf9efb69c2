"""Scenario files load into typed objects; every kind of mistake names file and key."""

from pathlib import Path

import pytest
import yaml

from padai.config import ConfigError
from padai.world.scenario import list_scenarios, load_scenario, SCENARIO_DIR


def test_the_three_paper_scenarios_are_shipped():
    assert list_scenarios() == ['crossroad', 'overtake', 't_intersection']
    ov = load_scenario('overtake')
    assert ov.mode_names == ('none', 'early', 'late', 'several')
    truck = ov.agents[0]
    assert truck.agent_class == 'truck' and truck.length_m == 12.0
    assert 4.0 <= truck.desired_speed_mps[0] <= truck.desired_speed_mps[1] <= 6.0
    assert load_scenario('crossroad').mode_names == ('none', 'left', 'right', 'both')
    assert len(load_scenario('crossroad').buildings) == 4
    assert load_scenario('t_intersection').modes['yielding'].agents[0].yielding


def test_paper_speeds():
    for name, limit in (('overtake', 15.0), ('t_intersection', 13.9), ('crossroad', 13.9)):
        sc = load_scenario(name)
        lane = {lane.lane_id: lane for lane in sc.lanes}[sc.ego.route[0]]
        assert lane.speed_limit_mps == limit
        assert sc.ego.start_speed_mps[0] >= 8.0  # enters at urban speed, not from standstill
        for mode in sc.modes.values():
            for agent in mode.agents:
                assert 8.0 <= agent.desired_speed_mps[0] <= agent.desired_speed_mps[1] <= 15.0


def broken(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load((SCENARIO_DIR / 'crossroad.yaml').read_text())
    edit(data)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('edit, key, words', [
    (lambda d: d.pop('timeout_s'), 'timeout_s', 'missing'),
    (lambda d: d.update(timeout_s='long'), 'timeout_s', 'expected a number'),
    (lambda d: d.update(timeout_s=-3), 'timeout_s', 'expected a number in'),
    (lambda d: d.update(colour='red'), 'colour', 'unknown key'),
    (lambda d: d['sensor'].update(range_mm=3), 'sensor.range_mm', 'unknown key'),
    (lambda d: d['ego'].update(route=['nowhere']), 'ego.route', 'expected lane ids'),
    (lambda d: d['lanes'][0].update(centerline=[[0, 0]]), 'lanes[0].centerline',
     'at least 2'),
    (lambda d: d['modes']['left']['agents'][0].update(**{'class': 'bus'}),
     'modes.left.agents[0].class', 'one of car, truck'),
    (lambda d: d['modes']['left']['agents'][0]['arrival'].update(offset_s=[2, 1]),
     'modes.left.agents[0].arrival.offset_s', 'low <= high'),
    (lambda d: d['modes']['left']['agents'][0].update(start_s_m=3),
     'modes.left.agents[0].start_s_m', 'exactly one of'),
    # What the road and the simulator take for granted (issue 15): a coordinate of 1e9 m made
    # the road resample 7.45 GiB of centreline, 1e300 raised OverflowError, a repeated point
    # divided by zero in the fillet; buildings are used as convex polygons.
    (lambda d: d['lanes'][0].update(centerline=[[-150.0, -1.75], [1e9, -1.75]]),
     'lanes[0].centerline[1]', 'expected coordinates within +-100000 m'),
    (lambda d: d['lanes'][0].update(centerline=[[-150.0, -1.75], [1e300, -1.75]]),
     'lanes[0].centerline[1]', 'expected coordinates within +-100000 m'),
    (lambda d: d['lanes'][0].update(centerline=[[-150.0, -1.75], [-150.0, -1.75],
                                                [100.0, -1.75]]),
     'lanes[0].centerline[1]', 'at least 0.001 m from the one before'),
    (lambda d: d['buildings'][0].update(polygon=[[-60, -60], [-5.5, -60], [-30, -30],
                                                 [-5.5, -5.5], [-60, -5.5]]),
     'buildings[0].polygon', 'turns the other way at vertex 2'),
    (lambda d: d['buildings'][0].update(polygon=[[-60, -60], [-5.5, -5.5], [-5.5, -60],
                                                 [-60, -5.5]]),
     'buildings[0].polygon', 'turns the other way'),  # a bow tie: its edges cross
    (lambda d: d['buildings'][0].update(polygon=[[-30, -10], [-41.76, -46.18], [-10.98, -23.82],
                                                 [-49.02, -23.82], [-18.24, -46.18]]),
     'buildings[0].polygon', 'winds round 2 times'),  # a pentagram: every turn one way
    (lambda d: d['buildings'][0].update(polygon=[[-60, -60], [-30, -60], [-5.5, -60]]),
     'buildings[0].polygon', 'no area'),
    (lambda d: d['buildings'][0].update(polygon=[[-60, -60], [-5.5, -60], [-5.5, -60],
                                                 [-60, -5.5]]),
     'buildings[0].polygon', 'vertex 2 repeats vertex 1'),
    (lambda d: d['buildings'][1].update(id=2.5), 'buildings[1].id', 'expected an integer'),
    (lambda d: d['buildings'][1].update(id=1), 'buildings[1].id',
     'expected an id no other entry has, got 1'),
    (lambda d: d['ego'].update(goal_s_m=300.0), 'ego.goal_s_m',
     'expected at most the length of the route main_e, 250.0 m'),
    (lambda d: d['ego'].update(start_s_m=[80.0, 400.0]), 'ego.start_s_m',
     'expected less than goal_s_m'),
    (lambda d: d['modes']['left']['agents'][0]['arrival'].update(at_s_m=241.0),
     'modes.left.agents[0].arrival.at_s_m', 'the length of the route south, 240.0 m'),
])
def test_bad_files_fail_with_one_line_naming_file_and_key(tmp_path, edit, key, words):
    path = broken(tmp_path, edit)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert '\n' not in msg
    assert msg.startswith(f'{path}: {key}:')
    assert words in msg


def test_unknown_scenario_and_unreadable_file(tmp_path):
    with pytest.raises(ConfigError, match='unknown scenario'):
        load_scenario('motorway')
    with pytest.raises(ConfigError, match='cannot read'):
        load_scenario(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_scenario(bad)


def test_route_lengths_count_the_fillets(tmp_path):
    """The T-junction's side car turns on a filleted corner: its route is 182.4 m long, the
    centrelines without the fillet 183.5 m. A stop line is checked against the first."""
    data = yaml.safe_load((SCENARIO_DIR / 't_intersection.yaml').read_text())
    agent = data['modes']['yielding']['agents'][0]
    assert agent['route'] == ['side_in', 'side_left']
    path = tmp_path / 'stop.yaml'
    for stop_m in (182.3, 182.5):
        agent['stop_line_s_m'] = stop_m
        path.write_text(yaml.safe_dump(data))
        if stop_m < 182.4:
            assert load_scenario(path).modes['yielding'].agents[0].stop_line_s_m == stop_m
        else:
            with pytest.raises(ConfigError, match=r'stop_line_s_m: .* side_in\+side_left, '
                                                  r'182\.4 m, got 182\.5'):
                load_scenario(path)
