"""Recording format (simulated and real flights) and its reader/writer.

A recording is a directory::

    camera.json      CameraModel (onboard.camera.model docstring)
    pad.json         PadInfo (protocol.messages)
    telemetry.csv    one row per frame: t_s, frame, roll_rad, pitch_rad, height_m
                     (height_m = radar altimeter reading; roll/pitch = autopilot attitude at exposure)
                     optional truth of the body origin in P: x_m, y_m, z_m, yaw_rad
                     (and true_roll_rad, true_pitch_rad)
    frames/NNNNNN.png  16-bit (or 8-bit) grayscale, NNNNNN = the ``frame`` column
    meta.json        optional: what wrote it (scenario, seed, noise model)

Rows are in time order; a camera that froze repeats a frame's pixels in a new file (that is what
reached the computer), so a replay sees the same thing a flight did.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.camera.model import CameraModel
from protocol.errors import MessageValidationError
from protocol.messages import PadInfo, parse

REQUIRED_COLUMNS = ("t_s", "frame", "roll_rad", "pitch_rad", "height_m")
TRUTH_COLUMNS = ("x_m", "y_m", "z_m", "yaw_rad")
EXTRA_TRUTH_COLUMNS = ("true_roll_rad", "true_pitch_rad")


class RecordingError(Exception):
    """A recording directory is missing a part or has a malformed one (the message says which)."""


@dataclass(frozen=True, kw_only=True)
class Truth:
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    roll_rad: float | None = None
    pitch_rad: float | None = None

    @property
    def position_m(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])


@dataclass(frozen=True, kw_only=True)
class RecordedFrame:
    t_s: float
    frame: int
    roll_rad: float
    pitch_rad: float
    height_m: float
    truth: Truth | None
    path: Path

    def load(self) -> np.ndarray:
        img = cv2.imread(str(self.path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise RecordingError(f"{self.path}: cannot read the PNG")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        return img


def frame_path(root: Path, frame: int) -> Path:
    return root / "frames" / f"{frame:06d}.png"


class RecordingWriter:
    """Writes a recording; use as a context manager (``close`` flushes telemetry.csv)."""

    def __init__(self, root: str | Path, camera: CameraModel, pad_info: PadInfo, *, with_truth: bool = True,
                 meta: dict[str, Any] | None = None) -> None:
        self.root = Path(root)
        (self.root / "frames").mkdir(parents=True, exist_ok=True)
        camera.to_json(self.root / "camera.json")
        (self.root / "pad.json").write_text(pad_info.model_dump_json(indent=2) + "\n")
        if meta is not None:
            (self.root / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
        self._with_truth = with_truth
        cols = list(REQUIRED_COLUMNS) + (list(TRUTH_COLUMNS) + list(EXTRA_TRUTH_COLUMNS) if with_truth else [])
        self._file = open(self.root / "telemetry.csv", "w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(cols)
        self._next = 0

    def write(self, image: np.ndarray, *, t_s: float, roll_rad: float, pitch_rad: float, height_m: float,
              truth: Truth | None = None) -> int:
        idx = self._next
        self._next += 1
        if image.dtype not in (np.uint8, np.uint16) or image.ndim != 2:
            raise RecordingError(f"frame {idx}: need a 2-D uint8/uint16 image, got {image.dtype} {image.shape}")
        if not cv2.imwrite(str(frame_path(self.root, idx)), image, [cv2.IMWRITE_PNG_COMPRESSION, 3]):
            raise RecordingError(f"frame {idx}: cannot write {frame_path(self.root, idx)}")
        row: list[Any] = [f"{t_s:.6f}", idx, f"{roll_rad:.8f}", f"{pitch_rad:.8f}", f"{height_m:.5f}"]
        if self._with_truth:
            if truth is None:
                row += [""] * (len(TRUTH_COLUMNS) + len(EXTRA_TRUTH_COLUMNS))
            else:
                row += [f"{truth.x_m:.6f}", f"{truth.y_m:.6f}", f"{truth.z_m:.6f}", f"{truth.yaw_rad:.8f}",
                        "" if truth.roll_rad is None else f"{truth.roll_rad:.8f}",
                        "" if truth.pitch_rad is None else f"{truth.pitch_rad:.8f}"]
        self._csv.writerow(row)
        return idx

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Recording:
    """Reads a recording directory; frames are loaded lazily, one at a time."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise RecordingError(f"{self.root}: not a directory")
        for part in ("camera.json", "pad.json", "telemetry.csv"):
            if not (self.root / part).is_file():
                raise RecordingError(f"{self.root}: {part} is missing")
        self.camera = CameraModel.from_json(self.root / "camera.json")
        try:
            self.pad_info = parse(PadInfo, (self.root / "pad.json").read_bytes())
        except MessageValidationError as exc:
            raise RecordingError(f"{self.root / 'pad.json'}: {exc}") from None
        meta = self.root / "meta.json"
        self.meta: dict[str, Any] = json.loads(meta.read_text()) if meta.is_file() else {}
        self._rows = self._read_rows()

    def _read_rows(self) -> list[RecordedFrame]:
        path = self.root / "telemetry.csv"
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            cols = reader.fieldnames or []
            missing = [c for c in REQUIRED_COLUMNS if c not in cols]
            if missing:
                raise RecordingError(f"{path}: missing column(s) {', '.join(missing)}")
            has_truth = all(c in cols for c in TRUTH_COLUMNS)
            rows = []
            for line, r in enumerate(reader, start=2):
                try:
                    frame = int(r["frame"])
                    vals = {k: float(r[k]) for k in ("t_s", "roll_rad", "pitch_rad", "height_m")}
                except (TypeError, ValueError) as exc:
                    raise RecordingError(f"{path}:{line}: bad number ({exc})") from None
                truth = None
                if has_truth and all(r.get(c) not in (None, "") for c in TRUTH_COLUMNS):
                    try:
                        t = {c: float(r[c]) for c in TRUTH_COLUMNS}
                        extra = {c: (float(r[c]) if r.get(c) not in (None, "") else None) for c in EXTRA_TRUTH_COLUMNS}
                    except ValueError as exc:
                        raise RecordingError(f"{path}:{line}: bad truth value ({exc})") from None
                    truth = Truth(**t, roll_rad=extra["true_roll_rad"], pitch_rad=extra["true_pitch_rad"])
                rows.append(RecordedFrame(frame=frame, truth=truth, path=frame_path(self.root, frame), **vals))
        return rows

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def has_truth(self) -> bool:
        return any(r.truth is not None for r in self._rows)

    def rows(self) -> list[RecordedFrame]:
        return list(self._rows)

    def __iter__(self) -> Iterator[tuple[RecordedFrame, np.ndarray]]:
        for r in self._rows:
            yield r, r.load()


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
