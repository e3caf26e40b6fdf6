"""ArduCopter SITL as a child process (see ``../shared/sitl/ardupilot/README.md``).

    with ArduCopterSitl(workdir, home=(lat, lon, alt_m, heading_deg), params={...}, instance=0) as ap:
        ap.gcs_url        # tcp:127.0.0.1:5760 (SERIAL0; SITL waits for this connection to start)
        ap.companion_url  # tcp:127.0.0.1:5762 (SERIAL1: where tland onboard connects)

It binds its TCP ports on every interface: run it only inside a private network namespace
(:func:`sim.sitl.flight.run_in_netns`). Parameters are written to a file applied after the
default ``copter.parm`` (``-w`` wipes the stored ones, so each start is a fresh vehicle).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from sim.sitl.paths import arducopter_binary, arducopter_defaults

BASE_PORT = 5760

# What every tland flight on ArduCopter needs (the integrator's set-up, onboard/README.md):
COMPANION_PARAMS: dict[str, float] = {
    # the radar altimeter's role: SITL's downward rangefinder, sent as DISTANCE_SENSOR
    "RNGFND1_TYPE": 100,      # SITL rangefinder
    "RNGFND1_ORIENT": 25,     # down
    "RNGFND1_MIN_CM": 10,
    "RNGFND1_MAX_CM": 4000,
    # precision landing from a companion computer (LANDING_TARGET, MAV_FRAME_BODY_FRD)
    "PLND_ENABLED": 1,
    "PLND_TYPE": 1,           # companion computer
    # no ground station in the loop: its failsafe must not fire
    "FS_GCS_ENABLE": 0,
}



def gnss_denied_params() -> dict[str, float]:
    """ArduCopter set up for tland's external navigation (``--vision-position``): the "set to"
    column of onboard/README.md's GNSS-denied table (:mod:`onboard.autopilot_setup`), one source."""
    from onboard.autopilot_setup import Profile, set_to_values
    from onboard.link.modes import Autopilot

    return set_to_values(Autopilot.ARDUPILOT, Profile.GNSS_DENIED)


def write_params(path: Path, params: dict[str, float]) -> Path:
    path.write_text("".join(f"{name} {value:.10g}\n" for name, value in params.items()))
    return path


class ArduCopterSitl:
    def __init__(self, workdir: Path, *, home: tuple[float, float, float, float], params: dict[str, float] | None = None,
                 instance: int = 0, speedup: float = 1.0) -> None:
        self.workdir = Path(workdir)
        self.home = home
        self.params = {**COMPANION_PARAMS, **(params or {})}
        self.instance = instance
        self.speedup = speedup
        self.proc: subprocess.Popen | None = None
        port = BASE_PORT + 10 * instance
        self.gcs_url = f"tcp:127.0.0.1:{port}"
        self.companion_port = port + 2
        self.companion_url = f"tcp:127.0.0.1:{self.companion_port}"
        self.log_path = self.workdir / "arducopter.log"

    def start(self) -> ArduCopterSitl:
        self.workdir.mkdir(parents=True, exist_ok=True)
        extra = write_params(self.workdir / "tland.parm", self.params)
        lat, lon, alt, hdg = self.home
        cmd = [str(arducopter_binary()), "--model", "quad", "-w", "--defaults", f"{arducopter_defaults()},{extra}",
               "-I", str(self.instance), "--home", f"{lat:.8f},{lon:.8f},{alt:.2f},{hdg:.1f}",
               "--speedup", f"{self.speedup:g}"]
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, stdout=open(self.log_path, "w"), stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log_tail(self, n: int = 20) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)

    def __enter__(self) -> ArduCopterSitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
