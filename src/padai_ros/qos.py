"""Named QoS profiles: every publisher and subscriber of the stack takes one of these.

- `LATCHED`: data that changes once an episode (map, buildings): transient local, so a node
  that starts late still gets the last one.
- `STEP`: per-step streams (states, perception, plans): reliable, so lockstep never loses a
  step, with a short history (a slow node sees the newest data, not a backlog).
- `CLOCK`: /clock, as ROS 2 publishes it (best effort would also do; reliable keeps replays
  and lockstep exact).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STEP = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)
CLOCK = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
