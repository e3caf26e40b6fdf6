"""``tland sim-fc``: a MAVLink flight controller in (scaled) real time on UDP."""

from __future__ import annotations

import argparse
import math
import signal
import sys

from onboard.link.modes import Autopilot
from sim.fc.autopilot import FcConfig, LossAction
from sim.fc.server import FcServer, SimFcConfig


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tland sim-fc",
        description="Simulated flight controller that behaves like PX4 (offboard-link default streams, OFFBOARD "
                    "refused without a setpoint stream, failsafe on stream loss, AUTO.PRECLAND on LOCAL_NED targets) "
                    "or ArduCopter (streams only what is asked for, RAW_IMU/SCALED_IMU2, GUIDED takeoff ended by any "
                    "setpoint, 3 s setpoint timeout, disarm refused until its land detector agrees, LAND with "
                    "precision landing on BODY_FRD targets), both refusing to arm until their pre-arm checks pass "
                    "(see sim/fc/autopilot.py for each behaviour and where the real autopilot does it), flying the "
                    "closed-loop vehicle model. It speaks MAVLink 2 on UDP, "
                    "renders the thermal camera from the true pose and the pad's true marker temperatures and "
                    "publishes frames on Zenoh (tland/sim/vehicle/ID/camera). Prints one 'tland-sim-fc ready ...' "
                    "line, then JSON event lines.")
    p.add_argument("--autopilot", choices=[a.value for a in Autopilot], default="px4", help="flavour to behave like (default px4)")
    p.add_argument("--mavlink", default="udpin:127.0.0.1:14550",
                   help="pymavlink URL to listen on (default udpin:127.0.0.1:14550; the companion connects with udpout:)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second (onboard must use the same)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--vehicle-id", default="uav-01")
    p.add_argument("--pad-id", default="pad-01")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint of the pad (tcp/127.0.0.1:7447); repeatable. Without it no camera frames")
    p.add_argument("--no-camera", action="store_true", help="do not render or publish camera frames")
    p.add_argument("--camera-hz", type=float, default=10.0)
    p.add_argument("--camera", dest="camera_file", help="CameraModel JSON (default: Boson 640 preset)")
    p.add_argument("--pad", dest="pad_file", help="PadInfo JSON (default: ask the pad over Zenoh, else the paper pad)")
    p.add_argument("--start", default="0.03,-0.02", help="start position X,Y on the pad in metres (pad frame)")
    p.add_argument("--start-yaw-deg", type=float, default=20.0)
    p.add_argument("--start-height", type=float, default=0.0, help="start airborne at this height, armed, holding (for --mission land)")
    p.add_argument("--heading-deg", type=float, help="local-frame heading offset (default: the pad's site heading)")
    p.add_argument("--wind", default="0,0", help="mean wind north,east in m/s")
    p.add_argument("--gust-std", type=float, default=0.0, help="gust standard deviation in m/s")
    p.add_argument("--loss-action", choices=[a.value for a in LossAction], default="hold",
                   help="what the vehicle does when the companion's setpoints stop (PX4 COM_OBL_RC_ACT)")
    p.add_argument("--prearm-s", type=float, default=FcConfig().prearm_s,
                   help=f"pre-arm checks pass this many simulated seconds after start (SYS_STATUS pre-arm bit; arming "
                        f"is refused before; default {FcConfig().prearm_s:g}; real SITL takes 20-40 s)")
    p.add_argument("--ffc-every-s", type=float, default=0.0, help="simulate the Boson's flat-field correction: freeze "
                   "the image for --ffc-s every this many simulated seconds (default 0: never)")
    p.add_argument("--ffc-s", type=float, default=0.5)
    p.add_argument("--attitude-bias-deg", metavar="ROLL,PITCH",
                   help="the roll and pitch the autopilot reports are off the truth by this much, in degrees (default: "
                        "a random offset of at most 0.3 deg; PX4 v1.15 SIH was measured 1-4 deg off)")
    p.add_argument("--velocity-bias", default="0,0", metavar="N,E",
                   help="the autopilot's velocity estimate is off by this, m/s: it flies velocity setpoints this much "
                        "off in the truth (PX4 v1.15 SIH: 0.2-0.3 m/s measured)")
    p.add_argument("--estimate-settle-s", type=float, default=0.0, metavar="S",
                   help="the velocity estimate settles this long after boot: until then it says the standing vehicle "
                        "moves (up to 0.5 m/s; PX4 SIH took some 40 s)")
    p.add_argument("--truth-log", help="write the true state at 10 Hz as JSON lines to this file")
    p.add_argument("--radar-pty", action="store_true", help="emulate a TI IWR6843 data port on a pseudo-terminal")
    p.add_argument("--drop-link-below-m", type=float, help="inject a MAVLink outage once descending below this height")
    p.add_argument("--drop-link-for-s", type=float, default=math.inf, help="outage length in simulated seconds (default: forever)")
    p.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    return p


def _pair(text: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise SystemExit(f"tland sim-fc: {what} must be A,B (two numbers), got {text!r}") from None
    return a, b


def main(argv: list[str]) -> int:
    a = build_parser().parse_args(argv)
    try:
        cfg = SimFcConfig(
            flavour=Autopilot(a.autopilot), mavlink_url=a.mavlink, speed=a.speed, seed=a.seed, vehicle_id=a.vehicle_id,
            pad_id=a.pad_id, zenoh_connect=tuple(a.zenoh_connect), camera=not a.no_camera and bool(a.zenoh_connect or a.pad_file),
            camera_hz=a.camera_hz, camera_file=a.camera_file, pad_file=a.pad_file, start_xy_m=_pair(a.start, "--start"), start_height_m=a.start_height,
            start_yaw_rad=math.radians(a.start_yaw_deg), heading_deg=a.heading_deg, wind_mps=_pair(a.wind, "--wind"),
            gust_std_mps=a.gust_std, truth_log=a.truth_log, radar_pty=a.radar_pty, drop_link_below_m=a.drop_link_below_m,
            drop_link_for_s=a.drop_link_for_s, max_duration_s=a.duration, ffc_every_s=a.ffc_every_s, ffc_s=a.ffc_s,
            attitude_bias_deg=None if a.attitude_bias_deg is None else _pair(a.attitude_bias_deg, "--attitude-bias-deg"),
            fc=FcConfig(loss_action=LossAction(a.loss_action), prearm_s=a.prearm_s,
                        velocity_estimate_bias_mps=_pair(a.velocity_bias, "--velocity-bias"),
                        estimate_settle_s=a.estimate_settle_s))
    except ValueError as exc:
        print(f"tland sim-fc: {exc}", file=sys.stderr)
        return 2
    server = FcServer(cfg)
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    return server.run()
