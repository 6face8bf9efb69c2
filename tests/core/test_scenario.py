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
