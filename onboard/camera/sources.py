"""Camera sources: where thermal frames come from, each stamped at capture on the process clock.

    open_source(spec, clock=..., zenoh_session=None, time_map=None) -> FrameSource
        "v4l2:/dev/video0" or "/dev/video0"   UVC/V4L2 thermal camera (FLIR Boson: 16-bit Y16)
        "replay:DIR"                           a recording (onboard.recording layout) or a directory of PNGs
        "zenoh:KEY" or "sim:VEHICLE_ID"        frames published on Zenoh (what tland sim-fc sends)

    source.read(timeout_s) -> Frame | None    the newest frame (older ones are dropped, never queued)

V4L2 (Boson over UVC): the capture is opened with the V4L2 backend, fourcc ``Y16 `` and
``CAP_PROP_CONVERT_RGB = 0`` so OpenCV hands over the raw 16-bit counts instead of an 8-bit RGB
rendering, and ``CAP_PROP_BUFFERSIZE = 1`` so a slow consumer gets the latest frame instead of one
half a second old from the driver's queue. The Boson freezes its output during a flat-field
correction (FFC, about every few minutes and on temperature change): identical consecutive frames
are flagged ``frozen`` so perception does not take a stale image for a new view.

Zenoh frames (binary, little-endian): ``b"TLF1"``, uint16 width, height, uint16 bits (16),
uint16 flags, int64 frame index, float64 exposure time (seconds on the *sender's* clock), then
width*height uint16 pixels row-major. ``time_map`` converts the sender's clock to ours (the
simulator stamps with its own boot time; the MAVLink TIMESYNC offset maps it).
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from onboard.camera.errors import CameraError

FRAME_MAGIC = b"TLF1"
_HDR = struct.Struct("<4sHHHHqd")


@dataclass(frozen=True, kw_only=True)
class Frame:
    image: np.ndarray
    """uint16 counts, (height, width)."""
    t_capture_s: float
    """Exposure time on this process's clock."""
    index: int
    frozen: bool = False
    """Identical to the previous frame (FFC in progress or a stuck pipeline)."""


class FrameSource:
    name = "source"

    def read(self, timeout_s: float = 0.5) -> Frame | None:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def encode_frame_message(image: np.ndarray, *, index: int, t_exposure_s: float) -> bytes:
    img = np.ascontiguousarray(image, dtype="<u2")
    if img.ndim != 2:
        raise CameraError(f"frame must be 2-D, got shape {img.shape}")
    h, w = img.shape
    return _HDR.pack(FRAME_MAGIC, w, h, 16, 0, int(index), float(t_exposure_s)) + img.tobytes()


def decode_frame_message(data: bytes) -> tuple[np.ndarray, int, float]:
    """``(image, index, t_exposure_s)``; raises CameraError on anything malformed."""
    if len(data) < _HDR.size:
        raise CameraError(f"frame message of {len(data)} bytes is shorter than its header")
    magic, w, h, bits, _flags, index, t = _HDR.unpack_from(data, 0)
    if magic != FRAME_MAGIC or bits != 16:
        raise CameraError("not a tland frame message (magic/bits)")
    need = _HDR.size + 2 * w * h
    if len(data) != need:
        raise CameraError(f"frame message {w}x{h} needs {need} bytes, got {len(data)}")
    img = np.frombuffer(data, dtype="<u2", offset=_HDR.size).reshape(h, w)
    return img, int(index), float(t)


class _FreezeDetector:
    def __init__(self) -> None:
        self._prev: np.ndarray | None = None

    def check(self, img: np.ndarray) -> bool:
        frozen = self._prev is not None and self._prev.shape == img.shape and np.array_equal(self._prev, img)
        self._prev = img
        return frozen


class ZenohFrameSource(FrameSource):
    """Subscribes to a frame topic; keeps only the newest frame (a one-slot buffer)."""

    name = "zenoh"

    def __init__(self, session: object, key: str, *, clock: Callable[[], float],
                 time_map: Callable[[float], float] | None = None) -> None:
        self.key = key
        self._clock = clock
        self._time_map = time_map
        self._cv = threading.Condition()
        self._latest: Frame | None = None
        self._freeze = _FreezeDetector()
        self.received = 0
        self.dropped = 0
        self.bad = 0
        self._sub = session.declare_subscriber(key, self._on_sample)

    def set_time_map(self, fn: Callable[[float], float] | None) -> None:
        self._time_map = fn

    def _on_sample(self, sample: object) -> None:
        try:
            img, index, t_sender = decode_frame_message(sample.payload.to_bytes())
        except CameraError:
            self.bad += 1
            return
        t = self._time_map(t_sender) if self._time_map is not None else self._clock()
        frame = Frame(image=img, t_capture_s=t, index=index, frozen=self._freeze.check(img))
        with self._cv:
            if self._latest is not None:
                self.dropped += 1
            self._latest = frame
            self.received += 1
            self._cv.notify_all()

    def read(self, timeout_s: float = 0.5) -> Frame | None:
        with self._cv:
            if self._latest is None:
                self._cv.wait(timeout_s)
            frame, self._latest = self._latest, None
            return frame

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except Exception:  # noqa: BLE001 - zenoh raises its own types on a closed session
            pass


class V4l2Source(FrameSource):
    """A UVC/V4L2 thermal camera delivering 16-bit Y16 frames."""

    name = "v4l2"

    def __init__(self, device: str, *, clock: Callable[[], float], width: int | None = None,
                 height: int | None = None, fps: float | None = None) -> None:
        self.device = device
        self._clock = clock
        cap = cv2.VideoCapture(device, cv2.CAP_V4L2)
        if not cap.isOpened():
            raise CameraError(f"cannot open V4L2 camera {device}")
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc("Y", "1", "6", " "))
        cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        if width:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        if fps:
            cap.set(cv2.CAP_PROP_FPS, fps)
        self._cap = cap
        self._freeze = _FreezeDetector()
        self._index = 0

    def read(self, timeout_s: float = 0.5) -> Frame | None:
        if not self._cap.grab():
            return None
        t = self._clock()  # stamp at the grab, before the (slow) retrieve
        ok, img = self._cap.retrieve()
        if not ok or img is None:
            return None
        img = np.asarray(img)
        if img.dtype != np.uint16:
            if img.ndim == 2 and img.dtype == np.uint8 and img.shape[1] % 2 == 0:
                img = img.view("<u2")  # some backends return Y16 as bytes
            else:
                raise CameraError(f"{self.device} did not deliver 16-bit Y16 frames (got {img.dtype} {img.shape})")
        if img.ndim == 3:
            img = img[:, :, 0]
        self._index += 1
        return Frame(image=img, t_capture_s=t, index=self._index, frozen=self._freeze.check(img))

    def close(self) -> None:
        self._cap.release()


class ReplaySource(FrameSource):
    """Frames of a recording, paced on the clock.

    ``DIR`` is either a tland recording (``frames/NNNNNN.png`` + ``telemetry.csv``, see
    onboard.recording: frames are replayed at the recorded ``t_s`` spacing) or any directory of
    16-bit PNGs in name order, replayed at ``rate_hz``.
    """

    name = "replay"

    def __init__(self, directory: str | Path, *, clock: Callable[[], float], rate_hz: float = 10.0,
                 loop: bool = False) -> None:
        self.directory = Path(directory)
        if not rate_hz > 0:
            raise CameraError(f"replay rate must be > 0, got {rate_hz}")
        self._dt: list[float] | None = None
        frames_dir = self.directory / "frames"
        telemetry = self.directory / "telemetry.csv"
        if frames_dir.is_dir() and telemetry.exists():
            import csv

            with open(telemetry, newline="") as f:
                rows = list(csv.DictReader(f))
            try:
                self._files = [frames_dir / f"{int(r['frame']):06d}.png" for r in rows]
                t = [float(r["t_s"]) for r in rows]
            except (KeyError, ValueError) as exc:
                raise CameraError(f"{telemetry}: needs t_s and frame columns ({exc})") from exc
            self._dt = [max(0.0, b - a) for a, b in zip(t, t[1:])] + [1.0 / rate_hz]
        else:
            self._files = sorted(self.directory.glob("*.png"))
        if not self._files:
            raise CameraError(f"recording {self.directory} has no PNG frames")
        self._clock = clock
        self._period_s = 1.0 / rate_hz
        self._loop = loop
        self._i = 0
        self._next_t = clock()
        self._freeze = _FreezeDetector()

    def read(self, timeout_s: float = 0.5) -> Frame | None:
        if self._i >= len(self._files):
            if not self._loop:
                return None
            self._i = 0
        now = self._clock()
        if now < self._next_t:
            wait = self._next_t - now
            if wait > timeout_s:
                return None
            sleep = getattr(self._clock, "sleep", None)
            (sleep or threading.Event().wait)(wait)
        path = self._files[self._i]
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise CameraError(f"cannot read {path}")
        t = self._clock()
        period = self._dt[self._i] if self._dt is not None else self._period_s
        self._next_t = max(self._next_t + period, t)
        self._i += 1
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        return Frame(image=img.astype(np.uint16, copy=False), t_capture_s=t, index=self._i,
                     frozen=self._freeze.check(img))

    @property
    def remaining(self) -> int:
        return len(self._files) - self._i


def open_source(spec: str, *, clock: Callable[[], float], zenoh_session: object | None = None,
                time_map: Callable[[float], float] | None = None, rate_hz: float = 10.0) -> FrameSource:
    """Open a camera source from its command-line spec (see the module docstring)."""
    from protocol.keys import sim_vehicle_camera

    if spec.startswith("v4l2:"):
        return V4l2Source(spec[len("v4l2:"):], clock=clock)
    if spec.startswith("/dev/video"):
        return V4l2Source(spec, clock=clock)
    if spec.startswith("replay:"):
        return ReplaySource(spec[len("replay:"):], clock=clock, rate_hz=rate_hz)
    if spec.startswith("zenoh:") or spec.startswith("sim:"):
        if zenoh_session is None:
            raise CameraError(f"camera source {spec} needs a Zenoh session")
        key = spec[len("zenoh:"):] if spec.startswith("zenoh:") else sim_vehicle_camera(spec[len("sim:"):])
        return ZenohFrameSource(zenoh_session, key, clock=clock, time_map=time_map)
    raise CameraError(f"unknown camera source {spec!r}: expected v4l2:/dev/videoN, replay:DIR, zenoh:KEY or sim:VEHICLE_ID")
