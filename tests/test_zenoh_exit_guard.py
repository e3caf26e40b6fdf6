"""tests/conftest.py closes the Zenoh sessions a test left open, so that pytest exits after a failed
test: without it a session with traffic into a Python callback, held by the failure's traceback,
kept the process alive after its summary."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from tests.conftest import REPO, free_tcp_port

LEAKING_TEST = """
    import threading, time
    import zenoh

    def _cfg(key, endpoint):
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5(key, f'["{endpoint}"]')
        return cfg

    def test_fails_with_its_sessions_open():
        a = zenoh.open(_cfg("listen/endpoints", "tcp/127.0.0.1:PORT"))
        b = zenoh.open(_cfg("connect/endpoints", "tcp/127.0.0.1:PORT"))
        got = []
        sub = b.declare_subscriber("guard/**", lambda s: got.append(1))
        pub = a.declare_publisher("guard/x")

        def publish():
            while True:
                pub.put(b"x")
                time.sleep(0.005)

        threading.Thread(target=publish, daemon=True).start()
        time.sleep(1.0)
        assert not got, "the traffic arrived; this test fails on purpose"
"""


def _run(tmp_path, with_guard: bool, timeout_s: float) -> subprocess.CompletedProcess | None:
    d = tmp_path / ("guarded" if with_guard else "bare")
    d.mkdir()
    (d / "test_leak.py").write_text(textwrap.dedent(LEAKING_TEST).replace("PORT", str(free_tcp_port())))
    if with_guard:  # the repository's own conftest, as every test here gets it
        (d / "conftest.py").write_text("from tests.conftest import *  # noqa: F401,F403\n"
                                       "from tests.conftest import pytest_sessionfinish  # noqa: F401\n")
    try:
        return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", str(d), str(d)],
                              cwd=REPO, capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return None


def test_a_failed_test_with_its_zenoh_sessions_open_does_not_keep_pytest_alive(tmp_path):
    bare = _run(tmp_path, with_guard=False, timeout_s=12.0)  # its one test takes 1-2 s
    assert bare is None, "without the guard this reproduction exits: it no longer shows the hang"
    guarded = _run(tmp_path, with_guard=True, timeout_s=30.0)
    assert guarded is not None, "pytest was still running 30 s after its one test"
    assert guarded.returncode == 1 and "1 failed" in guarded.stdout, guarded.stdout[-2000:] + guarded.stderr[-2000:]
