"""What rclpy's Python message conversion costs per topic (issue 16's tick profile,
docs/ros.md): for every topic of a bag, the message size and the wall time of
`rclpy.serialization.deserialize_message` (CDR -> Python message, what a subscriber pays for
each message it takes) and of `serialize_message` (what a publisher pays), on this process's
core. Needs the built workspace (`source scripts/env.sh`).

    padai stack up --scenario crossroad --planner padai --realtime --episodes 2 --record out/bag
    python scripts/message_costs.py out/bag
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from importlib import import_module

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from padai_ros.bag_io import read_messages


def message_class(msgtype: str) -> type:
    """'padai_msgs/msg/EgoState' -> padai_msgs.msg.EgoState."""
    package, kind, name = msgtype.split('/')
    return getattr(import_module(f'{package}.{kind}'), name)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('bag', help='a bag written by padai stack up --record')
    p.add_argument('--repeat', type=int, default=3, help='timings per message')
    args = p.parse_args()
    sizes, load_s, dump_s, types = defaultdict(list), defaultdict(list), defaultdict(list), {}
    for m in read_messages(args.bag):
        kind = types.setdefault(m.msgtype, message_class(m.msgtype))
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            msg = deserialize_message(m.data, kind)
            t1 = time.perf_counter()
            serialize_message(msg)
            t2 = time.perf_counter()
            load_s[m.topic].append(t1 - t0)
            dump_s[m.topic].append(t2 - t1)
        sizes[m.topic].append(len(m.data))
    print(f'{"topic":<40} {"msgs":>6} {"bytes":>7} {"deserialize p50/p99 ms":>23} '
          f'{"serialize p50/p99 ms":>21}')
    for topic in sorted(sizes, key=lambda t: -np.median(load_s[t])):
        lp50, lp99 = np.percentile(np.array(load_s[topic]) * 1e3, [50, 99])
        dp50, dp99 = np.percentile(np.array(dump_s[topic]) * 1e3, [50, 99])
        print(f'{topic:<40} {len(sizes[topic]):>6} {np.mean(sizes[topic]):>7.0f} '
              f'{lp50:>12.3f} / {lp99:<8.3f} {dp50:>10.3f} / {dp99:<8.3f}')


if __name__ == '__main__':
    main()
