"""padfw-sim from Python: build it when needed, run it, find its serial port.

padfw-sim is the pad firmware's portable core running on the host port's Peltier plant model
(pad_firmware/ports/host/). It serves Modbus RTU (unit 1, 115200 8N1 timing) on a
pseudo-terminal and prints that pty's path as the first line of its stdout.

Public API::

    build_padfw(*, force=False) -> Path
        Configure (first time) and build pad_firmware with CMake into BUILD_DIR (build/fw, the
        Makefile's FW_BUILD; override with $TLAND_PADFW_BUILD_DIR) when the padfw-sim binary is
        missing or older than any firmware source. Returns the padfw-sim path. Build output
        goes to stderr. Concurrent callers serialise on a lock file. Raises PadfwBuildError.

    PadfwSim(*, time_scale=1.0, ambient_c=20.0, seed=1, port=None, emulate_line=False,
             extra_args=(), binary=None, start_timeout_s=15.0, new_session=False)
        One padfw-sim process (new_session: in its own session and process group, so a terminal's
        SIGINT reaches only its supervisor). Use as a context manager or call .start() / .stop().
          .start() -> PadfwSim     spawn, wait for the first stdout line (the device path)
          .port -> str             the pty path (or `port` when attaching to a device)
          .pid -> int | None, .running -> bool, .returncode -> int | None
          .stop(timeout_s=5.0) -> int   SIGTERM, wait (padfw-sim exits 0), SIGKILL on timeout
          .kill() -> None          SIGKILL at once: a firmware crash / power loss, outputs stop
          .restart() -> str        stop, then start a NEW process: a fresh firmware (all
                                   registers at their defaults, faults cleared, plant back at
                                   ambient) on a NEW pty path, which it returns and stores in
                                   .port. Clients must reopen the new path; the old one is gone.
          .log_tail() -> str       the last 2000 characters padfw-sim wrote on stderr (into an
                                   unlinked temporary file: nothing is left behind, even when
                                   the supervisor is killed), kept after the run
        time_scale: simulated seconds per real second (0.1..1000); Modbus timing and the
        heartbeat watchdog (default 3 s) stay in real time. emulate_line: delay each reply by
        its and its request's time on a real 115200 baud line (a pty has no baud rate).

    main(argv) -> int              `tland firmware-sim [--time-scale N] [--ambient-c T] [--port DEV] [--qemu]`
                                   (--qemu: the same firmware on an emulated Cortex-M, sim.padqemu)

Errors: PadfwBuildError (CMake or compiler failed, or no cmake), PadfwSimError (the process did
not start or printed no device path in time).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import selectors
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "BUILD_DIR",
    "FIRMWARE_DIR",
    "PadfwBuildError",
    "PadfwSim",
    "PadfwSimError",
    "build_padfw",
    "main",
]

REPO = Path(__file__).resolve().parent.parent
FIRMWARE_DIR = REPO / "pad_firmware"
BUILD_DIR = Path(os.environ.get("TLAND_PADFW_BUILD_DIR", REPO / "build" / "fw"))
SIM_NAME = "padfw-sim"
BENCH_NAME = "padfw-bench"
# Same configuration as `make firmware`, so Python and make share one build tree.
CMAKE_CONFIGURE_ARGS = ("-DCMAKE_BUILD_TYPE=Debug", "-DPADFW_SANITIZE=ON")
CLANG = shutil.which("clang")  # like the Makefile: clang when present (it adds the fuzz target)
SOURCE_GLOBS = ("CMakeLists.txt", "src/*.c", "include/*.h", "ports/host/*.c", "ports/host/*.h", "ports/qemu_mps2/*")
DEFAULT_START_TIMEOUT_S = 15.0


class PadfwBuildError(RuntimeError):
    """Building pad_firmware failed."""


class PadfwSimError(RuntimeError):
    """padfw-sim did not start, or died before printing its device path."""


def _newest_source_mtime() -> float:
    newest = 0.0
    for pattern in SOURCE_GLOBS:
        for path in FIRMWARE_DIR.glob(pattern):
            newest = max(newest, path.stat().st_mtime)
    return newest


def _is_stale(binary: Path) -> bool:
    return not binary.exists() or binary.stat().st_mtime < _newest_source_mtime()


def _run_build_step(cmd: list[str]) -> None:
    try:
        proc = subprocess.run(cmd, stdout=sys.stderr, stderr=sys.stderr, check=False)
    except OSError as exc:
        raise PadfwBuildError(f"cannot run {cmd[0]}: {exc}") from exc
    if proc.returncode != 0:
        raise PadfwBuildError(f"{' '.join(cmd)} failed with exit code {proc.returncode}")


def build_padfw(*, force: bool = False, targets: Sequence[str] = (SIM_NAME, BENCH_NAME)) -> Path:
    """Build padfw-sim (and padfw-bench) if missing or stale; return the padfw-sim path."""
    compiler = [f"-DCMAKE_C_COMPILER={CLANG}"] if CLANG else []
    build_cmake_targets(BUILD_DIR, [*CMAKE_CONFIGURE_ARGS, *compiler], targets,
                        [BUILD_DIR / SIM_NAME, BUILD_DIR / BENCH_NAME], force=force)
    return BUILD_DIR / SIM_NAME


def build_cmake_targets(build_dir: Path, configure_args: Sequence[str], targets: Sequence[str],
                        outputs: Sequence[Path], *, force: bool = False) -> None:
    """Configure build_dir (first time) and build targets when any output is missing or older
    than a firmware source. Serialised on a lock file in build_dir. Raises PadfwBuildError."""
    if not force and not any(_is_stale(out) for out in outputs):
        return
    cmake = shutil.which("cmake")
    if cmake is None:
        raise PadfwBuildError("cmake is not installed (Debian: apt-get install cmake)")
    build_dir.mkdir(parents=True, exist_ok=True)
    with open(build_dir / ".tland-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be building right now
        if not force and not any(_is_stale(out) for out in outputs):
            return
        if not (build_dir / "CMakeCache.txt").exists():
            _run_build_step([cmake, "-S", str(FIRMWARE_DIR), "-B", str(build_dir), *configure_args])
        _run_build_step([cmake, "--build", str(build_dir), "-j2", "--target", *targets])
    for out in outputs:
        if not out.exists():
            raise PadfwBuildError(f"build finished but {out} is missing")


class PadfwSim:
    """One padfw-sim process (see the module docstring)."""

    def __init__(
        self,
        *,
        time_scale: float = 1.0,
        ambient_c: float = 20.0,
        seed: int = 1,
        port: str | None = None,
        emulate_line: bool = False,
        extra_args: Sequence[str] = (),
        binary: Path | str | None = None,
        start_timeout_s: float = DEFAULT_START_TIMEOUT_S,
        new_session: bool = False,
    ) -> None:
        if not 0.1 <= time_scale <= 1000.0:
            raise ValueError(f"time_scale must be in 0.1..1000, got {time_scale}")
        if not -40.0 <= ambient_c <= 60.0:
            raise ValueError(f"ambient_c must be in -40..60 degC, got {ambient_c}")
        self.time_scale = time_scale
        self.ambient_c = ambient_c
        self.seed = seed
        self.attach_port = port
        self.emulate_line = emulate_line
        self.extra_args = tuple(extra_args)
        self._binary = Path(binary) if binary is not None else None
        self.start_timeout_s = start_timeout_s
        # Its own session and process group: a Ctrl-C at the supervisor's terminal reaches the
        # supervisor only, which switches the heaters off through this firmware before stopping it.
        self.new_session = new_session
        self._proc: subprocess.Popen[bytes] | None = None
        self._port: str | None = None
        self._log = None
        self._log_text = ""

    # ---- lifecycle ------------------------------------------------------------------------
    def command(self) -> list[str]:
        binary = self._binary or build_padfw()
        cmd = [str(binary), "--time-scale", repr(float(self.time_scale)), "--ambient-c", repr(float(self.ambient_c))]
        # Dies with us even if we are SIGKILLed, so no padfw-sim outlives its supervisor.
        cmd += ["--seed", str(int(self.seed)), "--exit-with-parent"]
        if self.attach_port:
            cmd += ["--port", self.attach_port]
        if self.emulate_line:
            cmd.append("--emulate-line")
        return cmd + list(self.extra_args)

    def start(self) -> PadfwSim:
        if self.running:
            raise PadfwSimError("already running")
        cmd = self.command()
        fd, name = tempfile.mkstemp(prefix="padfw-sim-", suffix=".log")
        os.unlink(name)  # the child writes, we read, through the descriptor alone
        self._log = os.fdopen(fd, "w+b")
        try:
            self._proc = self._spawn(cmd)
            self._port = self._await_port()
        except BaseException:
            self.kill()  # a start that failed leaves no process and no file behind
            raise
        return self

    def _spawn(self, cmd: list[str]) -> subprocess.Popen[bytes]:
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL,
                                start_new_session=self.new_session)

    def _await_port(self) -> str:
        """The device path: the first line of padfw-sim's stdout. (Subclasses: other ways.)"""
        assert self._proc is not None and self._proc.stdout is not None
        line = b""
        deadline = time.monotonic() + self.start_timeout_s
        with selectors.DefaultSelector() as sel:
            sel.register(self._proc.stdout, selectors.EVENT_READ)
            while not line.endswith(b"\n"):
                left = deadline - time.monotonic()
                if left <= 0 or not sel.select(left):
                    self.kill()
                    raise PadfwSimError(f"padfw-sim printed no device path within {self.start_timeout_s} s")
                chunk = os.read(self._proc.stdout.fileno(), 256)
                if not chunk:
                    code = self._proc.wait()
                    raise PadfwSimError(f"padfw-sim exited with {code} before printing its device path: {self.log_tail()}")
                line += chunk
        return line.split(b"\n", 1)[0].decode().strip()

    @property
    def port(self) -> str:
        if self._port is None:
            raise PadfwSimError("not started")
        return self._port

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc else None

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return self._proc.poll() if self._proc else None

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM and wait; SIGKILL if it does not exit in time. Returns the exit code."""
        if self._proc is None:
            return 0
        if self._proc.poll() is None:
            self._proc.send_signal(signal.SIGTERM)
            try:
                self._proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        return self._finish()

    def kill(self) -> None:
        """SIGKILL at once (simulates a crash or power loss)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self._finish()

    def restart(self) -> str:
        """A fresh firmware process on a NEW pty path (returned, and stored in .port)."""
        self.stop()
        self.start()
        return self.port

    def _finish(self) -> int:
        code = self._proc.wait() if self._proc else 0
        if self._proc is not None and self._proc.stdout is not None:
            self._proc.stdout.close()
        self._log_text = self.log_tail()
        if self._log is not None:
            self._log.close()
            self._log = None
        return code

    def log_tail(self) -> str:
        """The last 2000 characters padfw-sim wrote on stderr (kept in memory once it stopped)."""
        if self._log is None:
            return self._log_text
        with contextlib.suppress(OSError):
            size = os.fstat(self._log.fileno()).st_size
            start = max(0, size - 2000)
            return os.pread(self._log.fileno(), size - start, start).decode(errors="replace")
        return self._log_text

    def __enter__(self) -> PadfwSim:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return f"PadfwSim(port={self._port!r}, time_scale={self.time_scale}, {state})"
