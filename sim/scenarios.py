"""The paper's perception scenarios as open-loop recordings (``tland render-sequence``).

Each scenario is a prescribed trajectory of the body origin in the pad frame P, sampled at the
camera rate (10 Hz, like the paper's UP Core pipeline), rendered with :mod:`sim.render`, and the
sensor readings the onboard computer would get:

    hover        0.5-2 m for 30 s with small drift and yaw (the motion-capture flight, Table 2)
    step         takeoff with 1 m steps every 3 s up to 9 m, then down (Fig. 10a)
    circle       takeoff to 8 m, then a 1.5 m radius circle at 8 m with yaw forward through the full
                 360 deg (Fig. 10b); evaluated on the circle
    range        a slow climb from 0.8 m to 25 m over the pad
    clutter      the range climb with 12 hot spots around the pad (people, lamps, vents, reflections,
                 blob-sized decoys just off the pad) over textured ground (1 K, 1.5-10 m wavelengths)
    aruco-range  a climb for each ArUco plate alone, 10/15/20/25 cm (Table 1); one sub-recording each
    ffc          hover at 3 m; the camera freezes for 0.5 s (flat-field correction) twice
    descent      a landing without a takeoff: from 20 m straight down at 1 m/s to 0.4 m (issue 16)
    takeover     a take-over at 12 m, 1.5 m off the pad: drift over it while descending at 1 m/s
                 to 0.4 m (issue 16)

Outside ``SCENARIO_NAMES``: :func:`matrix_descent` (the perception matrix of issue 16, one
descent per lens x polarity x pad cell), :func:`alt_pad_info` (a second pad geometry) and
:func:`with_polarity`.

Sensor noise model (stated, seeded; :class:`SensorNoiseModel`):
    roll/pitch bias   0.3 deg in a random direction, constant per run (accelerometer offsets)
    attitude noise    0.1 deg white, per axis
    radar altimeter   white, sigma = 2 cm + 1 % of the height
    camera            NETD 50 mK white + fixed pattern 30 mK + 20 mK columns (sim.render)
Pad: the default pad (protocol.messages.default_pad_info), faces 8 K above a 15 degC background.

The attitude follows the motion of a multicopter loosely: a few degrees of oscillation, which
exercises the tilt compensation of the projection.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from onboard.camera.model import CameraModel, boson640
from onboard.recording import RecordingWriter, Truth
from protocol.errors import MessageValidationError
from protocol.messages import Marker, MarkerKind, PadInfo, Polarity, Site, default_pad_info, parse
from sim.render.renderer import ClutterShape, ClutterSpot, RenderConfig, ThermalRenderer, VehiclePose, agc_8bit

RATE_HZ = 10.0
BACKGROUND_C = 15.0
CONTRAST_K = 8.0
ARUCO_RANGE_SIZES_M = (0.10, 0.15, 0.20, 0.25)
# Paper Table 1 (visual camera, 640x512, comparable FOV): maximum ArUco detection range.
PAPER_ARUCO_RANGE_M = {0.10: (4.0, 5.0), 0.15: (7.0, 8.0), 0.20: (9.0, 10.0), 0.25: (11.0, 12.0)}


@dataclass(frozen=True, kw_only=True)
class SensorNoiseModel:
    att_bias_rad: float = math.radians(0.3)
    att_noise_rad: float = math.radians(0.1)
    radar_sigma_m: float = 0.02
    radar_sigma_rel: float = 0.01
    netd_k: float = 0.05

    def describe(self) -> str:
        return (f"roll/pitch bias {math.degrees(self.att_bias_rad):.2f} deg (random direction per run), "
                f"attitude noise {math.degrees(self.att_noise_rad):.2f} deg, radar {100 * self.radar_sigma_m:.0f} cm + "
                f"{100 * self.radar_sigma_rel:.0f} %, NETD {1000 * self.netd_k:.0f} mK")


@dataclass(frozen=True)
class Sample:
    """One frame: truth, what the sensors said, and whether the camera was frozen."""

    index: int
    t_s: float
    pose: VehiclePose
    roll_meas_rad: float
    pitch_meas_rad: float
    height_meas_m: float
    frozen: bool


@dataclass(frozen=True, kw_only=True)
class Scenario:
    name: str
    duration_s: float
    trajectory: Callable[[float], VehiclePose]
    description: str
    clutter: tuple[ClutterSpot, ...] = ()
    freeze_intervals_s: tuple[tuple[float, float], ...] = ()
    pad_info: PadInfo = field(default_factory=default_pad_info)
    rate_hz: float = RATE_HZ
    detector_overrides: dict[str, float] = field(default_factory=dict)
    ground_texture_k: float = 0.0
    eval_from_s: float = 0.0
    """Errors are evaluated from this time on (the circle: after the takeoff)."""

    @property
    def n_frames(self) -> int:
        return int(round(self.duration_s * self.rate_hz))


def _wobble(t: float, seed_phase: float, amp_rad: float = math.radians(2.0)) -> tuple[float, float]:
    roll = amp_rad * math.sin(2 * math.pi * 0.31 * t + seed_phase) + 0.4 * amp_rad * math.sin(2 * math.pi * 1.1 * t)
    pitch = amp_rad * math.cos(2 * math.pi * 0.23 * t + 2 * seed_phase) + 0.4 * amp_rad * math.cos(2 * math.pi * 0.9 * t)
    return roll, pitch


def _hover(ph: float) -> Callable[[float], VehiclePose]:
    def f(t: float) -> VehiclePose:
        h = 1.25 - 0.75 * math.cos(2 * math.pi * t / 15.0)   # 0.5 .. 2.0 m
        r, p = _wobble(t, ph)
        return VehiclePose(x_m=0.08 * math.sin(0.4 * t + ph), y_m=0.06 * math.sin(0.27 * t), z_m=-h, roll_rad=r,
                           pitch_rad=p, yaw_rad=math.radians(30.0) * math.sin(2 * math.pi * t / 20.0 + ph))
    return f


def _step_height(t: float) -> float:
    # 3 s at 0.3 m, then 1 m steps every 3 s to 9 m, then back; 1 m/s ramps
    levels = [0.3] + list(range(1, 10)) + list(range(8, 0, -1)) + [0.3]
    k = int(t // 3.0)
    if k >= len(levels) - 1:
        return levels[-1]
    a, b = levels[k], levels[k + 1]
    dt = t - 3.0 * k
    ramp = abs(b - a) / 1.0
    if dt < 3.0 - ramp:
        return a
    return a + (b - a) * (dt - (3.0 - ramp)) / ramp


def _step(ph: float) -> Callable[[float], VehiclePose]:
    def f(t: float) -> VehiclePose:
        r, p = _wobble(t, ph)
        return VehiclePose(x_m=0.05 * math.sin(0.3 * t + ph), y_m=0.05 * math.cos(0.21 * t), z_m=-_step_height(t),
                           roll_rad=r, pitch_rad=p, yaw_rad=math.radians(10.0) * math.sin(0.1 * t + ph))
    return f


CIRCLE_CLIMB_S = 12.0


def _circle(ph: float) -> Callable[[float], VehiclePose]:
    """Take off from the pad (12 s to 8 m, drifting to the circle's start), then the circle."""
    radius_m, period_s = 1.5, 40.0

    def f(t: float) -> VehiclePose:
        if t < CIRCLE_CLIMB_S:
            u = t / CIRCLE_CLIMB_S
            r, p = _wobble(t, ph, math.radians(1.5))
            yaw0 = ph + math.pi / 2
            return VehiclePose(x_m=u * radius_m * math.cos(ph), y_m=u * radius_m * math.sin(ph), z_m=-(0.3 + 7.7 * u),
                               roll_rad=r, pitch_rad=p, yaw_rad=math.atan2(math.sin(yaw0), math.cos(yaw0)))
        t = t - CIRCLE_CLIMB_S
        a = 2 * math.pi * t / period_s + ph
        r, p = _wobble(t, ph, math.radians(1.5))
        yaw = a + math.pi / 2  # forward along the circle (counter-clockwise seen from above: +x to +y)
        return VehiclePose(x_m=radius_m * math.cos(a), y_m=radius_m * math.sin(a), z_m=-8.0, roll_rad=r, pitch_rad=p,
                           yaw_rad=math.atan2(math.sin(yaw), math.cos(yaw)))
    return f


def _climb(h0: float, h1: float, duration_s: float, ph: float) -> Callable[[float], VehiclePose]:
    def f(t: float) -> VehiclePose:
        h = h0 + (h1 - h0) * min(1.0, t / duration_s)
        r, p = _wobble(t, ph)
        drift = 0.02 * h
        return VehiclePose(x_m=drift * math.sin(0.5 * t + ph), y_m=drift * math.cos(0.37 * t), z_m=-h, roll_rad=r,
                           pitch_rad=p, yaw_rad=math.atan2(math.sin(0.15 * t + ph), math.cos(0.15 * t + ph)))
    return f


def clutter_spots(rng: np.random.Generator, n: int = 12, background_c: float = BACKGROUND_C) -> tuple[ClutterSpot, ...]:
    """Hot spots around (not on) the pad: lamps, vents, people, and blob-sized decoys nearby."""
    spots = []
    kinds = [  # (size range m, excess range K, shape, radius range m)
        ((0.03, 0.06), (4.0, 15.0), ClutterShape.SQUARE, (0.75, 1.5)),  # decoy blobs just off the pad
        ((0.08, 0.20), (8.0, 40.0), ClutterShape.DISC, (1.0, 6.0)),     # lamps
        ((0.3, 0.6), (10.0, 20.0), ClutterShape.DISC, (1.5, 7.0)),      # people seen from above
        ((0.2, 0.5), (3.0, 10.0), ClutterShape.SQUARE, (1.0, 7.0)),     # vents, warm patches
        ((0.1, 0.3), (2.0, 8.0), ClutterShape.DISC, (0.8, 5.0)),        # reflections
    ]
    for k in range(n):
        (s0, s1), (e0, e1), shape, (r0, r1) = kinds[k % len(kinds)]
        ang = rng.uniform(0, 2 * math.pi)
        rad = rng.uniform(r0, r1)
        spots.append(ClutterSpot(x_m=rad * math.cos(ang), y_m=rad * math.sin(ang), size_m=float(rng.uniform(s0, s1)),
                                 temp_c=background_c + float(rng.uniform(e0, e1)), shape=shape))
    return tuple(spots)


def aruco_only_pad(size_m: float, polarity: Polarity = Polarity.HOT) -> PadInfo:
    return PadInfo(pad_id=f"aruco-{int(round(size_m * 100))}cm", name=f"ArUco {size_m * 100:.0f} cm alone",
                   site=Site(lat_deg=0.0, lon_deg=0.0),
                   markers=[Marker(marker_id=0, kind=MarkerKind.ARUCO, x_m=0.0, y_m=0.0, size_m=size_m,
                                   margin_m=round(0.1 * size_m, 4), aruco_dictionary="DICT_4X4_50", aruco_id=0,
                                   polarity=polarity)])


def make_scenario(name: str, seed: int = 0, pad_info: PadInfo | None = None, aruco_size_m: float = 0.10) -> Scenario:
    rng = np.random.default_rng([seed, 7])
    ph = float(rng.uniform(0, 2 * math.pi))
    pad = pad_info or default_pad_info()
    if name == "hover":
        return Scenario(name=name, duration_s=30.0, trajectory=_hover(ph), pad_info=pad,
                        description="hover 0.5-2 m for 30 s (paper Table 2)")
    if name == "step":
        return Scenario(name=name, duration_s=57.0, trajectory=_step(ph), pad_info=pad,
                        description="1 m steps every 3 s to 9 m and down (paper Fig. 10a)")
    if name == "circle":
        return Scenario(name=name, duration_s=40.0 + CIRCLE_CLIMB_S, trajectory=_circle(ph), pad_info=pad,
                        eval_from_s=CIRCLE_CLIMB_S,
                        description="takeoff to 8 m, then an 8 m circle, r = 1.5 m, yaw forward through 360 deg "
                                    "(paper Fig. 10b); errors from the circle only")
    if name == "range":
        return Scenario(name=name, duration_s=60.0, trajectory=_climb(0.8, 25.0, 60.0, ph), pad_info=pad,
                        description="climb 0.8 -> 25 m over the pad")
    if name == "clutter":
        return Scenario(name=name, duration_s=60.0, trajectory=_climb(0.8, 25.0, 60.0, ph), pad_info=pad,
                        clutter=clutter_spots(rng), ground_texture_k=1.0,
                        description="climb 0.8 -> 25 m with 12 hot spots around the pad on textured ground (1 K)")
    if name == "ffc":
        def hover3(t: float) -> VehiclePose:
            r, p = _wobble(t, ph)
            return VehiclePose(x_m=0.1 * math.sin(0.5 * t), y_m=0.05 * math.sin(0.3 * t), z_m=-3.0, roll_rad=r,
                               pitch_rad=p, yaw_rad=0.2 * math.sin(0.2 * t))
        return Scenario(name=name, duration_s=20.0, trajectory=hover3, pad_info=pad,
                        freeze_intervals_s=((5.0, 5.5), (12.0, 12.5)),
                        description="hover at 3 m, camera frozen for 0.5 s (FFC) at 5 s and 12 s")
    if name == "aruco-range":
        top = 4.0 + 60.0 * aruco_size_m
        return Scenario(name=f"aruco-range-{int(round(aruco_size_m * 100))}cm", duration_s=10.0 * top,
                        trajectory=_climb(0.8, top, 10.0 * top - 1.0, ph), pad_info=aruco_only_pad(aruco_size_m),
                        description=f"climb over a {aruco_size_m * 100:.0f} cm ArUco plate alone (paper Table 1)",
                        detector_overrides={"aruco_only_below_m": 60.0, "blobs_only_above_m": 70.0})
    if name == "descent":
        return Scenario(name=name, duration_s=DESCENT_S, trajectory=_descent(20.0, (0.05, -0.04), ph), pad_info=pad,
                        description="descent from 20 m at 1 m/s to 0.4 m, no takeoff before it")
    if name == "takeover":
        start = (1.5 * math.cos(ph), 1.5 * math.sin(ph))
        return Scenario(name=name, duration_s=TAKEOVER_S, trajectory=_descent(12.0, start, ph), pad_info=pad,
                        description="take-over at 12 m, 1.5 m off the pad, drifting over it while descending at 1 m/s")
    raise KeyError(name)


SCENARIO_NAMES = ("hover", "step", "circle", "range", "clutter", "aruco-range", "ffc", "descent", "takeover")

DESCENT_RATE_MPS = 1.0
"""The paper's approach speed (section 4.5)."""
DESCENT_END_M = 0.4
DESCENT_S = (20.0 - DESCENT_END_M) / DESCENT_RATE_MPS + 2.0
TAKEOVER_S = (12.0 - DESCENT_END_M) / DESCENT_RATE_MPS + 2.0


def _descent(h0: float, start_xy: tuple[float, float], ph: float) -> Callable[[float], VehiclePose]:
    """From ``h0`` straight down at 1 m/s to 0.4 m (then a hover); the horizontal offset
    ``start_xy`` decays as the vehicle centres itself (time constant 4 s), with a small wander."""
    def f(t: float) -> VehiclePose:
        h = max(DESCENT_END_M, h0 - DESCENT_RATE_MPS * t)
        r, p = _wobble(t, ph, math.radians(1.5))
        k = math.exp(-t / 4.0)
        wander = 0.01 + 0.005 * h
        return VehiclePose(x_m=k * start_xy[0] + wander * math.sin(0.4 * t + ph),
                           y_m=k * start_xy[1] + wander * math.cos(0.3 * t), z_m=-h, roll_rad=r, pitch_rad=p,
                           yaw_rad=math.atan2(math.sin(0.05 * t + ph), math.cos(0.05 * t + ph)))
    return f


def matrix_descent(pad: PadInfo, lever_arm_m: np.ndarray | tuple[float, float, float], seed: int = 0,
                   n_frames: int = 300, h0_m: float = 20.0, h1_m: float = 0.4) -> Scenario:
    """One cell of the perception matrix: a descent from ``h0_m`` to ``h1_m`` with heights spaced
    evenly in log(h) (as many frames between 1 and 2 m as between 10 and 20 m) and yaw through a
    full turn. The camera looks at the pad's centre from high up and at the ArUco plate below
    2.5 m (blended up to 5 m), so the plate is in view close to the pad whatever the lens and the
    lever arm; it wanders off that aim point by 3 % of the height."""
    rng = np.random.default_rng([seed, 17])
    ph = float(rng.uniform(0, 2 * math.pi))
    duration_s = n_frames / RATE_HZ
    plate = pad.aruco_markers()
    plate_xy = np.array([plate[0].x_m, plate[0].y_m]) if plate else np.zeros(2)
    centre_xy = np.mean([[m.x_m, m.y_m] for m in pad.markers], axis=0)
    lever = np.asarray(lever_arm_m, dtype=float)[:2]

    def f(t: float) -> VehiclePose:
        u = min(1.0, t / max(duration_s - 1.0 / RATE_HZ, 1e-9))
        h = h0_m * (h1_m / h0_m) ** u
        yaw = ph + 2 * math.pi * u
        w = float(np.clip((5.0 - h) / 2.5, 0.0, 1.0))
        aim = w * plate_xy + (1 - w) * centre_xy
        aim = aim + 0.03 * h * np.array([math.sin(1.3 * t + ph), math.cos(0.9 * t)])
        c, s = math.cos(yaw), math.sin(yaw)
        body = aim - np.array([c * lever[0] - s * lever[1], s * lever[0] + c * lever[1]])
        r, p = _wobble(t, ph, math.radians(1.5))
        return VehiclePose(x_m=float(body[0]), y_m=float(body[1]), z_m=-h, roll_rad=r, pitch_rad=p,
                           yaw_rad=math.atan2(s, c))

    return Scenario(name="matrix", duration_s=duration_s, trajectory=f, pad_info=pad,
                    description=f"descent {h0_m:g} -> {h1_m:g} m (log-spaced), yaw through 360 deg")


def with_polarity(pad: PadInfo, polarity: Polarity) -> PadInfo:
    """The same pad with every marker of the given polarity (cold: faces below the ground)."""
    return pad.model_copy(update={"markers": [m.model_copy(update={"polarity": polarity}) for m in pad.markers],
                                  "pad_id": f"{pad.pad_id}-{polarity.value.lower()}"})


def alt_pad_info(polarity: Polarity = Polarity.HOT) -> PadInfo:
    """A second geometry: a 15 cm ArUco plate (DICT_4X4_50 id 7) near the middle and three 5 cm
    blobs at other places than the paper's, none of the distances centre -> blob alike."""
    return PadInfo(pad_id="pad-alt", name="tland pad, 15 cm plate", site=Site(lat_deg=0.0, lon_deg=0.0),
                   markers=[Marker(marker_id=0, kind=MarkerKind.ARUCO, x_m=-0.05, y_m=0.05, size_m=0.15, margin_m=0.015,
                                   aruco_dictionary="DICT_4X4_50", aruco_id=7, polarity=polarity),
                            Marker(marker_id=1, kind=MarkerKind.BLOB, x_m=0.44, y_m=-0.30, size_m=0.05, polarity=polarity),
                            Marker(marker_id=2, kind=MarkerKind.BLOB, x_m=0.22, y_m=0.44, size_m=0.05, polarity=polarity),
                            Marker(marker_id=3, kind=MarkerKind.BLOB, x_m=-0.40, y_m=-0.44, size_m=0.05,
                                   polarity=polarity)],
                   notes="issue 16 matrix: another geometry (15 cm plate, 5 cm blobs elsewhere)")


def marker_temps(pad: PadInfo, background_c: float = BACKGROUND_C, contrast_k: float = CONTRAST_K) -> dict[int, float]:
    return {m.marker_id: background_c + (contrast_k if m.polarity is Polarity.HOT else -contrast_k) for m in pad.markers}


def attitude_bias_rad(seed: int, noise: SensorNoiseModel | None = None,
                      rng: np.random.Generator | None = None) -> tuple[float, float]:
    """The constant (roll, pitch) error of a run's attitude readings (the direction is seeded)."""
    noise = noise or SensorNoiseModel()
    rng = rng if rng is not None else np.random.default_rng([seed, 11])
    bias_dir = rng.uniform(0, 2 * math.pi)
    return noise.att_bias_rad * math.cos(bias_dir), noise.att_bias_rad * math.sin(bias_dir)


def samples(scn: Scenario, seed: int = 0, noise: SensorNoiseModel | None = None) -> Iterator[Sample]:
    """Truth and sensor readings for every frame, deterministic for the seed."""
    noise = noise or SensorNoiseModel()
    rng = np.random.default_rng([seed, 11])
    b_roll, b_pitch = attitude_bias_rad(seed, noise, rng)
    for k in range(scn.n_frames):
        t = k / scn.rate_hz
        pose = scn.trajectory(t)
        h = pose.height_m
        frozen = any(a <= t < b for a, b in scn.freeze_intervals_s)
        yield Sample(index=k, t_s=t, pose=pose,
                     roll_meas_rad=pose.roll_rad + b_roll + noise.att_noise_rad * float(rng.standard_normal()),
                     pitch_meas_rad=pose.pitch_rad + b_pitch + noise.att_noise_rad * float(rng.standard_normal()),
                     height_meas_m=h + (noise.radar_sigma_m + noise.radar_sigma_rel * h) * float(rng.standard_normal()),
                     frozen=frozen)


def frames(scn: Scenario, camera: CameraModel, seed: int = 0, noise: SensorNoiseModel | None = None,
           render_config: RenderConfig | None = None) -> Iterator[tuple[Sample, np.ndarray]]:
    """Rendered frames with their samples; a frozen camera repeats its last frame."""
    noise = noise or SensorNoiseModel()
    cfg = render_config or RenderConfig(netd_k=noise.netd_k)
    cfg = replace(cfg, clutter=tuple(cfg.clutter) + scn.clutter,
                  ground_texture_k=max(cfg.ground_texture_k, scn.ground_texture_k))
    renderer = ThermalRenderer(camera, scn.pad_info, cfg, seed=seed)
    temps = marker_temps(scn.pad_info)
    last: np.ndarray | None = None
    for s in samples(scn, seed, noise):
        if s.frozen and last is not None:
            img = last
        else:
            img = renderer.render(s.pose, temps, BACKGROUND_C)
        last = img
        yield s, img


def write_recording(scn: Scenario, out: Path, camera: CameraModel, seed: int = 0,
                    noise: SensorNoiseModel | None = None, max_frames: int | None = None, every: int = 1,
                    eight_bit: bool = False) -> int:
    noise = noise or SensorNoiseModel()
    meta = {"scenario": scn.name, "description": scn.description, "seed": seed, "noise": noise.describe(),
            "rate_hz": scn.rate_hz, "written_by": "tland render-sequence"}
    n = 0
    with RecordingWriter(out, camera, scn.pad_info, meta=meta) as w:
        for s, img in frames(scn, camera, seed, noise):
            if s.index % every:
                continue
            if max_frames is not None and n >= max_frames:
                break
            if eight_bit:
                img = agc_8bit(img)
            p = s.pose
            w.write(img, t_s=s.t_s, roll_rad=s.roll_meas_rad, pitch_rad=s.pitch_meas_rad, height_m=s.height_meas_m,
                    truth=Truth(x_m=p.x_m, y_m=p.y_m, z_m=p.z_m, yaw_rad=p.yaw_rad, roll_rad=p.roll_rad,
                                pitch_rad=p.pitch_rad))
            n += 1
    return n


def main(argv: list[str]) -> int:
    from protocol import clikit

    ap = clikit.parser("tland render-sequence",
                                 description="Render a thermal recording of one of the paper's scenarios (open loop). "
                                             "Writes camera.json, pad.json, telemetry.csv (with truth) and frames/*.png. "
                                             "Noise model: " + SensorNoiseModel().describe() + ".")
    ap.add_argument("--scenario", required=True, choices=SCENARIO_NAMES, help="the scenario to render")
    ap.add_argument("--out", type=Path, metavar="DIR",
                    help=f"output directory (aruco-range: one sub-directory per size); printed at start "
                         f"(default: {clikit.default_out('recordings')}/SCENARIO)")
    ap.add_argument("--camera", type=Path, help="camera JSON (default: Boson 640, 8.7 mm lens, nadir)")
    ap.add_argument("--pad", type=Path, help="PadInfo JSON (default: the paper's pad)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the trajectory and the sensor noise")
    ap.add_argument("--max-frames", type=clikit.positive_int, default=None, metavar="N",
                    help="stop after this many frames (default: the whole scenario)")
    ap.add_argument("--every", type=clikit.positive_int, default=1, metavar="N", help="keep every N-th frame")
    ap.add_argument("--8bit", dest="eight_bit", action="store_true", help="write 8-bit AGC frames instead of 16-bit counts")
    clikit.add_json(ap, "the scenario, frame count and directory")
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = clikit.default_out("recordings", args.scenario)
    try:
        camera = CameraModel.from_json(args.camera) if args.camera else boson640()
        pad = parse(PadInfo, args.pad.read_bytes()) if args.pad else None
    except (OSError, ValueError, MessageValidationError) as exc:
        print(f"tland render-sequence: {exc}", file=sys.stderr)
        return 2
    with clikit.JsonOutput(args.json) as out:
        clikit.announce("tland render-sequence", "the recording", args.out)
        rec = _render(args, camera, pad)
        out.emit(rec)
    return 0


def _render(args: argparse.Namespace, camera: CameraModel, pad: PadInfo | None) -> dict:
    if args.scenario == "aruco-range":
        total = 0
        for size in ARUCO_RANGE_SIZES_M:
            scn = make_scenario("aruco-range", args.seed, aruco_size_m=size)
            n = write_recording(scn, args.out / scn.name, camera, args.seed, max_frames=args.max_frames,
                                every=args.every, eight_bit=args.eight_bit)
            print(f"{scn.name}: {n} frames -> {args.out / scn.name}")
            total += n
        return {"scenario": args.scenario, "frames": total, "out": str(args.out)}
    scn = make_scenario(args.scenario, args.seed, pad)
    n = write_recording(scn, args.out, camera, args.seed, max_frames=args.max_frames, every=args.every,
                        eight_bit=args.eight_bit)
    print(f"{scn.name}: {n} frames ({scn.description}) -> {args.out}")
    return {"scenario": scn.name, "frames": n, "out": str(args.out)}
