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
    close_zenoh_sessions("end of the test session")
    if SUBREAPER:
        kill_leftovers("end of the test session", spawned_too=True)


# ---- Zenoh sessions a test left open ----------------------------------------------------------
# A Zenoh session still open when the interpreter exits, with traffic reaching a Python callback,
# keeps the process from exiting: a failed test's traceback holds its session, pytest prints its
# summary and then hangs (seen in a fresh-clone run, 20 minutes after the summary;
# tests/test_zenoh_exit_guard.py is the reproduction). Every session opened in this process is
# tracked: one that nothing but the tracking holds any longer is closed after its test (what its
# garbage collection would have done), and whatever is still open at the end of the session is
# closed before the interpreter exits. A strong reference: zenoh.Session takes no weak reference.
_ZENOH_SESSIONS: list = []


def _track_zenoh_sessions() -> None:
    try:
        import zenoh
    except ImportError:
        return
    zenoh_open = zenoh.open

    def tracked_open(*args, **kwargs):
        session = zenoh_open(*args, **kwargs)
        _ZENOH_SESSIONS.append(session)
        return session

    zenoh.open = tracked_open


def close_zenoh_sessions(who: str, *, unreferenced_only: bool = False) -> int:
    """Close the tracked sessions still open (with ``unreferenced_only``, those nothing else holds);
    forget the closed ones. Returns how many were closed here."""
    closed, keep = 0, []
    for session in _ZENOH_SESSIONS:
        if session.is_closed():
            continue
        # this list, the loop variable and getrefcount's own argument
        if unreferenced_only and sys.getrefcount(session) > 3:
            keep.append(session)
            continue
        try:
            session.close()
            closed += 1
        except Exception as exc:  # noqa: BLE001 - the next one must still be closed
            sys.stderr.write(f"\n{who}: a Zenoh session left open did not close: {exc}\n")
    _ZENOH_SESSIONS[:] = keep
    return closed


_track_zenoh_sessions()


@pytest.fixture(autouse=True)
def _no_forgotten_zenoh_session():
    yield
    close_zenoh_sessions("after the test", unreferenced_only=True)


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
