"""The accelerometer's noise, measured on the pad before a takeoff.

tland's EKF predicts with the autopilot's IMU (HIGHRES_IMU or RAW_IMU) and weighs each camera fix
against that prediction: an EKF that takes the IMU for quieter than it is gates good fixes out as
outliers. PX4 v1.15.4 SIH adds 1.3 m/s^2 (std, y axis) to every accelerometer sample; against the
EKF's 0.03 m/s^2/sqrt(Hz) a third of the fixes of a hover at 0.8 m were refused, and the camera
counted as lost while it saw the plate. Standing on the pad with the motors off is the quietest an
IMU gets, so what is measured there is a lower bound of the noise in flight: the EKF takes the
larger of it and its configured value, never less.
"""

from __future__ import annotations

import math
import threading

import numpy as np

MIN_SAMPLES = 50


class ImuNoiseMeter:
    """Collects accelerometer samples (pass each :class:`onboard.link.mavlink.Imu` to :meth:`add`
    while :attr:`collecting`); :meth:`density` is the noisiest axis's standard deviation over the
    square root of the sample rate, m/s^2/sqrt(Hz) (white noise sampled at that rate)."""

    def __init__(self) -> None:
        self.collecting = False
        self._t: list[float] = []
        self._a: list[np.ndarray] = []
        self._lock = threading.Lock()

    def start(self) -> None:
        with self._lock:
            self._t, self._a = [], []
            self.collecting = True

    def add(self, imu) -> None:
        if not self.collecting:
            return
        with self._lock:
            self._t.append(float(imu.t_s))
            self._a.append(np.asarray(imu.accel_b_mps2, dtype=float))

    def stop(self) -> dict | None:
        """Stop collecting; the figures (None with fewer than :data:`MIN_SAMPLES` samples)."""
        with self._lock:
            self.collecting = False
            t, a = self._t, self._a
        if len(t) < MIN_SAMPLES or t[-1] <= t[0]:
            return None
        rate = (len(t) - 1) / (t[-1] - t[0])
        std = np.std(np.array(a), axis=0)
        return {"samples": len(t), "rate_hz": rate, "std_mps2": std.tolist(),
                "density_mps2_per_sqrt_hz": float(np.max(std)) / math.sqrt(rate)}
