#!/usr/bin/env bash
# Set up the Pad-AI workspace from nothing, or bring it up to date: the virtual environment
# (.venv) from requirements.lock, the fix for the ROS wheels' CMake export files, the core
# library in editable mode and the colcon packages. Each step remembers (in a stamp file) the
# hash of its inputs and is skipped while they are unchanged, so a run with nothing changed
# takes seconds. `make setup` runs this; so does every other make target first.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
VPY="$VENV/bin/python"
LOCK="$ROOT/requirements.lock"
# The colcon packages; colcon_defaults.yaml names the same four as colcon's base paths.
PACKAGES=(padai_msgs padai_sim padai_planner padai_bringup)
# Where the ROS wheels were built; their CMake export files still name its include paths.
WHEEL_PY_PREFIX='/opt/python/cp311-cp311'

step() { printf '\n==> %s\n' "$*"; }
note() { printf '    %s\n' "$*"; }
die() { printf '\nsetup: error: %s\n' "$*" >&2; exit 1; }
trap 'die "command failed (exit $?) at scripts/setup.sh line $LINENO: $BASH_COMMAND"' ERR

hash_of() { sha256sum "$@" | sha256sum | cut -d' ' -f1; }
stamp_matches() { [[ -f "$1" && "$(cat "$1")" == "$2" ]]; }

# pip on these machines warns about every index folder that lacks a project; that is noise.
pip_quiet() {
  "$VPY" -m pip --disable-pip-version-check "$@" 2>&1 \
    | { grep -v "^WARNING: Location '.*' is ignored: it is neither a file nor a directory.$" \
        || true; }
  return "${PIPESTATUS[0]}"
}

cd "$ROOT"

# Parallel runs (two make test at once) would build into the same folders; take turns, holding
# a lock on this script's own file so that no lock file is left lying around.
exec {setup_lock}<"${BASH_SOURCE[0]}"
if ! flock --nonblock "$setup_lock"; then
  note 'another setup of this workspace is running; waiting for it'
  flock "$setup_lock"
fi

step 'Checking the tools the build needs'
command -v python3.11 >/dev/null \
  || die 'python3.11 not found on PATH. Pad-AI needs CPython 3.11 (the ROS 2 Jazzy wheels are
       built for it): install it (Debian 12: apt-get install python3.11 python3.11-venv).'
python3.11 -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null \
  || die "python3.11 on PATH ($(command -v python3.11)) is not CPython 3.11."
for tool in cmake make cc c++; do
  command -v "$tool" >/dev/null \
    || die "$tool not found on PATH; colcon needs it to build padai_msgs
       (Debian: apt-get install cmake make gcc g++)."
done
note "python3.11: $(command -v python3.11), $(cmake --version | head -n1), c++: $(command -v c++)"

step "Virtual environment $VENV"
if [[ -e "$VENV" && ! -x "$VPY" ]]; then
  die "$VENV exists but has no bin/python; remove it (rm -rf .venv) and run make setup again."
fi
if [[ ! -x "$VPY" ]]; then
  note 'creating it with python3.11 -m venv'
  python3.11 -m venv "$VENV"
else
  "$VPY" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null \
    || die "$VPY does not run CPython 3.11 (moved or broken interpreter?); remove .venv and
       run make setup again."
  note 'exists'
fi
# colcon must never take anything in the venv for a package.
touch "$VENV/COLCON_IGNORE"

# Install a lock file into the venv unless its stamp holds the hash of its inputs already:
# --no-deps, since a lock lists every transitive dependency itself; pip check proves it does.
install_lock() {  # <lock file> <stamp file> <hash of its inputs> <how long it takes>
  local lock="$1" stamp="$2" hash="$3" name
  name="$(basename "$1")"
  if stamp_matches "$stamp" "$hash"; then
    note 'unchanged since the last install; skipping'
    return
  fi
  rm -f "$stamp"
  note "installing the pinned set ($4)"
  pip_quiet install --quiet --no-deps -r "$lock" \
    || die "pip could not install $name (see above)."
  pip_quiet check \
    || die "$name is incomplete or inconsistent: pip check (above) names what an installed
       package needs; pin it in $name."
  echo "$hash" > "$stamp"
}

step 'Python packages from requirements.lock'
lock_hash="$(hash_of "$LOCK")"
install_lock "$LOCK" "$VENV/.padai-requirements.sha256" "$lock_hash" \
  'about a minute on a fresh venv'

# Optional extras: EXTRAS=rllib (make setup EXTRAS=rllib) adds requirements-rllib.lock, the Ray
# RLlib engine, on top. Without it nothing of Ray is installed and this step costs nothing.
for extra in ${EXTRAS:-}; do
  extra_lock="$ROOT/requirements-$extra.lock"
  [[ -f "$extra_lock" ]] \
    || die "EXTRAS: unknown extra '$extra' (expected one with a requirements-NAME.lock: rllib)"
  step "Optional extra '$extra' from requirements-$extra.lock"
  install_lock "$extra_lock" "$VENV/.padai-extra-$extra.sha256" \
    "$(hash_of "$LOCK" "$extra_lock")" 'about half a minute'
done

step 'Pointing the ROS wheels CMake export files at this interpreter'
# The message wheels' *Export.cmake files name the include dirs of the machine that built them;
# CMake refuses imported targets with missing include dirs, so colcon cannot build padai_msgs
# until they name this venv's Python and numpy headers. Rewriting is idempotent: a fixed file no
# longer matches the grep.
py_include="$("$VPY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$("$VPY" -c 'import numpy; print(numpy.get_include())')"
[[ -f "$py_include/Python.h" ]] \
  || die "Python.h not found in $py_include; install the Python 3.11 headers (python3.11-dev)."
mapfile -t quirky < <(grep -rlI --include='*.cmake' -F "$WHEEL_PY_PREFIX" "$VENV/share" || true)
if ((${#quirky[@]} == 0)); then
  note 'nothing to fix'
else
  note "rewriting ${#quirky[@]} files: Python include -> $py_include, numpy include -> $np_include"
  sed -i \
    -e "s|$WHEEL_PY_PREFIX/lib/python3.11/site-packages/numpy/_core/include|$np_include|g" \
    -e "s|$WHEEL_PY_PREFIX/include/python3.11|$py_include|g" \
    "${quirky[@]}"
  left="$(grep -rlI --include='*.cmake' -F "$WHEEL_PY_PREFIX" "$VENV/share" || true)"
  [[ -z "$left" ]] || die "unknown build-machine paths remain in: $left"
fi

step 'The padai core library (pip install -e .)'
core_hash="$(hash_of pyproject.toml)"
core_stamp="$VENV/.padai-editable.sha256"
if stamp_matches "$core_stamp" "$core_hash" \
    && "$VPY" -c 'import importlib.metadata as m; m.distribution("padai")' 2>/dev/null; then
  note 'pyproject.toml unchanged since the last install; skipping'
else
  rm -f "$core_stamp"
  # No build isolation: setuptools is pinned in the lock, so nothing is fetched unpinned.
  pip_quiet install --quiet --no-deps --no-build-isolation -e . \
    || die 'pip install -e . failed (see above).'
  echo "$core_hash" > "$core_stamp"
fi

step "colcon build of ${PACKAGES[*]}"
# Inputs of the build: every file of the packages, colcon's settings, the Python packages it
# builds against and where the workspace lies (build/ and install/ hold absolute paths).
mapfile -d '' -t pkg_files < <(find "${PACKAGES[@]}" -type f -not -name '*.pyc' -print0 \
  | sort -z)
build_hash="$( { printf '%s\n' "$ROOT" "$lock_hash"; \
  sha256sum colcon.meta colcon_defaults.yaml "${pkg_files[@]}"; } | sha256sum | cut -d' ' -f1)"
build_stamp="$ROOT/install/.padai-build.sha256"
if stamp_matches "$build_stamp" "$build_hash" && [[ -f install/local_setup.bash ]]; then
  note 'no package source changed since the last successful build; skipping'
else
  rm -f "$build_stamp"
  note 'building (about half a minute for padai_msgs on a fresh workspace)'
  note "(colcon's warning that .venv has no local_setup files is expected: it is a pip prefix)"
  # A clean environment: the venv as the only underlay, nothing from a sourced workspace.
  (
    unset PYTHONPATH CMAKE_PREFIX_PATH COLCON_PREFIX_PATH LD_LIBRARY_PATH
    export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV"
    # colcon reads colcon_defaults.yaml (base paths, symlink install) and colcon.meta from here.
    colcon build --cmake-args "-DPython3_EXECUTABLE=$VPY"
  ) || die 'colcon build failed (see above; full logs under log/latest_build).'
  echo "$build_hash" > "$build_stamp"
fi

step 'Done'
note 'Run make test, make demo or make bench; or, in bash: source scripts/env.sh'
