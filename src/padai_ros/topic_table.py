"""The topics (and services) each node of the stack publishes and subscribes to, read from the
ROS graph of the real nodes, as the Markdown page `docs/topics.md`:

    python -m padai_ros.topic_table > docs/topics.md

The nodes (sim, visibility, prediction, planner and gate with their defaults, viz saving to a
temporary file) are made in one process with their default parameters, and what each one offers
is read back from the graph: names, types and the QoS policies that decide matching
(reliability and durability; the history depth is not in the graph). So the page cannot drift
from the code; a test regenerates it and compares. The record and replay nodes are left out:
their topics are whatever they are told to record or the bag holds (`docs/bags.md`).
"""

from __future__ import annotations

import sys
import tempfile
import time

# (module, class, package) of each node, in the order of the page.
NODES = (('padai_sim.sim_node', 'SimNode', 'padai_sim'),
         ('padai_planner.visibility_node', 'VisibilityNode', 'padai_planner'),
         ('padai_planner.prediction_node', 'PredictionNode', 'padai_planner'),
         ('padai_planner.planner_node', 'PlannerNode', 'padai_planner'),
         ('padai_planner.gate_node', 'GateNode', 'padai_planner'),
         ('padai_bringup.viz_node', 'VizNode', 'padai_bringup'))
# Endpoints every rclpy node has, not part of the stack's interface.
_INFRASTRUCTURE = ('/rosout', '/parameter_events')


def _qos_words(profile) -> str:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    reliability = {ReliabilityPolicy.RELIABLE: 'reliable',
                   ReliabilityPolicy.BEST_EFFORT: 'best effort'}.get(profile.reliability, '?')
    durability = {DurabilityPolicy.TRANSIENT_LOCAL: 'transient local',
                  DurabilityPolicy.VOLATILE: 'volatile'}.get(profile.durability, '?')
    return f'{reliability}, {durability}'


def endpoints(settle_s: float = 1.0) -> list[dict]:
    """Per node: its name, package, and sorted (topic, type, QoS) rows of what it publishes
    and subscribes to, and its services (parameter services left out)."""
    import importlib

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from padai_ros.node import report_ready

    with tempfile.TemporaryDirectory(prefix='padai-topics-') as tmp:
        context = rclpy.Context()
        rclpy.init(args=['--ros-args', '-p', 'viz:mode:=save', '-p', f'viz:path:={tmp}/t.rrd'],
                   context=context)
        nodes = []
        try:
            for module, cls, _ in NODES:
                nodes.append(getattr(importlib.import_module(module), cls)(context=context))
                report_ready(nodes[-1])  # as `spin_node` does once a node is made
            executor = SingleThreadedExecutor(context=context)
            for node in nodes:
                executor.add_node(node)
            end = time.monotonic() + settle_s
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            return [_node_rows(nodes[0], node, package)
                    for node, (_, _, package) in zip(nodes, NODES)]
        finally:
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown(context=context)


def _node_rows(probe, node, package: str) -> dict:
    name, ns = node.get_name(), node.get_namespace()

    def rows(names_and_types, info_of) -> list[tuple[str, str, str]]:
        out = []
        for topic, types in names_and_types:
            if topic in _INFRASTRUCTURE:
                continue
            profiles = [i.qos_profile for i in info_of(topic) if i.node_name == name]
            qos = _qos_words(profiles[0]) if profiles else '?'
            out.append((topic, ', '.join(types), qos))
        return sorted(out)

    services = sorted((s, ', '.join(t)) for s, t in probe.get_service_names_and_types_by_node(
        name, ns) if not s.startswith(f'{ns.rstrip("/")}/{name}/'))
    return {'node': name, 'package': package,
            'publishes': rows(probe.get_publisher_names_and_types_by_node(name, ns),
                              probe.get_publishers_info_by_topic),
            'subscribes': rows(probe.get_subscriber_names_and_types_by_node(name, ns),
                               probe.get_subscriptions_info_by_topic),
            'services': services}


def markdown(table: list[dict]) -> str:
    """The page: one section per node, a row per topic."""
    lines = ['# Topics of the stack', '',
             'Generated from the running nodes by `python -m padai_ros.topic_table > '
             'docs/topics.md`',
             '(`src/padai_ros/topic_table.py`); a test regenerates it, so it cannot drift from '
             'the code. Topic',
             'names come from `padai_ros.topics`, and every one can be remapped. QoS gives the '
             'policies that',
             'decide matching: of the named profiles of `padai_ros.qos`, LATCHED, STEP and '
             'OBSERVER are',
             'reliable, transient local; COMMAND, CLOCK and PROBE reliable, volatile. The '
             'planner is shown with',
             'its defaults (`planner:=padai`, `predictions:=topic`); other planners do not '
             'subscribe to the',
             'predictions. The gate (`padai stack up --gate`) takes what the planner publishes; '
             'the sim then',
             'follows `/padai/gate/trajectory` instead (remapped). The record and replay nodes '
             'are in [bags.md](bags.md).', '']
    for entry in table:
        lines.append(f'## `{entry["node"]}` ({entry["package"]})\n')
        lines.append('| direction | topic | type | QoS |')
        lines.append('|---|---|---|---|')
        for direction in ('publishes', 'subscribes'):
            for topic, kind, qos in entry[direction]:
                lines.append(f'| {direction} | `{topic}` | `{kind}` | {qos} |')
        for service, kind in entry['services']:
            lines.append(f'| serves | `{service}` | `{kind}` | service |')
        lines.append('')
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.stdout.write(markdown(endpoints()))
