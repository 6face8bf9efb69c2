"""Every node's config/*.param.yaml: one layout (`/**:` then `ros__parameters:`), and exactly the
fields of the node's parameter dataclass, each at its default, as rclpy loads them."""

import dataclasses
import importlib
from pathlib import Path

import pytest
import yaml

# lark, which the ROS message packages pull in, still uses the sre_* modules 3.11 deprecates.
pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

REPO = Path(__file__).resolve().parents[2]
CONFIG_DIRS = ('padai_sim/config', 'padai_planner/config', 'padai_bringup/config')

# Each parameter file and the dataclass that holds its node's parameters ('module:Class').
PARAMS = {
    'padai_sim/config/sim_node.param.yaml': 'padai_sim.sim_node:SimParams',
    'padai_planner/config/visibility_node.param.yaml':
        'padai_planner.visibility_node:VisibilityParams',
    'padai_planner/config/prediction_node.param.yaml':
        'padai_planner.prediction_node:PredictionParams',
    'padai_planner/config/planner_node.param.yaml': 'padai_planner.planner_node:PlannerParams',
    'padai_planner/config/gate_node.param.yaml': 'padai_planner.gate_node:GateParams',
    'padai_bringup/config/viz_node.param.yaml': 'padai.tools.rerun_log:RerunSink',
    'padai_bringup/config/record_node.param.yaml': 'padai_ros.bag:RecordParams',
    'padai_bringup/config/replay_node.param.yaml': 'padai_ros.bag:ReplayParams',
}


def test_every_param_file_is_checked():
    found = {str(p.relative_to(REPO)) for d in CONFIG_DIRS for p in (REPO / d).glob('*.yaml')
             if p.name.endswith('.param.yaml')}
    assert found == set(PARAMS)


@pytest.fixture(scope='module')
def rclpy_node():
    """A factory of rclpy nodes, destroyed (and rclpy shut down) after the module."""
    import rclpy
    from rclpy.node import Node

    rclpy.init()
    nodes = []

    def make(name, args):
        nodes.append(Node(name, cli_args=['--ros-args', *args]))
        return nodes[-1]

    try:
        yield make
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.parametrize('path', sorted(PARAMS))
def test_param_file_holds_exactly_the_dataclass_fields(path, rclpy_node):
    from padai_ros.node import declare_parameters

    module, _, name = PARAMS[path].partition(':')
    cls = getattr(importlib.import_module(module), name)
    document = yaml.safe_load((REPO / path).read_text())
    assert list(document) == ['/**'] and list(document['/**']) == ['ros__parameters'], path
    values = document['/**']['ros__parameters']
    fields = dataclasses.fields(cls)
    assert set(values) == {f.name for f in fields}, path  # every key a field, every field in
    assert all(f.metadata.get('description') for f in fields)
    defaults = {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(cls()).items()}
    assert values == defaults, path
    # rclpy applies every key of the file (`/**` matches any node name; its overrides are
    # private, but there is no public view of them), and the node's own declaration of its
    # parameters reads them, typed, as the dataclass's values.
    node = rclpy_node(Path(path).name.split('.')[0], ['--params-file', str(REPO / path)])
    assert set(node._parameter_overrides) == set(values), path
    assert declare_parameters(node, cls) == cls()
