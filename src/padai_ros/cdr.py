"""The trajectory straight to its CDR bytes, for the planner's publisher (`Publisher.publish`
takes serialised bytes as well as a message).

Why: `padai_msgs/Trajectory` keeps Autoware's nested `TrajectoryPoint[]`, and rclpy builds a
Python object for every point and every sub-message of it (Duration, Pose, Point, Quaternion):
about 0.8 ms to build 55 points and 0.4 ms to serialise them on the development machine, on
the planner's critical path of every tick. Packed here with `struct` it takes a few tens of
microseconds. The bytes are those rclpy writes for `convert.trajectory_msg` of the same
arguments (plain CDR, little endian, as rmw_fastrtps on Jazzy writes them), but for the
padding, which is zero here and whatever was in rclpy's buffer there: a test checks the length
and that rclpy decodes them to the very same message, over random trajectories and frame ids.

The layout (CDR, XCDR1): after the 4-byte encapsulation header, each primitive is aligned to
its size counted from the start of the body, structs are not padded at their end. So a point
is Duration (int32 sec, uint32 nanosec), 4 bytes of padding where the doubles that follow
would otherwise start off an 8-byte boundary, then the 13 doubles of the pose (position x y z,
orientation x y z w) and the six scalars, in the order of TrajectoryPoint.msg.
"""

from __future__ import annotations

import struct

import numpy as np

from padai.decision.trajectory import Trajectory
from padai_ros.convert import _yaw_zw, sec_nanosec

CDR_LE = b'\x00\x01\x00\x00'  # encapsulation: plain CDR, little endian, no options
_POINT = struct.Struct('<iI13d')
_POINT_PADDED = struct.Struct('<iI4x13d')


def trajectory_cdr(traj: Trajectory, t_s: float, frame_id: str = 'map') -> bytes:
    """The serialised `padai_msgs/Trajectory` that `convert.trajectory_msg(traj, t_s,
    frame_id)` would be: stamped `t_s`, points timed from there."""
    name = frame_id.encode() + b'\x00'
    head = struct.pack('<iII', *sec_nanosec(t_s), len(name)) + name
    head += b'\x00' * (-len(head) % 4) + struct.pack('<I', len(traj))
    parts = [CDR_LE, head]
    offset = len(head)  # from the start of the body
    tau = (np.asarray(traj.t_s) - t_s).tolist()
    for tau_k, x, y, yaw, v, a in zip(tau, traj.x_m.tolist(), traj.y_m.tolist(),
                                      traj.yaw_rad.tolist(), traj.v_mps.tolist(),
                                      traj.a_mps2.tolist()):
        z, w = _yaw_zw(yaw)
        point = _POINT_PADDED if (offset + 8) % 8 else _POINT
        parts.append(point.pack(*sec_nanosec(tau_k), x, y, 0.0, 0.0, 0.0, z, w, v, 0.0, a, 0.0,
                                0.0, 0.0))
        offset += point.size
    return b''.join(parts)
