"""docs/topics.md is what the nodes offer: regenerated from the real nodes' graph entries."""

from pathlib import Path

import pytest

pytestmark = [
    # lark, which the ROS message packages pull in, still uses the sre_* modules 3.11 deprecates.
    pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning"),
]

PAGE = Path(__file__).resolve().parents[2] / 'docs' / 'topics.md'


def test_the_topics_page_matches_the_nodes(ros_interfaces):
    from padai_ros.topic_table import endpoints, markdown
    table = endpoints()
    assert [e['node'] for e in table] == ['sim', 'visibility', 'prediction', 'planner', 'gate',
                                          'viz']
    sim = table[0]
    gate = table[4]  # takes the sim's two inputs, publishes what the gated sim follows
    assert {t for t, _, _ in gate['subscribes']} >= {'/padai/planning/trajectory',
                                                      '/padai/ego/path_command'}
    assert ('/padai/gate/trajectory', 'padai_msgs/msg/Trajectory',
            'reliable, transient local') in gate['publishes']
    assert ('/padai/map', 'padai_msgs/msg/LaneMap', 'reliable, transient local') in sim[
        'publishes']
    assert sim['services'] == [('/padai/reset_episode', 'padai_msgs/srv/ResetEpisode')]
    assert markdown(table) == PAGE.read_text(), (
        'docs/topics.md is out of date: python -m padai_ros.topic_table > docs/topics.md')
