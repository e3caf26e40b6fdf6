"""``tland onboard``: the landing system on the companion computer next to the flight controller.

    tland onboard --mavlink URL --camera SPEC --radar DEV|mavlink --pad ID --zenoh-connect EP|--zenoh-config FILE [--mission ...]
    tland onboard check --mavlink URL [--mode own|autopilot] [--timeout S]     (onboard.check)

Everything given on the command line is checked here, before anything is opened or connected:
the MAVLink URL (its form, a listening port free, a serial device present), the camera and
radar specs and their devices, files, ids, endpoints and numbers. Bad input is a readable
message on stderr and exit code 2; the run's events stay JSON lines on stdout.

Exit codes: 0 landed (or ``--mission none`` stopped), 1 error or failsafe, 2 bad input,
3 diverted to another pad, 130 SIGINT, 143 SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import textwrap
from pathlib import Path

from onboard.link.modes import Autopilot
from onboard.mission import DEFAULT_MAVLINK_URL, ExitAction, FlyMode, Mission, OnboardApp, OnboardConfig, PadLostPolicy
from protocol import clikit
from protocol.zenoh_config import ENDPOINT as ZENOH_ENDPOINT

EXIT_BAD_INPUT = 2


_positive_s = _positive_m = _speed = clikit.positive_float
_nonneg_s = _nonneg_m = clikit.nonneg_float

EPILOG = """\
examples:
  PX4 (its companion link sends to UDP 14540 on this computer; PX4 SITL: the same URL):
    tland onboard --mavlink udpin:0.0.0.0:14540 --camera v4l2:/dev/video0 --radar /dev/ttyACM1 \\
        --pad pad-01 --zenoh-connect tcp/192.168.1.10:7447 --key /etc/tland/uav-01.key --trust /etc/tland/trust.toml \\
        --mode own --mission takeoff-land
  ArduCopter SITL (SERIAL1 on TCP 5762; SITL starts once something is connected to 5760):
    tland onboard --mavlink tcp:127.0.0.1:5762 --camera sim:uav-01 --radar mavlink \\
        --pad pad-01 --zenoh-connect tcp/127.0.0.1:7447 --key KEYS/uav-01.key --trust KEYS/trust.toml --mode autopilot --mission land
  the simulated flight controller (tland sim-fc --mavlink udpin:127.0.0.1:14560):
    tland onboard --mavlink udpout:127.0.0.1:14560 --camera sim:uav-01 --radar mavlink \\
        --pad pad-01 --zenoh-connect tcp/127.0.0.1:7447 --key KEYS/uav-01.key --trust KEYS/trust.toml --mission takeoff-land
  a fleet with a Zenoh router over mutual TLS (protocol/zenoh_examples/vehicle-01.json5, its key and certificate beside it):
    tland onboard --mavlink udpin:0.0.0.0:14540 --camera v4l2:/dev/video0 --radar /dev/ttyACM1 --pad pad-01 \\
        --vehicle-id vehicle-01 --zenoh-config vehicle-01.json5 --key vehicle-01.key --trust trust.toml --mission land
  check the autopilot's parameters first (read-only):
    tland onboard check --mavlink tcp:127.0.0.1:5762 --mode autopilot

MAVLink URLs: pymavlink's (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT,
/dev/ttyACM0,57600, ...) and MAVSDK's (udpin://, udpout://, udp://:PORT, tcp://,
serial:///dev/ttyACM0:57600). Nothing arms or moves without --mission takeoff-land or land.
exit codes: 0 landed (or --mission none stopped), 1 error or failsafe, 2 bad input, 3 diverted,
130 SIGINT, 143 SIGTERM. Events and the result are JSON lines on stdout; errors also on stderr.
See onboard/README.md for the autopilot set-up."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tland onboard", formatter_class=clikit.HelpFormatter,
        description=textwrap.fill(
            "Thermal precision takeoff and landing next to a PX4 or ArduPilot flight controller: reads the thermal "
            "camera and the radar altimeter, estimates the pose over the pad, agrees a session with the pad over "
            "Zenoh and flies the vehicle through MAVLink. A status line goes to stderr once a second; events and "
            "the final result are JSON lines on stdout.", 100)
        + "\n\n  tland onboard check --mavlink URL [--mode own|autopilot]\n"
          "      says which autopilot parameters to set (tland onboard check --help)",
        epilog=EPILOG)
    p.add_argument("--mavlink", default=DEFAULT_MAVLINK_URL, metavar="URL",
                   help="the flight controller's companion link (pymavlink or MAVSDK URL); the default listens "
                        "where PX4's offboard link sends")
    p.add_argument("--camera", default="sim:uav-01", metavar="SPEC",
                   help="v4l2:/dev/videoN or /dev/videoN (Boson Y16), replay:DIR (a recording or 16-bit PNGs), "
                        "zenoh:KEY, or sim:VEHICLE_ID (frames from tland sim-fc or a SITL bridge)")
    p.add_argument("--camera-model", metavar="FILE",
                   help="CameraModel JSON (default: the Boson 640 preset, looking down)")
    p.add_argument("--radar", default="mavlink", metavar="DEVICE|mavlink",
                   help="the TI mmWave radar's data port (/dev/ttyACM1 or a pty), or 'mavlink' for the "
                        "autopilot's downward rangefinder (DISTANCE_SENSOR)")
    p.add_argument("--radar-cli", metavar="PORT",
                   help="the radar's CLI port (115200 baud) that --radar-cfg is typed into at start (default: none, "
                        "the radar is already configured)")
    p.add_argument("--radar-cfg", metavar="FILE",
                   help="the TI mmWave demo .cfg the radar runs: its profileCfg gives the altimeter's range scale "
                        "(bin spacing); typed into --radar-cli when given (clutterRemoval off for an altimeter) "
                        "(default: none, the 0.044 m/bin fallback)")
    p.add_argument("--pad", default="pad-01", metavar="ID", help="the pad id to take off from or land on")
    p.add_argument("--vehicle-id", default="uav-01", metavar="ID", help="this vehicle's id (Zenoh keys, sessions)")
    p.add_argument("--mode", choices=[m.value for m in FlyMode], default="own",
                   help="own: tland's guidance via OFFBOARD/GUIDED velocity setpoints; autopilot: the autopilot's "
                        "precision landing on tland's LANDING_TARGET")
    p.add_argument("--mission", choices=[m.value for m in Mission], default="none",
                   help="none (default): estimate and publish only, nothing is armed or commanded; takeoff-land: "
                        "arm on the pad, climb to --takeoff-height, hover, land; land: take over a vehicle that "
                        "arrives airborne and land it")
    p.add_argument("--max-height", type=_positive_m, metavar="M",
                   help="ceiling in metres: no climb is commanded above it, nor without a fresh radar height "
                        "(default: --takeoff-height + 5 m)")
    p.add_argument("--on-exit", choices=[m.value for m in ExitAction], default="hold",
                   help="what tland commands when it stops before landing (Ctrl-C, SIGTERM, an error, a failsafe) "
                        "while the vehicle is armed: hold (position hold), land, or none (the autopilot's own "
                        "companion-loss failsafe acts); on the ground it disarms")
    p.add_argument("--autopilot", choices=[a.value for a in Autopilot],
                   help="the expected autopilot, used until its HEARTBEAT says which it is (a different one is "
                        "reported) (default: from HEARTBEAT)")
    p.add_argument("--takeoff-height", type=_positive_m, default=15.0, metavar="M", help="mission height, metres")
    p.add_argument("--search-height", type=_nonneg_m, default=0.0, metavar="M",
                   help="takeoff from off the pad: with no fix after lift-off, climb vertically up to this height "
                        "(metres, within the ceiling) to find the pad; 0 never climbs without a fix")
    p.add_argument("--hover-s", type=_nonneg_s, default=5.0, metavar="S",
                   help="hover time at the top, seconds (simulated time with --speed)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="the pad service's Zenoh endpoint, e.g. tcp/192.168.1.10:7447 (tland pad listens on "
                        "tcp/127.0.0.1:7447 by default); repeatable (default: none)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint this process listens on, repeatable (default: tcp/127.0.0.1:0, an "
                        "ephemeral loopback port)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="zenoh JSON5 file to join a fleet's router over mutual TLS with its role-scoped access control "
                        "(protocol/zenoh_examples/vehicle-01.json5: client mode, this vehicle's certificate with CN = "
                        "--vehicle-id, the router's address); its mode stays, --zenoh-connect/--zenoh-listen replace "
                        "its endpoints (default: none, a peer with the endpoints above)")
    p.add_argument("--key", metavar="FILE",
                   help="this vehicle's private key, which signs its session requests, renewals, releases and phase "
                        "hints (tland keys new --role vehicle --id ID; its certificate FILE.cert beside it); required, "
                        "there is no default key (default: none)")
    p.add_argument("--trust", metavar="FILE",
                   help="the fleet trust store every pad and registry answer is verified against (tland keys "
                        "fleet-init); required (default: none)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="X",
                   help="clock speed factor (1 = real time); must match tland sim-fc --speed")
    p.add_argument("--ready-timeout", type=_positive_s, default=600.0, metavar="S",
                   help="wall seconds to wait for the pad to be READY")
    p.add_argument("--status-max-age", type=_positive_s, default=2.0, metavar="S",
                   help="a pad status older than this (seconds) counts as none")
    p.add_argument("--on-pad-lost", choices=[m.value for m in PadLostPolicy], default="hold",
                   help="when the pad refuses the landing or is not ready: hold over it, or divert: after "
                        "--divert-after seconds ask the fleet registry (reached through --zenoh-connect) for the "
                        "nearest ready pad, climb back to the mission height and hand over to the mission with it "
                        "(exit code 3, the new pad in the result line)")
    p.add_argument("--divert-after", type=_nonneg_s, default=20.0, metavar="S",
                   help="seconds (simulated) of an unavailable pad before diverting")
    p.add_argument("--divert-radius", type=_positive_m, default=5000.0, metavar="M",
                   help="metres around this pad to look for another")
    p.add_argument("--landing-yaw", default="auto", metavar="auto|keep|DEG",
                   help="yaw to land with: auto turns the camera above the ArUco plate so it stays in view to "
                        "touchdown; keep = the yaw the landing began with; or degrees from the pad's x axis")
    p.add_argument("--horizontal-control", choices=("auto", "velocity", "acceleration"), default="auto",
                   help="how tland flies the horizontal axes: velocity setpoints on the autopilot's own velocity "
                        "estimate, or acceleration setpoints from tland's velocity on its own estimate (PX4 only: "
                        "PX4 SIH's velocity estimate swung the vehicle +-0.2 m about the pad); auto: acceleration "
                        "on PX4, velocity on ArduPilot (default: auto)")
    p.add_argument("--vision-position", action="store_true",
                   help="also send VISION_POSITION_ESTIMATE (for an autopilot set up GNSS-denied, see onboard/README.md)")
    p.add_argument("--log-fixes", action="store_true",
                   help="one 'fix' event per vision fix on stdout (exposure on the autopilot's clock, the pad-relative "
                        "position and yaw, the attitude and height it used): to compare with a recording or a simulator's truth")
    p.add_argument("--no-status-line", action="store_true", help="no status line on stderr")
    clikit.add_logging(p)
    return p


def _exists(path: str, what: str) -> str | None:
    return None if os.path.exists(path) else f"{what} {path} does not exist"


def check_camera_spec(spec: str) -> str | None:
    """A problem with ``--camera``, or None (devices and directories must exist)."""
    from protocol.errors import InvalidIdError
    from protocol.keys import validate_id

    if spec.startswith("v4l2:") or spec.startswith("/dev/"):
        dev = spec[len("v4l2:"):] if spec.startswith("v4l2:") else spec
        if not re.match(r"^/dev/\S+$", dev):
            return f"--camera {spec!r}: expected v4l2:/dev/videoN"
        return _exists(dev, f"--camera {spec}: video device")
    if spec.startswith("replay:"):
        d = spec[len("replay:"):]
        if not d:
            return "--camera replay:DIR needs a directory"
        if not Path(d).is_dir():
            return f"--camera {spec}: directory {d} does not exist"
        return None
    if spec.startswith("zenoh:"):
        key = spec[len("zenoh:"):]
        if not key or any(c in key for c in " \t#?$") or key.startswith("/") or key.endswith("/"):
            return f"--camera {spec!r}: expected zenoh:KEY, a Zenoh key expression such as tland/sim/vehicle/uav-01/camera"
        return None
    if spec.startswith("sim:"):
        try:
            validate_id(spec[len("sim:"):], "--camera sim: vehicle id")
        except InvalidIdError as exc:
            return str(exc)
        return None
    return (f"--camera {spec!r}: expected v4l2:/dev/videoN, /dev/videoN, replay:DIR, zenoh:KEY or sim:VEHICLE_ID")


def validate_args(a: argparse.Namespace) -> list[str]:
    """Everything wrong with the arguments, checked locally before anything is opened or connected."""
    from onboard.link.errors import LinkConnectError
    from onboard.link.url import parse_url, probe_url
    from protocol.errors import InvalidIdError
    from protocol.keys import validate_id

    problems: list[str] = []
    try:
        probe_url(parse_url(a.mavlink))
    except LinkConnectError as exc:
        problems.append(f"--mavlink: {exc}")
    if (p := check_camera_spec(a.camera)) is not None:
        problems.append(p)
    if a.radar != "mavlink" and (p := _exists(a.radar, "--radar: serial device")) is not None:
        problems.append(p + " (or 'mavlink' for the autopilot's rangefinder)")
    if a.radar_cli and not a.radar_cfg:
        problems.append("--radar-cli needs --radar-cfg (the profile typed into the CLI port)")
    if a.radar_cli and (p := _exists(a.radar_cli, "--radar-cli: serial device")) is not None:
        problems.append(p)
    if a.radar_cfg and not Path(a.radar_cfg).is_file():
        problems.append(f"--radar-cfg: file {a.radar_cfg} does not exist")
    elif a.radar_cfg:
        from onboard.radar import RadarConfigError, parse_profile

        try:
            parse_profile(a.radar_cfg)
        except RadarConfigError as exc:
            problems.append(f"--radar-cfg: {exc}")
    if a.radar_cfg and a.radar == "mavlink":
        problems.append("--radar-cfg and --radar DEVICE go together (the .cfg is the range scale of tland's own radar; "
                        "'mavlink' is the autopilot's rangefinder)")
    if a.radar_cli and a.radar == "mavlink":
        problems.append("--radar-cli configures tland's own radar: give its data port as --radar DEVICE")
    if a.camera_model:
        from onboard.camera import CameraModel
        from onboard.camera.errors import CameraError

        try:
            CameraModel.from_json(a.camera_model)
        except (CameraError, ValueError) as exc:
            problems.append(f"--camera-model: {exc}")
    problems += _credential_problems(a)
    for opt, value in (("--pad", a.pad), ("--vehicle-id", a.vehicle_id)):
        try:
            validate_id(value, opt)
        except InvalidIdError as exc:
            problems.append(str(exc))
    for opt, endpoints in (("--zenoh-connect", a.zenoh_connect), ("--zenoh-listen", a.zenoh_listen)):
        for ep in endpoints:
            if not ZENOH_ENDPOINT.match(ep):
                hint = ep.replace("://", "/") if "://" in ep else f"tcp/{ep}"
                problems.append(f"{opt} {ep!r}: a Zenoh endpoint is PROTOCOL/ADDRESS, e.g. {hint}")
    if a.zenoh_config and not Path(a.zenoh_config).is_file():
        problems.append(f"--zenoh-config: file {a.zenoh_config} does not exist")
    elif a.zenoh_config and not any(p.startswith("--zenoh-") for p in problems):
        from onboard.pad import PadLinkError, zenoh_config

        try:  # the file read and its certificates found now; nothing is connected
            zenoh_config(mode=None, connect=a.zenoh_connect, listen=a.zenoh_listen, config_file=a.zenoh_config)
        except PadLinkError as exc:
            problems.append(f"--zenoh-config: {exc}")
    elif not a.zenoh_config and not a.zenoh_connect and not a.zenoh_listen:
        problems.append("no --zenoh-connect: tland reaches the pad over Zenoh (multicast scouting is off), so it needs "
                        "the pad service's endpoint, e.g. --zenoh-connect tcp/127.0.0.1:7447 (tland pad's default) or "
                        "the pad's address on the link, tcp/PAD_IP:7447")
    if a.landing_yaw not in ("auto", "keep"):
        try:
            if not math.isfinite(float(a.landing_yaw)):
                raise ValueError
        except ValueError:
            problems.append(f"--landing-yaw: expected auto, keep or degrees, got {a.landing_yaw!r}")
    return problems


def _credential_problems(a: argparse.Namespace) -> list[str]:
    """The vehicle's key and the trust store: given, readable, a vehicle key with this vehicle id."""
    from protocol.trust import HOW_TO_MAKE, Credentials, KeyFileError, Role

    if not a.key or not a.trust:
        missing = " and ".join(o for o, v in (("--key FILE", a.key), ("--trust FILE", a.trust)) if not v)
        return [f"no {missing}: the vehicle signs with its own key and verifies the pad against the fleet trust store "
                f"(there is no default key); {HOW_TO_MAKE}"]
    try:
        a._credentials = Credentials.load(a.key, a.trust, role=Role.VEHICLE, id=a.vehicle_id)
    except KeyFileError as exc:
        return [f"--key/--trust: {exc}"]
    return []


def config_from_args(a: argparse.Namespace) -> OnboardConfig:
    creds = getattr(a, "_credentials", None)
    if creds is None and a.key and a.trust:
        from protocol.trust import Credentials, Role

        creds = Credentials.load(a.key, a.trust, role=Role.VEHICLE, id=a.vehicle_id)
    # OnboardConfig.fleet_key carries the vehicle's credentials (protocol.trust.Credentials) to the
    # PadClient; the field keeps its old name until onboard.mission renames it.
    key = creds
    return OnboardConfig(
        mavlink_url=a.mavlink, camera=a.camera, radar=a.radar, radar_cli=a.radar_cli, radar_cfg=a.radar_cfg, pad_id=a.pad, vehicle_id=a.vehicle_id,
        fly_mode=FlyMode(a.mode), mission=Mission(a.mission), autopilot=Autopilot(a.autopilot) if a.autopilot else None,
        zenoh_connect=tuple(a.zenoh_connect), zenoh_listen=tuple(a.zenoh_listen or ([] if a.zenoh_config else ["tcp/127.0.0.1:0"])),
        zenoh_config_file=a.zenoh_config, fleet_key=key, speed=a.speed,
        takeoff_height_m=a.takeoff_height, search_height_m=a.search_height, hover_s=a.hover_s, max_height_m=a.max_height, on_exit=ExitAction(a.on_exit), ready_timeout_s=a.ready_timeout,
        status_max_age_s=a.status_max_age, camera_file=a.camera_model, vision_position=a.vision_position, horizontal_control=a.horizontal_control, log_fixes=a.log_fixes,
        status_line=not a.no_status_line, on_pad_lost=PadLostPolicy(a.on_pad_lost), divert_after_s=a.divert_after,
        divert_radius_m=a.divert_radius, landing_yaw=a.landing_yaw)


def main(argv: list[str]) -> int:
    argv = list(argv)
    if argv and argv[0] == "check":
        from onboard.check import main as check_main

        return check_main(argv[1:])
    a = build_parser().parse_args(argv)
    clikit.setup_logging(a, noisy=("zenoh", "pymavlink"))
    problems = validate_args(a)
    if not problems:
        try:
            cfg = config_from_args(a)
        except (ValueError, OSError) as exc:
            problems.append(str(exc))
    if problems:
        for p in problems:
            print(f"tland onboard: {p}", file=sys.stderr)
        print("tland onboard: nothing was started (tland onboard --help for the options)", file=sys.stderr)
        return EXIT_BAD_INPUT
    app = OnboardApp(cfg)
    signal.signal(signal.SIGTERM, lambda *_: app.stop("SIGTERM"))
    return app.run()
