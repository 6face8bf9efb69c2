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

`trajectory_from_cdr` reads such bytes back, for the sim's plan subscription (taking the
message through rclpy costs about 1 ms a tick there): the stamp, the frame id and, checked as
`convert.trajectory_from_msg` checks a message, the trajectory; bytes in any other encoding
or layout are left to rclpy (None).

The layout (CDR, XCDR1): after the 4-byte encapsulation header, each primitive is aligned to
its size counted from the start of the body, structs are not padded at their end. So a point
is Duration (int32 sec, uint32 nanosec), 4 bytes of padding where the doubles that follow
would otherwise start off an 8-byte boundary, then the 13 doubles of the pose (position x y z,
orientation x y z w) and the six scalars, in the order of TrajectoryPoint.msg.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import numpy as np

from padai.decision.trajectory import Trajectory
from padai_ros.convert import _yaw_zw, point_arrays, sec_nanosec

CDR_LE = b'\x00\x01\x00\x00'  # encapsulation: plain CDR, little endian, no options
_POINT = struct.Struct('<iI13d')
_POINT_PADDED = struct.Struct('<iI4x13d')
_HEAD = struct.Struct('<iII')  # header.stamp sec, nanosec, frame_id length (with its NUL)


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


def trajectory_from_cdr(data: bytes) -> tuple[int, str, Callable[[], Trajectory]] | None:
    """(header stamp [ns], frame id, the trajectory) of a serialised `padai_msgs/Trajectory`
    in plain little-endian CDR, the trajectory decoded and checked only when called (as the sim
    checks the frame first); None for any other encoding or for bytes that do not fit the
    layout, which rclpy's deserialisation then handles (and rejects, if they are bad)."""
    if data[:2] != CDR_LE[:2] or len(data) < 4 + _HEAD.size:
        return None
    body = memoryview(data)[4:]
    sec, nanosec, n_name = _HEAD.unpack_from(body, 0)
    end = _HEAD.size + n_name
    if n_name < 1 or end + (-end % 4) + 4 > len(body) or body[end - 1] != 0:
        return None
    try:
        frame_id = bytes(body[_HEAD.size:end - 1]).decode()
    except UnicodeDecodeError:
        return None
    offset = end + (-end % 4)
    (count,) = struct.unpack_from('<I', body, offset)
    offset += 4
    points = []
    for _ in range(count):
        point = _POINT_PADDED if (offset + 8) % 8 else _POINT
        if offset + point.size > len(body):
            return None
        points.append(point.unpack_from(body, offset))
        offset += point.size
    if len(body) - offset > 3:  # at most the encapsulation's closing padding may follow
        return None
    stamp_ns = sec * 1_000_000_000 + nanosec

    def trajectory() -> Trajectory:
        rows = [(p[0] * 1_000_000_000 + p[1], p[2], p[3], p[7], p[8], p[9], p[11])
                for p in points]
        return Trajectory(*point_arrays(rows, 'points', stamp_ns / 1e9))
    return stamp_ns, frame_id, trajectory
