# Source this file (bash) to work in the Pad-AI workspace: `source scripts/env.sh`.
# It puts the venv first on PATH, adds the venv prefix to AMENT_PREFIX_PATH (the ROS wheels
# install their ament index, rmw and message share files there) and sources the colcon
# workspace's install/local_setup.bash, which sets PYTHONPATH (generated padai_msgs Python code,
# the ament_python packages), LD_LIBRARY_PATH (the padai_msgs typesupport libraries, which rclpy
# loads by name), AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH. install/setup.bash is not used: it
# chains to the build machine's prefix named in the wheels, which has no setup files.
# Discovery stays on this host unless ROS_AUTOMATIC_DISCOVERY_RANGE is already set.
# make setup must have run first.

_padai_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [[ ! -x "$_padai_root/.venv/bin/python" || ! -f "$_padai_root/install/local_setup.bash" ]]
then
  echo "scripts/env.sh: the workspace in $_padai_root is not set up; run make setup there." >&2
  unset _padai_root
  return 1
fi

export VIRTUAL_ENV="$_padai_root/.venv"
case ":$PATH:" in
  *":$VIRTUAL_ENV/bin:"*) ;;
  *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;;
esac
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV" ;;
esac
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

# colcon's script reads unset variables; let it, whatever the caller's `set -u`.
case $- in *u*) _padai_nounset=1; set +u ;; *) _padai_nounset= ;; esac
# shellcheck source=/dev/null
source "$_padai_root/install/local_setup.bash"
# colcon leaves an empty entry, which the loader takes for the current directory.
export LD_LIBRARY_PATH="${LD_LIBRARY_PATH%:}"
if [[ -n "$_padai_nounset" ]]; then set -u; fi
unset _padai_root _padai_nounset
