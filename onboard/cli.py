"""``tland onboard``: the landing system on the companion computer next to the flight controller."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from onboard.link.modes import Autopilot
from onboard.mission import DEFAULT_MAVLINK_URL, ExitAction, FlyMode, Mission, OnboardApp, OnboardConfig, PadLostPolicy


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tland onboard",
        description="Thermal precision takeoff and landing next to a PX4 or ArduPilot flight controller: reads the "
                    "thermal camera and the radar altimeter, estimates the pose over the pad, agrees a session "
                    "with the pad over Zenoh and flies the vehicle through MAVLink. A status line goes to stderr "
                    "once a second; events and the final result are JSON lines on stdout.",
        epilog="example (simulation): tland onboard --mavlink udpout:127.0.0.1:14550 --camera sim:uav-01 "
               "--radar mavlink --pad pad-01 --zenoh-connect tcp/127.0.0.1:7447 --dev-fleet-key")
    p.add_argument("--mavlink", default=DEFAULT_MAVLINK_URL,
                   help="flight controller: udp:|udpin:|udpout:|tcp:HOST:PORT or serial:/dev/ttyACM0:921600")
    p.add_argument("--camera", default="sim:uav-01",
                   help="v4l2:/dev/videoN (Boson Y16), replay:DIR (16-bit PNGs), zenoh:KEY, or sim:VEHICLE_ID")
    p.add_argument("--camera-model", help="CameraModel JSON (default: Boson 640 preset, nadir)")
    p.add_argument("--radar", default="mavlink",
                   help="TI mmWave data port (/dev/ttyACM1 or a pty) or 'mavlink' for the autopilot's DISTANCE_SENSOR")
    p.add_argument("--radar-cli", metavar="PORT", help="the radar's CLI port (115200 baud) to send --radar-cfg to at start")
    p.add_argument("--radar-cfg", metavar="FILE", help="TI mmWave demo .cfg profile (clutterRemoval off for an altimeter)")
    p.add_argument("--pad", default="pad-01", help="pad id to land on")
    p.add_argument("--vehicle-id", default="uav-01")
    p.add_argument("--mode", choices=[m.value for m in FlyMode], default="own",
                   help="own: tland's guidance via OFFBOARD/GUIDED setpoints; autopilot: its precision landing via LANDING_TARGET")
    p.add_argument("--mission", choices=[m.value for m in Mission], default="none",
                   help="none (default): estimate and publish only, nothing is armed or commanded; takeoff-land: "
                        "arm on the pad, climb to --takeoff-height, hover, land; land: take over a vehicle that "
                        "arrives airborne and land it")
    p.add_argument("--max-height", type=float, metavar="M",
                   help="ceiling in metres: no climb is commanded above it, nor without a fresh radar height "
                        "(default: --takeoff-height + 5)")
    p.add_argument("--on-exit", choices=[m.value for m in ExitAction], default="hold",
                   help="what tland commands when it stops before landing (Ctrl-C, SIGTERM, an error, a failsafe) "
                        "while the vehicle is armed: hold (position hold), land, or none (the autopilot's own "
                        "companion-loss failsafe acts); on the ground it disarms")
    p.add_argument("--autopilot", choices=[a.value for a in Autopilot], help="expected flavour (default: from HEARTBEAT)")
    p.add_argument("--takeoff-height", type=float, default=15.0, help="metres (default 15)")
    p.add_argument("--hover-s", type=float, default=5.0, help="hover time at the top, simulated seconds")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT", help="pad's Zenoh endpoint (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--fleet-key-file", help="file with the fleet key that signs session requests")
    p.add_argument("--dev-fleet-key", action="store_true", help="use the development fleet key of 'tland pad --sim'")
    p.add_argument("--speed", type=float, default=1.0, help="clock speed factor; must match tland sim-fc --speed")
    p.add_argument("--ready-timeout", type=float, default=600.0, help="wall seconds to wait for the pad to be READY")
    p.add_argument("--status-max-age", type=float, default=2.0, help="a pad status older than this (s) counts as none")
    p.add_argument("--on-pad-lost", choices=[m.value for m in PadLostPolicy], default="hold",
                   help="when the pad refuses the landing or is not ready: hold over it (default), or divert: after "
                        "--divert-after seconds ask the fleet registry (reached through --zenoh-connect) for the "
                        "nearest ready pad, climb back to the mission height and hand over to the mission with it "
                        "(exit code 3, the new pad in the result line)")
    p.add_argument("--divert-after", type=float, default=20.0, help="seconds (simulated) of an unavailable pad before diverting")
    p.add_argument("--divert-radius", type=float, default=5000.0, help="metres around this pad to look for another")
    p.add_argument("--landing-yaw", default="auto", metavar="auto|keep|DEG",
                   help="yaw to land with: auto (default) turns the camera above the ArUco plate so it stays in "
                        "view to touchdown; keep = the yaw the landing began with; or degrees from the pad's x axis")
    p.add_argument("--vision-position", action="store_true", help="also send VISION_POSITION_ESTIMATE")
    p.add_argument("--no-status-line", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def config_from_args(a: argparse.Namespace) -> OnboardConfig:
    key = b""
    if a.fleet_key_file:
        key = Path(a.fleet_key_file).read_bytes().strip()
    elif a.dev_fleet_key:
        from protocol.devkeys import DEV_FLEET_KEY

        key = DEV_FLEET_KEY
    return OnboardConfig(
        mavlink_url=a.mavlink, camera=a.camera, radar=a.radar, radar_cli=a.radar_cli, radar_cfg=a.radar_cfg, pad_id=a.pad, vehicle_id=a.vehicle_id,
        fly_mode=FlyMode(a.mode), mission=Mission(a.mission), autopilot=Autopilot(a.autopilot) if a.autopilot else None,
        zenoh_connect=tuple(a.zenoh_connect), zenoh_listen=tuple(a.zenoh_listen or ["tcp/127.0.0.1:0"]), fleet_key=key, speed=a.speed,
        takeoff_height_m=a.takeoff_height, hover_s=a.hover_s, max_height_m=a.max_height, on_exit=ExitAction(a.on_exit), ready_timeout_s=a.ready_timeout,
        status_max_age_s=a.status_max_age, camera_file=a.camera_model, vision_position=a.vision_position,
        status_line=not a.no_status_line, on_pad_lost=PadLostPolicy(a.on_pad_lost), divert_after_s=a.divert_after,
        divert_radius_m=a.divert_radius, landing_yaw=a.landing_yaw)


def main(argv: list[str]) -> int:
    a = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if a.verbose else logging.WARNING, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        cfg = config_from_args(a)
    except (ValueError, OSError) as exc:
        print(f"tland onboard: {exc}", file=sys.stderr)
        return 2
    app = OnboardApp(cfg)
    signal.signal(signal.SIGTERM, lambda *_: app.stop("SIGTERM"))
    return app.run()
