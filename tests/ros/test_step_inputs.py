"""padai_ros.node.StepInputs: steps complete once, late and repeated messages are dropped, a
new episode (stamp 0) starts over without mixing in the previous one's tail."""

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
