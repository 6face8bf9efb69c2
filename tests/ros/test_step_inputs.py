"""padai_ros.node.StepInputs: steps complete once, late and repeated messages are dropped, a
new episode (stamp 0) starts over without mixing in the previous one's tail, and a node that
missed stamp-0 messages starts the new episode from its next complete step."""

from padai_ros import node


def feed(inputs, *items):
    return [inputs.put(name, ns, f'{name}@{ns}') for name, ns in items]


def test_a_step_completes_once_when_every_input_is_in():
    s = node.StepInputs(('a', 'b'))
    assert feed(s, ('a', 100), ('b', 200)) == [None, None]
    assert s.put('b', 100, 'b@100') == {'a': 'a@100', 'b': 'b@100'}
    assert s.put('a', 100, 'again') is None  # the same step again
    assert s.put('a', 50, 'late') is None and 50 not in s.by_stamp  # older than done


def test_a_new_episode_drops_the_previous_tail():
    s = node.StepInputs(('a', 'b'))
    feed(s, ('a', 100), ('b', 100), ('a', 200))  # step 100 done; 200 partial
    assert s.put('a', 0, 'a@0') is None  # stamp 0: a new episode; the partial 200 is gone
    assert 200 not in s.by_stamp
    assert s.put('b', 200, 'old tail') is None  # the previous episode's end, in flight
    assert s.put('b', 0, 'b@0') == {'a': 'a@0', 'b': 'b@0'}
    feed(s, ('a', 200))
    assert s.put('b', 200, 'new') == {'a': 'a@200', 'b': 'new'}  # no old message mixed in


def test_a_new_episode_starts_from_any_complete_step_when_stamp_0_was_missed():
    """Episode-start lockout (issue 15): a node that lost one stamp-0 message (a depth-1 queue
    overwrote it) takes the next complete step of the new episode instead of waiting for the
    rest of it."""
    s = node.StepInputs(('a', 'b'))
    feed(s, ('a', 900), ('b', 900))  # the previous episode ended at 900
    assert s.put('b', 0, 'b@0') is None  # a@0 never comes
    assert s.put('a', 100, 'a@100') is None
    assert s.put('b', 100, 'b@100') == {'a': 'a@100', 'b': 'b@100'}
    feed(s, ('a', 200))
    assert s.put('b', 200, 'b@200') == {'a': 'a@200', 'b': 'b@200'}


def test_a_new_episode_is_found_when_every_stamp_0_message_was_missed():
    s = node.StepInputs(('a', 'b'))
    feed(s, ('a', 900), ('b', 900))
    assert s.put('a', 100, 'a@100') is None  # earlier than the previous episode's end
    assert s.put('b', 100, 'b@100') == {'a': 'a@100', 'b': 'b@100'}
    assert s.done_ns == 100


def test_a_late_message_does_not_bring_back_a_step_already_passed():
    """Step 100 was overtaken by 200 (a@100 forgotten): a late b@100 is kept aside alone and
    makes no step."""
    s = node.StepInputs(('a', 'b'))
    feed(s, ('a', 100), ('a', 200), ('b', 200))
    assert s.put('b', 100, 'late') is None and s.done_ns == 200
