"""Shared fixtures. Area-specific fixtures live in tests/<area>/conftest.py."""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TLAND = str(Path(sys.executable).with_name("tland"))


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def free_port() -> int:
    return free_tcp_port()


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def tland_exe() -> str:
    return TLAND


# ---- processes a test left running ------------------------------------------------------------
# pytest is made the "child subreaper" of everything the tests start (prctl PR_SET_CHILD_SUBREAPER,
# Linux): a process whose parent died (a daemon that double-forks such as PX4's `px4 -d`, a
# wrapper killed before its child) is re-parented to pytest instead of init. Such a leftover
# costs CPU for the rest of the run, and on 2 cores that makes later timing-sensitive tests fail
# (seen: a PX4 daemon from a timed-out flight). Processes pytest started itself (subprocess.Popen)
# belong to their fixtures, whatever their scope; the re-parented ones belong to nobody, so each
# module's are named on stderr and killed when the module ends, and whatever is left at the end of
# the session too.
_PR_SET_CHILD_SUBREAPER = 36
_SPAWNED: set[int] = set()


def _become_subreaper() -> bool:
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    import subprocess

    popen_init = subprocess.Popen.__init__

    def init(self, *args, **kwargs):
        popen_init(self, *args, **kwargs)
        _SPAWNED.add(self.pid)

    subprocess.Popen.__init__ = init
    return True


def _children() -> dict[int, str]:
    """Live direct children of this process: pid -> command line."""
    me, out = os.getpid(), {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            if int(fields[1]) != me or fields[0] == "Z":
                continue
            out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except (OSError, ValueError):
            continue
    return out


def _reap_orphans() -> None:
    """Collect the exit status of re-parented processes (never of pytest's own, which their
    Popen objects wait for)."""
    for pid in [p for p in list(_zombies()) if p not in _SPAWNED]:
        try:
            os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            pass


def _zombies() -> list[int]:
    me, out = os.getpid(), []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                fields = stat[stat.rindex(")") + 2:].split()
                if int(fields[1]) == me and fields[0] == "Z":
                    out.append(int(d.name))
            except (OSError, ValueError):
                continue
    return out


def kill_leftovers(who: str, *, spawned_too: bool = False) -> list[str]:
    """Kill the re-parented children (and with ``spawned_too`` every child); returns what was killed."""
    killed = []
    for pid, cmd in _children().items():
        if pid in _SPAWNED and not spawned_too:
            continue
        sys.stderr.write(f"\n{who}: left running, killed: pid {pid}: {cmd[:200]}\n")
        killed.append(cmd)
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    if killed:
        time.sleep(0.2)
    _reap_orphans()
    return killed


SUBREAPER = sys.platform.startswith("linux") and _become_subreaper()


@pytest.fixture(scope="module", autouse=True)
def no_leftover_processes(request):
    """Kill (and name on stderr) the orphans a test module left running, once the module is done."""
    yield
    if SUBREAPER:
        kill_leftovers(request.node.nodeid)


def pytest_sessionfinish(session, exitstatus):
    if SUBREAPER:
        kill_leftovers("end of the test session", spawned_too=True)


# ---- logging a test's in-process main() set up ------------------------------------------------
# A CLI main() run in-process adds a stderr handler to the root logger (protocol.clikit.setup_logging).
# Left there, a thread that outlives its test (a registry's last pad-info record) writes into the
# middle of pytest's progress line on the run's own stderr. Each test's handler goes with the test.

@pytest.fixture(autouse=True)
def _no_cli_log_handler_after_the_test():
    import logging

    from protocol.clikit import remove_logging

    root = logging.getLogger()
    level = root.level
    yield
    remove_logging()
    root.setLevel(level)
