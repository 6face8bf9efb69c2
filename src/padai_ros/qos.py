"""Named QoS profiles: every publisher and subscriber of the stack takes one of these.

- `LATCHED`: data that changes once an episode (map, buildings): transient local, so a node
  that starts late still gets the last one.
- `STEP`: per-step streams (states, perception, plans): reliable, so lockstep never loses a
  step, keeping the last message only, transient local: a subscriber that matches late (the
  first step of a run can go out before every subscription has matched its publisher) still
  gets the step that is waiting for an answer, and a slow one sees the newest data, not a
  backlog. In lockstep only one message per topic is ever in flight.
- `COMMAND`: what the sim takes from any publisher (trajectories, paths): reliable and
  volatile, as rclpy's default publisher, so other stacks' nodes match it as they are.
- `OBSERVER`: for subscribers that must see every step although they are slow (visualisation,
  probes, tests): STEP's reliability and durability with a deep queue.
- `CLOCK`: /clock, as ROS 2 publishes it (best effort would also do; reliable keeps replays
  and lockstep exact).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STEP = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
OBSERVER = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
