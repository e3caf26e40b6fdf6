"""``tland sim-fc``: a MAVLink flight controller in (scaled) real time on UDP."""

from __future__ import annotations

import argparse
import math
import signal
import sys

from onboard.link.modes import Autopilot
from protocol import clikit
from sim.fc.autopilot import FcConfig, LossAction
from sim.fc.server import FcServer, SimFcConfig


def build_parser() -> argparse.ArgumentParser:
    p = clikit.parser(
        "tland sim-fc",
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
    p.add_argument("--autopilot", choices=[a.value for a in Autopilot], default="px4", help="flavour to behave like")
    p.add_argument("--mavlink", default="udpin:127.0.0.1:14550",
                   help="pymavlink URL to listen on (the companion connects with udpout:)")
    p.add_argument("--speed", type=clikit.positive_float, default=1.0, metavar="X",
                   help="simulated seconds per wall second (onboard must use the same)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random generator (sensor noise, gusts, biases)")
    p.add_argument("--vehicle-id", default="uav-01", metavar="ID",
                   help="the vehicle's id (its camera key tland/sim/vehicle/ID/camera)")
    p.add_argument("--pad-id", default="pad-01", metavar="ID", help="the pad to ask for its info and temperatures")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint of the pad (tcp/127.0.0.1:7447); repeatable. Without it no camera frames")
    p.add_argument("--no-camera", action="store_true", help="do not render or publish camera frames")
    p.add_argument("--camera-hz", type=clikit.positive_float, default=10.0, metavar="HZ",
                   help="camera frame rate, frames per simulated second")
    p.add_argument("--camera", dest="camera_file", help="CameraModel JSON (default: Boson 640 preset)")
    p.add_argument("--pad", dest="pad_file", help="PadInfo JSON (default: ask the pad over Zenoh, else the paper pad)")
    p.add_argument("--start", type=clikit.float_pair, default="0.03,-0.02", metavar="X,Y",
                   help="start position X,Y on the pad in metres (pad frame)")
    p.add_argument("--start-yaw-deg", type=clikit.finite_float, default=20.0, metavar="DEG",
                   help="start yaw in degrees from the pad's x axis")
    p.add_argument("--start-height", type=clikit.nonneg_float, default=0.0, metavar="M",
                   help="start airborne at this height in metres, armed, holding (for --mission land)")
    p.add_argument("--heading-deg", type=clikit.finite_float, metavar="DEG",
                   help="local-frame heading offset in degrees (default: the pad's site heading)")
    p.add_argument("--wind", type=clikit.float_pair, default="0,0", metavar="N,E", help="mean wind north,east in m/s")
    p.add_argument("--gust-std", type=clikit.nonneg_float, default=0.0, metavar="MPS",
                   help="gust standard deviation in m/s")
    p.add_argument("--loss-action", choices=[a.value for a in LossAction], default="hold",
                   help="what the vehicle does when the companion's setpoints stop (PX4 COM_OBL_RC_ACT)")
    p.add_argument("--prearm-s", type=clikit.nonneg_float, default=FcConfig().prearm_s, metavar="S",
                   help="pre-arm checks pass this many simulated seconds after start (SYS_STATUS pre-arm bit; arming "
                        "is refused before; real SITL takes 20-40 s)")
    p.add_argument("--ffc-every-s", type=clikit.nonneg_float, default=0.0, metavar="S",
                   help="simulate the Boson's flat-field correction: freeze the image for --ffc-s every this many "
                        "simulated seconds (default 0: never)")
    p.add_argument("--ffc-s", type=clikit.positive_float, default=0.5, metavar="S",
                   help="length of each flat-field correction freeze, simulated seconds")
    p.add_argument("--attitude-bias-deg", type=clikit.float_pair, metavar="ROLL,PITCH",
                   help="the roll and pitch the autopilot reports are off the truth by this much, in degrees (default: "
                        "a random offset of at most 0.3 deg; PX4 v1.15 SIH was measured 1-4 deg off)")
    p.add_argument("--velocity-bias", type=clikit.float_pair, default="0,0", metavar="N,E",
                   help="the autopilot's velocity estimate is off by this, m/s: it flies velocity setpoints this much "
                        "off in the truth (PX4 v1.15 SIH: 0.2-0.3 m/s measured)")
    p.add_argument("--estimate-settle-s", type=clikit.nonneg_float, default=0.0, metavar="S",
                   help="the velocity estimate settles this long after boot: until then it says the standing vehicle "
                        "moves (up to 0.5 m/s; PX4 SIH took some 40 s)")
    p.add_argument("--truth-log", metavar="FILE", help="write the true state at 10 Hz as JSON lines to this file "
                   "(default: none)")
    p.add_argument("--radar-pty", action="store_true", help="emulate a TI IWR6843 data port on a pseudo-terminal")
    p.add_argument("--drop-link-below-m", type=clikit.positive_float, metavar="M",
                   help="inject a MAVLink outage once descending below this height in metres (default: none)")
    p.add_argument("--drop-link-for-s", type=clikit.positive_float, default=math.inf, metavar="S",
                   help="outage length in simulated seconds (default: forever)")
    p.add_argument("--duration", type=clikit.positive_float, metavar="S",
                   help="stop after this many simulated seconds (default: run until stopped)")
    clikit.add_logging(p)
    return p


def main(argv: list[str]) -> int:
    a = build_parser().parse_args(argv)
    clikit.setup_logging(a, noisy=("zenoh", "pymavlink"))
    if a.truth_log:
        clikit.announce("tland sim-fc", "the true state log", a.truth_log)
    try:
        cfg = SimFcConfig(
            flavour=Autopilot(a.autopilot), mavlink_url=a.mavlink, speed=a.speed, seed=a.seed, vehicle_id=a.vehicle_id,
            pad_id=a.pad_id, zenoh_connect=tuple(a.zenoh_connect), camera=not a.no_camera and bool(a.zenoh_connect or a.pad_file),
            camera_hz=a.camera_hz, camera_file=a.camera_file, pad_file=a.pad_file, start_xy_m=a.start, start_height_m=a.start_height,
            start_yaw_rad=math.radians(a.start_yaw_deg), heading_deg=a.heading_deg, wind_mps=a.wind,
            gust_std_mps=a.gust_std, truth_log=a.truth_log, radar_pty=a.radar_pty, drop_link_below_m=a.drop_link_below_m,
            drop_link_for_s=a.drop_link_for_s, max_duration_s=a.duration, ffc_every_s=a.ffc_every_s, ffc_s=a.ffc_s,
            attitude_bias_deg=a.attitude_bias_deg,
            fc=FcConfig(loss_action=LossAction(a.loss_action), prearm_s=a.prearm_s,
                        velocity_estimate_bias_mps=a.velocity_bias,
                        estimate_settle_s=a.estimate_settle_s))
    except ValueError as exc:
        print(f"tland sim-fc: {exc}", file=sys.stderr)
        return 2
    server = FcServer(cfg)
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    return server.run()
