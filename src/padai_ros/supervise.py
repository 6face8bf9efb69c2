"""Node processes for the orchestrator: a private ROS domain, start, watch, restart, stop.

ROS-free (the orchestrator's ROS side is in `padai_ros.stack`), so it is tested with any
program standing in for a node.

- Each node runs in a session (and process group) of its own, so a Ctrl-C at the terminal
  reaches only the orchestrator, which then stops every group the same way: SIGINT (what a
  ROS node shuts down cleanly on), SIGTERM after a grace period, SIGKILL after a second one.
  Killing groups, not pids, also ends whatever a node started itself.
- A node's stdout and stderr go to files in the run directory; a crash report quotes the
  tail of its stderr.
- Nodes die with their orchestrator: on Linux each is started with a parent-death signal
  (SIGTERM, `prctl(PR_SET_PDEATHSIG)`), so even a SIGKILL of `padai stack up` leaves no sim
  driving and no recorder writing on its own.
- Domain ids are locked exactly as `scripts/with_ros_domain.sh` does (same range, lock files
  and environment variables), so orchestrated runs, test runs and the script never share a
  DDS domain. The lock descriptor is handed to every node, so the id stays taken while any of
  them lives, even if the orchestrator itself is killed.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

# Those of scripts/with_ros_domain.sh: ids above 101 collide with ephemeral ports in Fast DDS.
DOMAIN_FIRST, DOMAIN_LAST = 10, 101


class DomainLock:
    """A ROS_DOMAIN_ID that no other user of the lock directory holds; `close()` frees it."""

    def __init__(self, domain_id: int, fd: int | None):
        self.domain_id, self.fd = domain_id, fd

    @classmethod
    def acquire(cls, env: dict[str, str] | None = None) -> 'DomainLock':
        """Lock the first free id, searching from an offset derived from the pid (as the script).

        Raises RuntimeError when every id of the range is held.
        """
        env = os.environ if env is None else env
        first = int(env.get('PADAI_ROS_DOMAIN_FIRST', DOMAIN_FIRST))
        last = int(env.get('PADAI_ROS_DOMAIN_LAST', DOMAIN_LAST))
        lock_dir = Path(env.get('PADAI_ROS_DOMAIN_LOCK_DIR',
                                Path(env.get('TMPDIR', '/tmp')) / 'padai-ros-domains'))
        lock_dir.mkdir(parents=True, exist_ok=True)
        count = last - first + 1
        for i in range(count):
            domain_id = first + (os.getpid() + i) % count
            fd = os.open(lock_dir / f'{domain_id}.lock', os.O_WRONLY | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            return cls(domain_id, fd)
        raise RuntimeError(f'all ROS domain ids {first}..{last} are held by other runs '
                           f'(lock files in {lock_dir})')

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


@dataclass(frozen=True)
class ProcessSpec:
    """How to run one node."""

    name: str
    argv: tuple[str, ...]
    restart: bool = False  # start it again when it exits while the stack runs
    max_restarts: int = 3


@dataclass
class Child:
    """A running (or finished) node process."""

    spec: ProcessSpec
    proc: subprocess.Popen
    stderr_path: Path
    restarts: int = 0


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived; `signum` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class NodeCrashed(RuntimeError):
    """A node exited while the stack was running (and was not, or no longer, restarted)."""

    def __init__(self, name: str, returncode: int, stderr_tail: list[str], stderr_path: Path):
        self.name, self.returncode = name, returncode
        self.stderr_tail, self.stderr_path = stderr_tail, stderr_path
        super().__init__(self.report())

    def report(self) -> str:
        """Node name, exit code (or signal), and the tail of its stderr, on several lines."""
        how = (f'was killed by {signal.Signals(-self.returncode).name}' if self.returncode < 0
               else f'exited with code {self.returncode}')
        lines = [f"node '{self.name}' {how}; last lines of its stderr ({self.stderr_path}):"]
        lines += [f'  | {line}' for line in self.stderr_tail] or ['  (empty)']
        return '\n'.join(lines)


def tail(path: Path, lines: int = 20) -> list[str]:
    """The last lines of a text file (none if it cannot be read)."""
    try:
        with open(path, errors='replace') as f:
            return [line.rstrip('\n') for line in deque(f, maxlen=lines)]
    except OSError:
        return []


_PR_SET_PDEATHSIG = 1  # prctl option (linux/prctl.h)


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the process that started it dies."""
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)


class Supervisor:
    """Starts node processes, restarts or reports the ones that exit, stops them all.

    `say` gets one line per restart.
    """

    def __init__(self, log_dir: Path, env: dict[str, str], pass_fds: tuple[int, ...] = (),
                 say: Callable[[str], None] = print):
        self.log_dir, self.env, self.pass_fds, self.say = Path(log_dir), env, pass_fds, say
        self.children: list[Child] = []
        self._groups: list[int] = []  # every group started, restarted nodes' old ones included

    def _spawn(self, spec: ProcessSpec, restarts: int) -> Child:
        suffix = f'.{restarts}' if restarts else ''
        out = self.log_dir / f'{spec.name}{suffix}.stdout'
        err = self.log_dir / f'{spec.name}{suffix}.stderr'
        with open(out, 'wb') as fout, open(err, 'wb') as ferr:
            proc = subprocess.Popen(spec.argv, stdin=subprocess.DEVNULL, stdout=fout, stderr=ferr,
                                    env=self.env, start_new_session=True,
                                    pass_fds=self.pass_fds,
                                    preexec_fn=(_die_with_parent if sys.platform == 'linux'
                                                else None))
        self._groups.append(proc.pid)
        return Child(spec, proc, err, restarts)

    def start(self, spec: ProcessSpec) -> Child:
        """Start one node (raises OSError when its program cannot be run)."""
        child = self._spawn(spec, 0)
        self.children.append(child)
        return child

    def check(self) -> None:
        """Restart the nodes that exited and may be; NodeCrashed for the first that may not."""
        for i, child in enumerate(self.children):
            code = child.proc.poll()
            if code is None:
                continue
            if child.spec.restart and child.restarts < child.spec.max_restarts:
                self.say(f"node '{child.spec.name}' exited with code {code}; "
                         f'restart {child.restarts + 1} of {child.spec.max_restarts}')
                self.children[i] = self._spawn(child.spec, child.restarts + 1)
                continue
            raise NodeCrashed(child.spec.name, code, tail(child.stderr_path), child.stderr_path)

    def shutdown(self, grace_s: float = 2.0, term_s: float = 1.5, kill_s: float = 0.5) -> float:
        """Stop every node's process group: SIGINT, then SIGTERM, then SIGKILL; the time taken [s].

        Returns once no process of any group is left (or `kill_s` after SIGKILL).
        """
        t0 = time.monotonic()
        deadline = t0
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, term_s),
                            (signal.SIGKILL, kill_s)):
            alive = self._alive_groups()
            if not alive:
                break
            for pgid in alive:
                _signal_group(pgid, sig)
            deadline += wait_s
            while time.monotonic() < deadline and self._alive_groups():
                time.sleep(0.02)
        return time.monotonic() - t0

    def _alive_groups(self) -> list[int]:
        for child in self.children:
            child.proc.poll()  # reap the leader, so that a zombie does not count as alive
        return [pgid for pgid in self._groups if _group_exists(pgid)]


class SignalFlag:
    """SIGINT and SIGTERM set a flag (checked between short waits) instead of unwinding."""

    def __init__(self):
        self.signum: int | None = None
        self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum, frame):
        self.signum = signum

    def check(self) -> None:
        """Raise Interrupted once a signal has arrived."""
        if self.signum is not None:
            raise Interrupted(self.signum)

    def restore(self) -> None:
        """Put back the handlers that were there before."""
        for s, handler in self._old.items():
            signal.signal(s, handler)


def _signal_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _group_exists(pgid: int) -> bool:
    """Whether a process of the group still runs; zombies do not count.

    A node's own children outlive it as zombies until whoever inherits them (init) reaps
    them, which may take a while and must not hold up the shutdown.
    """
    try:
        os.killpg(pgid, 0)
    except (ProcessLookupError, PermissionError):  # gone, or the id is another user's now
        return False
    proc = Path('/proc')
    if not proc.is_dir():
        return True
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            # pid (comm) state ppid pgrp ...; comm may hold spaces and parentheses.
            fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] != 'Z':
            return True
    return False
