"""padai_msgs: every interface survives serialisation; field names, types and units."""

import importlib
import itertools
from pathlib import Path

import pytest
from rosidl_parser import definition

pytestmark = [
    # lark, which rosidl_parser imports, still uses the sre_* modules Python 3.11 deprecates.
    pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning"),
]

REPO_ROOT = Path(__file__).resolve().parents[2]


def interface_names(kind):
    """
    Return the names of the padai_msgs interfaces of one kind, read from the package source.

    Reading the source, not the generated code, means an interface that was added to msg/ but
    not to CMakeLists.txt shows up as a failing test instead of going unnoticed.

    :param kind: 'msg' or 'srv'
    :return: sorted interface names, e.g. ['AgentArray', 'AgentState', ...]
    """
    return sorted(path.stem for path in (REPO_ROOT / 'padai_msgs' / kind).glob(f'*.{kind}'))


MESSAGES = interface_names('msg')
SERVICES = interface_names('srv')

# autoware_planning_msgs/TrajectoryPoint, in order; the scalars are float64 here (float32 there).
AUTOWARE_TRAJECTORY_POINT = [
    ('time_from_start', 'builtin_interfaces/Duration'),
    ('pose', 'geometry_msgs/Pose'),
    ('longitudinal_velocity_mps', 'double'),
    ('lateral_velocity_mps', 'double'),
    ('acceleration_mps2', 'double'),
    ('heading_rate_rps', 'double'),
    ('front_wheel_angle_rad', 'double'),
    ('rear_wheel_angle_rad', 'double'),
]

UNIT_SUFFIXES = ('_m', '_mps', '_mps2', '_rad', '_rps', '_s')
UNITLESS_FLOATS = {'probability'}

_INTEGER_BITS = {
    'int8': 8, 'int16': 16, 'int32': 32, 'int64': 64,
    'uint8': 8, 'uint16': 16, 'uint32': 32, 'uint64': 64,
}


def filled_message(msg_class, counter):
    """
    Return an instance of msg_class with every field, nested ones included, off its default.

    Each scalar gets a value of its own from counter, chosen to catch narrowing: doubles are not
    representable as float32, unsigned integers sit near the top of their range, signed ones are
    negative, strings are not ASCII. Sequences get two elements (bounded ones up to their bound).

    :param msg_class: a generated message class
    :param counter: an iterator of distinct ints, shared through the recursion
    """
    msg = msg_class()
    for name, slot in zip(msg_class.get_fields_and_field_types(), msg_class.SLOT_TYPES):
        setattr(msg, name, _value(slot, counter))
    return msg


def _value(slot, counter):
    if isinstance(slot, definition.AbstractNestedType):
        if isinstance(slot, definition.Array):
            length = slot.size
        elif isinstance(slot, definition.BoundedSequence):
            length = min(2, slot.maximum_size)
        else:
            length = 2
        return [_value(slot.value_type, counter) for _ in range(length)]
    if isinstance(slot, definition.NamespacedType):
        module = importlib.import_module('.'.join(slot.namespaces))
        return filled_message(getattr(module, slot.name), counter)
    if isinstance(slot, definition.AbstractGenericString):
        return f'\u00e9tat-{next(counter)}'
    n = next(counter)
    typename = slot.typename
    if typename == 'double':
        return n + 0.1
    if typename == 'float':
        return n + 0.5
    if typename == 'boolean':
        return True
    if typename in ('octet', 'byte'):
        return bytes([n % 256])
    if typename == 'char':
        return chr(ord('a') + n % 26)
    bits = _INTEGER_BITS[typename]
    return (2 ** bits - 1 - n) if typename.startswith('u') else -n


def _classes(ros_interfaces, kind, name):
    if kind == 'msg':
        return [getattr(ros_interfaces.msg, name)]
    service = getattr(ros_interfaces.srv, name)
    return [service.Request, service.Response]


@pytest.mark.parametrize(
    ('kind', 'name'), [('msg', m) for m in MESSAGES] + [('srv', s) for s in SERVICES])
def test_round_trip_keeps_every_field(ros_interfaces, kind, name):
    """A message with no field at its default deserialises to an equal message."""
    for msg_class in _classes(ros_interfaces, kind, name):
        msg = filled_message(msg_class, itertools.count(1))
        default = msg_class()
        for field in msg_class.get_fields_and_field_types():
            assert getattr(msg, field) != getattr(default, field), f'{field} left at default'

        data = ros_interfaces.serialization.serialize_message(msg)
        back = ros_interfaces.serialization.deserialize_message(data, msg_class)

        for field in msg_class.get_fields_and_field_types():
            assert getattr(back, field) == getattr(msg, field), field
        assert back == msg


def test_trajectory_point_has_autowares_fields_as_float64(ros_interfaces):
    """TrajectoryPoint matches autoware_planning_msgs/TrajectoryPoint but for float64."""
    fields = ros_interfaces.msg.TrajectoryPoint.get_fields_and_field_types()
    assert list(fields.items()) == AUTOWARE_TRAJECTORY_POINT


@pytest.mark.parametrize('name', MESSAGES)
def test_float_fields_name_their_unit(ros_interfaces, name):
    """Every float64 field (or sequence of them) carries its SI unit in its name."""
    fields = getattr(ros_interfaces.msg, name).get_fields_and_field_types()
    for field, type_name in fields.items():
        assert type_name not in ('float', 'sequence<float>'), f'{field} is float32'
        if type_name in ('double', 'sequence<double>') and field not in UNITLESS_FLOATS:
            assert field.endswith(UNIT_SUFFIXES), f'{field} has no unit suffix'


def test_every_interface_file_has_a_comment_header():
    """Each .msg/.srv file opens with a comment saying what it is and its units."""
    for kind, names in (('msg', MESSAGES), ('srv', SERVICES)):
        for name in names:
            text = (REPO_ROOT / 'padai_msgs' / kind / f'{name}.{kind}').read_text()
            assert text.startswith('# '), f'{name}.{kind} has no comment header'
