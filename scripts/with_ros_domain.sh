#!/usr/bin/env bash
# Run a command with a ROS_DOMAIN_ID that no other run of this script on this machine holds.
# Usage: scripts/with_ros_domain.sh COMMAND [ARG...]
#
# Each domain id in [FIRST, LAST] has a lock file; the first one whose lock can be taken is
# used, and the lock is held (by an open file descriptor that the command and its children
# inherit) until the last of them exits, so parallel test runs never share a DDS domain. The
# search starts at an offset derived from the PID, so parallel runs rarely contend for a lock.
# Ids stay at or below 101: higher ids make Fast DDS's ports collide with ephemeral ports.
set -euo pipefail

FIRST=${PADAI_ROS_DOMAIN_FIRST:-10}
LAST=${PADAI_ROS_DOMAIN_LAST:-101}
LOCK_DIR=${PADAI_ROS_DOMAIN_LOCK_DIR:-${TMPDIR:-/tmp}/padai-ros-domains}

(($# > 0)) || { echo 'usage: scripts/with_ros_domain.sh COMMAND [ARG...]' >&2; exit 2; }
mkdir -p "$LOCK_DIR"

count=$((LAST - FIRST + 1))
for ((i = 0; i < count; i++)); do
  id=$((FIRST + ($$ + i) % count))
  exec {lock_fd}>"$LOCK_DIR/$id.lock"
  if flock --nonblock "$lock_fd"; then
    export ROS_DOMAIN_ID=$id
    echo "with_ros_domain: ROS_DOMAIN_ID=$id" >&2
    exec "$@"
  fi
  exec {lock_fd}>&-
done
echo "with_ros_domain: all ROS domain ids $FIRST..$LAST are held by other runs" >&2
exit 1
