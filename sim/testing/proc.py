"""A child process whose stdout JSON lines are collected as events (for fixtures and harnesses).

    p = Proc("onboard", [tland, "onboard", ...], log_dir)
    p.wait_event(lambda e: e["event"] == "phase" and e["to"] == "approach", timeout_s=60)
    p.wait_exit(30); p.result()

Every event gets ``_wall`` (time.monotonic() when it was read), so a harness can place it on
another process's clock. Failures say what was awaited and show the last events and stderr.
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from pathlib import Path


class Proc:
    def __init__(self, name: str, cmd: list[str], log_dir: Path, *, env: dict[str, str] | None = None) -> None:
        self.name = name
        self.err_path = Path(log_dir) / f"{name}.err"
        self.out_path = Path(log_dir) / f"{name}.out"
        self._out_f = open(self.out_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=open(self.err_path, "w"), text=True,
                                     stdin=subprocess.DEVNULL, env=env)
        self.events: list[dict] = []
        self.lines: list[str] = []
        self._cv = threading.Condition()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._out_f.write(line)
            self._out_f.flush()
            with self._cv:
                self.lines.append(line)
                if line.startswith("{"):
                    try:
                        ev = json.loads(line)
                    except ValueError:
                        ev = None
                    if isinstance(ev, dict):
                        ev["_wall"] = time.monotonic()
                        self.events.append(ev)
                self._cv.notify_all()

    def find(self, pred) -> dict | None:
        with self._cv:
            for ev in self.events:
                if pred(ev):
                    return ev
        return None

    def mark(self) -> int:
        """How many events have been seen: pass it as ``since`` to wait for a later one."""
        with self._cv:
            return len(self.events)

    def wait_event(self, pred, timeout_s: float, *, since: int = 0) -> dict:
        """The first event from the ``since``-th on that satisfies ``pred``, waiting up to
        ``timeout_s``; raises AssertionError with the last events when none came."""
        t_end = time.monotonic() + timeout_s
        with self._cv:
            seen = since
            while True:
                for ev in self.events[seen:]:
                    if pred(ev):
                        return ev
                seen = len(self.events)
                left = t_end - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and seen == len(self.events)):
                    raise AssertionError(f"{self.name}: event not seen within {timeout_s:g} s; last events:\n"
                                         + "\n".join(json.dumps(e)[:300] for e in self.events[-15:])
                                         + f"\nstderr tail:\n{self.stderr_tail()}")
                self._cv.wait(min(left, 0.2))

    def wait_line(self, prefix: str, timeout_s: float) -> str:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            for line in list(self.lines):
                if line.startswith(prefix):
                    return line
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.name}: no line {prefix!r}; stderr:\n{self.stderr_tail()}")

    def wait_exit(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} did not exit within {timeout_s:g} s; events:\n"
                                 + "\n".join(json.dumps(e)[:300] for e in self.events[-15:])) from None

    def result(self) -> dict:
        res = [e for e in self.events if e.get("event") == "result"]
        assert res, f"{self.name} printed no result; stderr:\n{self.stderr_tail()}"
        return res[-1]

    def stderr_tail(self, n: int = 25) -> str:
        try:
            return "\n".join(self.err_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def stop(self, timeout_s: float = 10.0) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._t.join(2)
