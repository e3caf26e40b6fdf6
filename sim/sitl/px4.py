"""PX4 v1.15.4 SITL with SIH (the physics inside PX4) as a child process (``../shared/sitl/px4/README.md``).

    with Px4Sitl(workdir, home=(lat, lon, alt_m), params={...}, speed=1.0) as px4:
        px4.offboard_url   # udpin:127.0.0.1:14540+N  PX4's onboard/offboard link: where tland onboard listens
        px4.gcs_url        # udpin:127.0.0.1:14550    PX4's ground-station link: the truth bridge (px4_bridge)
        px4.set_param("COM_OF_LOSS_T", 1.0)           # px4-param against the running daemon

The archive is unpacked once per process into a temporary folder (``tar -xJf`` keeps the px4-*
symlinks), or taken from ``$TLAND_PX4_ROOT`` when a test session unpacked it already. Each start
is a fresh vehicle: a new WORK folder with ``etc`` linked to the unpacked start-up scripts.

What this build does, measured (probes in a private network namespace, px4-listener and MAVLink):

- Home. ``SIH_LOC_LAT0``/``SIH_LOC_LON0`` are INT32 in 1e-7 degrees and ``SIH_LOC_H0`` is the ground
  altitude. The start-up script turns ``PX4_HOME_LAT=48.0803`` into ``param set SIH_LOC_LAT0 48.0803``,
  stored as 48 (4.8e-6 degrees: the equator), and never reads ``PX4_HOME_ALT`` (32.34 m stays). So
  the home is set here as those parameters, and ``PX4_HOME_*`` are left unset.
- Parameters at start. ``rcS`` sources ``px4-rc.params`` through PATH after the airframe and before
  any module starts; a folder holding ours is put first in PATH, so every module starts with them.
- One daemon per instance number on the machine: its lock ``/tmp/px4_lock-N`` and socket
  ``/tmp/px4-sock-N`` are shared by every network namespace. A free N (0..9) is picked; N shifts the
  UDP ports (offboard 14540+N, ground-station link listening on 18570+N, SIH display 19410+N) and rcS
  sets MAV_SYS_ID = N+1, which is set back to 1 here.
- ``PX4_SIM_SPEED_FACTOR`` is read once, when SIH starts (lockstep): boot and flight both run at it.
  rcS then scales COM_DL_LOSS_T, COM_RC_LOSS_T, COM_OF_LOSS_T and COM_OBC_LOSS_T with ``bc``; without
  ``bc`` those ``param set`` lines get no value and fail. Pre-arm checks pass after about 36 s of
  PX4 time at any factor (37 s wall at 1x, 8 s at 5x).
- SIH 1.15 has no wind and no initial-yaw parameters (SIH_WIND_*, SIH_YAW0 came later): the vehicle
  starts facing north in calm air.
- PX4's own estimate in SIH is rough with its default EKF2 tuning: its heading differed from the
  truth by 5-20 degrees and its horizontal velocity by 0.1-0.7 m/s in hover and slow flight
  (vehicle_attitude and vehicle_local_position against their *_groundtruth), so OFFBOARD's
  "velocity 0" drifted at up to 0.4 m/s. The cause is SIH's IMU, far noisier than EKF2 assumes:
  :data:`SIH_IMU_PARAMS` tells the estimator, and filters the control path. The GNSS itself is
  truth plus white noise (0.2 m, velocity 0.06-0.16 m/s).

Run it only inside a private network namespace (:func:`sim.sitl.flight.netns_command`): it binds UDP
ports and talks to fixed ones on localhost.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from sim.sitl.paths import px4_archive

ROOT_ENV = "TLAND_PX4_ROOT"
"""An already unpacked archive (the folder holding ``px4-sitl-sih/``), shared by a test session."""
TREE = "px4-sitl-sih"
AIRFRAME = "10040"  # sihsim_quadx
MAX_INSTANCE = 9    # from 10 on, PX4's offboard ports stop shifting (rcS)
LOCK_PATH = "/tmp/px4_lock-{n}"
START_LOCK_PATH = "/tmp/tland-px4-start.lock"
GCS_REMOTE_PORT = 14550
START_TIMEOUT_S = 20.0

# What every tland flight on PX4 needs beyond PX4's defaults (the integrator's set-up, onboard/README.md):
COMPANION_PARAMS: dict[str, float] = {
    # the truth bridge is a ground station on PX4's GCS link: its going away must not be a failsafe
    "NAV_DLL_ACT": 0,
    # tland's setpoints stopping: hold (onboard/README.md; PX4's default 0 is Position mode, no RC here)
    "COM_OBL_RC_ACT": 5,
    # height from the downward rangefinder over the flat pad site. With the default GNSS reference
    # SIH's estimate was 0.5-0.7 m above the true height after AUTO.TAKEOFF and took some 15 s to
    # converge: a 1 m take-off stopped at 0.3 m true and drifted off the pad (measured)
    "EKF2_HGT_REF": 2,
    "EKF2_RNG_CTRL": 2,
}

# What SIH's simulated IMU is, told to PX4's estimator. SIH 1.15 adds white noise of 0.5 / 1.8 / 1.4 m/s^2
# (x / y / z) to every accelerometer sample and 0.15 / 0.08 / 0.03 rad/s to every gyro sample (measured:
# the standard deviations of sensor_accel / sensor_gyro standing on the ground, in its own log;
# 1.3 m/s^2 and 0.10 rad/s after its 250 Hz integration), while EKF2 assumes 0.35 m/s^2 and 0.015 rad/s
# (EKF2_ACC_NOISE, EKF2_GYR_NOISE defaults). Overconfident in its prediction it underweighted GNSS
# and the compass: in a 5 m hover its heading ran 16-20 deg off the truth (the difference absorbed as a
# magnetometer bias), its roll 2-3 deg and its velocity 0.5-0.7 m/s off. At the parameters' maxima
# (1.0 m/s^2, 0.1 rad/s) the same hover: heading 4-5 deg, roll 2 deg, pitch < 1 deg, velocity
# <= 0.3 m/s (sim.sitl.px4 probe flights, vehicle_attitude / vehicle_local_position against
# their *_groundtruth). The same gyro noise reaches the rate controller: the vehicle's true roll
# jittered 1.6 deg (std) in a hover, which moves it. Filtering the control path harder (gyro 15 Hz,
# its derivative and the accelerometer 10 Hz; PX4's defaults 40 / 30 / 30 Hz) halved that: true
# roll 1.0 deg std, the hover's span 0.47 m instead of 0.99 m across, its velocity estimate's error
# 0.09 m/s std instead of 0.19 (8 / 5 / 5 Hz was worse again: the lag). A real vehicle's values
# come from its own IMU, not from here.
SIH_IMU_PARAMS: dict[str, float] = {
    "EKF2_ACC_NOISE": 1.0,
    "EKF2_GYR_NOISE": 0.1,
    "IMU_GYRO_CUTOFF": 15.0,
    "IMU_DGYRO_CUTOFF": 10.0,
    "IMU_ACCEL_CUTOFF": 10.0,
}

_unpacked: Path | None = None


def gnss_denied_params() -> dict[str, float]:
    """PX4 set up for tland's external navigation (``--vision-position``): the "set to" column of
    onboard/README.md's PX4 GNSS-denied table (:mod:`onboard.autopilot_setup`), one source."""
    from onboard.autopilot_setup import Profile, set_to_values
    from onboard.link.modes import Autopilot

    return set_to_values(Autopilot.PX4, Profile.GNSS_DENIED)


class Px4Error(RuntimeError):
    """PX4 SITL did not start or did not do what was asked."""


def px4_root() -> Path:
    """The folder holding ``px4-sitl-sih/``: ``$TLAND_PX4_ROOT``, else the archive unpacked once per process."""
    global _unpacked
    env = os.environ.get(ROOT_ENV)
    if env and (Path(env) / TREE / "bin" / "px4").is_file():
        return Path(env)
    if _unpacked is None:
        dest = Path(tempfile.mkdtemp(prefix="tland-px4-"))
        atexit.register(shutil.rmtree, dest, True)
        unpack(dest)
        _unpacked = dest
    return _unpacked


def unpack(dest: Path) -> Path:
    """``tar -xJf`` the PX4 archive into ``dest`` (the px4-* symlinks kept); returns ``dest``."""
    tar = px4_archive()
    r = subprocess.run(["tar", "-xJf", str(tar), "-C", str(dest)], capture_output=True, text=True)
    if r.returncode != 0 or not (dest / TREE / "bin" / "px4").is_file():
        raise Px4Error(f"unpacking {tar} into {dest} failed: {r.stderr.strip() or 'no bin/px4 in it'}")
    return dest


def instance_free(n: int) -> bool:
    """No PX4 daemon holds instance ``n`` on this machine (the POSIX lock PX4 takes on /tmp/px4_lock-N)."""
    try:
        fd = os.open(LOCK_PATH.format(n=n), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return False
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.lockf(fd, fcntl.LOCK_UN)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def _param_text(value: float) -> str:
    v = float(value)
    return str(int(v)) if v.is_integer() else repr(v)


def home_params(lat_deg: float, lon_deg: float, alt_m: float) -> dict[str, float]:
    """SIH's start position: latitude and longitude as INT32 1e-7 degrees, ground altitude AMSL."""
    return {"SIH_LOC_LAT0": round(lat_deg * 1e7), "SIH_LOC_LON0": round(lon_deg * 1e7), "SIH_LOC_H0": alt_m}


class Px4Sitl:
    def __init__(self, workdir: Path, *, home: tuple[float, float, float], params: dict[str, float] | None = None,
                 speed: float = 1.0) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.workdir = Path(workdir)
        self.home = home
        self.speed = speed
        self.params = {**COMPANION_PARAMS, **SIH_IMU_PARAMS, **home_params(*home), **(params or {}), "MAV_SYS_ID": 1}
        self.proc: subprocess.Popen | None = None
        self.instance: int | None = None
        self.log_path = self.workdir / "px4.log"
        self._bin: Path | None = None

    # ------------------------------------------------------------------ ports
    @property
    def offboard_port(self) -> int:
        return 14540 + self._n()

    @property
    def offboard_url(self) -> str:
        """PX4's onboard (offboard/companion) link sends here: ``tland onboard --mavlink``."""
        return f"udpin:127.0.0.1:{self.offboard_port}"

    @property
    def gcs_url(self) -> str:
        """PX4's ground-station link sends here (from 18570+N): STATUSTEXT once a GCS heartbeat came."""
        return f"udpin:127.0.0.1:{GCS_REMOTE_PORT}"

    @property
    def sih_url(self) -> str:
        """PX4's SIH display link (HIL_STATE_QUATERNION at 25 Hz unasked, HIL_ACTUATOR_CONTROLS)."""
        return f"udpin:127.0.0.1:{19410 + self._n()}"

    def _n(self) -> int:
        if self.instance is None:
            raise Px4Error("PX4 is not started")
        return self.instance

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> Px4Sitl:
        if self.speed != 1.0 and shutil.which("bc") is None:
            raise Px4Error("PX4_SIM_SPEED_FACTOR needs bc (Debian package bc): PX4's start-up script computes "
                           "the link-loss timeouts with it")
        root = px4_root() / TREE
        self._bin = root / "bin"
        if self.workdir.exists():
            shutil.rmtree(self.workdir)  # a fresh WORK is a fresh vehicle (parameters.bson, dataman)
        hook = self.workdir / "hook"
        hook.mkdir(parents=True)
        (self.workdir / "etc").symlink_to(root / "etc")
        (hook / "px4-rc.params").write_text(
            "# written by sim.sitl.px4: sourced by rcS after the airframe, before the modules start\n"
            + "".join(f"param set {name} {_param_text(v)}\n" for name, v in self.params.items()))
        env = {**os.environ, "PX4_SYS_AUTOSTART": AIRFRAME, "PX4_SIMULATOR": "sihsim", "PX4_SIM_MODEL": "sihsim_quadx",
               "PATH": f"{hook}:{os.environ.get('PATH', '/usr/bin:/bin')}"}
        for k in ("PX4_HOME_LAT", "PX4_HOME_LON", "PX4_HOME_ALT", "PX4_SIM_SPEED_FACTOR"):
            env.pop(k, None)
        if self.speed != 1.0:
            env["PX4_SIM_SPEED_FACTOR"] = f"{self.speed:g}"
        tried = []
        # one start at a time on the machine: two daemons starting on the same free N both pass the
        # check, and the loser's start-up script talks to the winner's /tmp/px4-sock-N (measured:
        # "no autostart file found", exit 255)
        with open(START_LOCK_PATH, "a") as start_lock:
            fcntl.flock(start_lock, fcntl.LOCK_EX)
            for n in range(MAX_INSTANCE + 1):
                if not instance_free(n):
                    continue
                tried.append(n)
                if self._launch(n, env):
                    self._check_params()
                    return self
        raise Px4Error(f"no free PX4 instance on this machine (0..{MAX_INSTANCE}; tried {tried}): other PX4 "
                       f"daemons hold /tmp/px4_lock-N; last log:\n{self.log_tail()}")

    def _launch(self, n: int, env: dict[str, str]) -> bool:
        """Start on instance ``n``; False when another daemon took it first."""
        self.instance = n
        self.proc = subprocess.Popen([str(self._bin / "px4"), "-d", "-i", str(n)], cwd=self.workdir, env=env,
                                     stdout=open(self.log_path, "w"), stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)
        t_end = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < t_end:
            log = self._log()
            if "Startup script returned successfully" in log:
                return True
            if self.proc.poll() is not None:
                if "already running" in log:
                    self.instance = None
                    return False
                raise Px4Error(f"PX4 exited with {self.proc.returncode} while starting; log:\n{self.log_tail()}")
            time.sleep(0.05)
        self.stop()
        raise Px4Error(f"PX4 did not finish its start-up script in {START_TIMEOUT_S:g} s; log:\n{self.log_tail()}")

    def _check_params(self) -> None:
        log = self._log()
        unknown = [name for name in self.params if f"Parameter {name} not found" in log]
        if unknown:
            self.stop()
            raise Px4Error(f"PX4 {TREE} has no parameter {', '.join(unknown)}")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def log_tail(self, n: int = 20) -> str:
        return "\n".join(self._log().splitlines()[-n:])

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()  # PX4 shuts down on SIGTERM and drops its lock
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)

    def __enter__(self) -> Px4Sitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ the daemon's shell
    def command(self, *args: str, timeout_s: float = 10.0) -> str:
        """A px4-* client command against this daemon (``command("commander", "status")``); its output."""
        if not self.alive():
            raise Px4Error("PX4 is not running")
        exe = self._bin / f"px4-{args[0]}"
        r = subprocess.run([str(exe), "--instance", str(self._n()), *args[1:]], cwd=self.workdir, capture_output=True,
                           text=True, timeout=timeout_s)
        if r.returncode != 0:
            raise Px4Error(f"px4-{' '.join(args)} failed ({r.returncode}): {(r.stdout + r.stderr).strip()[-400:]}")
        return r.stdout

    def get_param(self, name: str) -> float:
        out = self.command("param", "show", "-q", name).strip()
        try:
            return float(out.split()[-1])
        except (ValueError, IndexError) as exc:
            raise Px4Error(f"px4-param show {name}: {out!r}") from exc

    def set_param(self, name: str, value: float) -> None:
        self.command("param", "set", name, _param_text(value))
        got = self.get_param(name)
        if abs(got - float(value)) > 1e-6 * max(1.0, abs(float(value))):
            raise Px4Error(f"px4-param set {name} {value:g} left it at {got:g}")
