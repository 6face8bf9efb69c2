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
- `PROBE`: for subscribers that must see every message of any publisher, outside nodes'
  included (the orchestrator, its latency probe): COMMAND's policies (volatile matches a
  volatile and a transient local publisher alike) with OBSERVER's depth.
- `CLOCK`: /clock, as ROS 2 publishes it (best effort would also do; reliable keeps replays
  and lockstep exact).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _reliable(depth: int, latched: bool) -> QoSProfile:
    """Reliable, keep-last `depth`; transient local if `latched`, else volatile."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


LATCHED = _reliable(1, latched=True)
STEP = _reliable(1, latched=True)  # the same policies as LATCHED; a different role
CLOCK = _reliable(10, latched=False)
OBSERVER = _reliable(1000, latched=True)
COMMAND = _reliable(10, latched=False)
PROBE = _reliable(1000, latched=False)
