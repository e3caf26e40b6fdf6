"""The range scale of the radar, from the mmWave demo's CLI configuration (TI ``.cfg``).

The demo's range FFT spreads the ``N`` ADC samples of one chirp over ``N_fft`` bins, the next
power of two of ``N`` (zero padded, as the SDK's demo does). With ``fs`` the ADC sample rate and
``S`` the frequency slope:

    range resolution   dR    = c * fs / (2 * S * N)          (m; the chirp's own resolution)
    bin spacing        d_bin = c * fs / (2 * S * N_fft)      (m per range-profile bin / rangeIdx)
    maximum range      R_max = d_bin * N_fft = c * fs / (2 * S)   (the IF bandwidth fs maps to it)

``profileCfg`` fields (SDK 1.x-3.x, same order): profileId startFreq_GHz idleTime_us
adcStartTime_us rampEndTime_us txOutPower txPhaseShifter freqSlope_MHz_per_us txStartTime_us
numAdcSamples digOutSampleRate_ksps hpfCornerFreq1 hpfCornerFreq2 rxGain. ``frameCfg``:
chirpStartIdx chirpEndIdx numLoops numFrames framePeriodicity_ms triggerSelect frameTriggerDelay.
``compRangeBiasAndRxChanPhase``: rangeBias_m first (subtracted from the points' range only).

A configuration this module cannot interpret (no profileCfg, two profiles with different range
scales, a field that is not a number or out of range) is refused with :class:`RadarConfigError`
naming the file, line and field.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from onboard.radar.errors import RadarConfigError

C_MPS = 299_792_458.0

_PROFILE_FIELDS = ("profileId", "startFreq", "idleTime", "adcStartTime", "rampEndTime", "txOutPower",
                   "txPhaseShifter", "freqSlopeConst", "txStartTime", "numAdcSamples", "digOutSampleRate",
                   "hpfCornerFreq1", "hpfCornerFreq2", "rxGain")
_FRAME_FIELDS = ("chirpStartIdx", "chirpEndIdx", "numLoops", "numFrames", "framePeriodicity", "triggerSelect",
                 "frameTriggerDelay")


@dataclass(frozen=True, kw_only=True)
class ChirpProfile:
    """What the range scale needs from one ``profileCfg`` (+ ``frameCfg``) line."""

    start_freq_ghz: float
    idle_time_us: float
    adc_start_time_us: float
    ramp_end_time_us: float
    slope_mhz_per_us: float
    adc_samples: int
    sample_rate_ksps: float
    frame_period_ms: float | None = None
    range_bias_m: float = 0.0
    """``compRangeBiasAndRxChanPhase``'s rangeBias: the demo subtracts it from the points' range,
    not from the range profile."""
    source: str = ""

    @property
    def range_fft_len(self) -> int:
        """Range-profile length: the next power of two of the ADC samples (the demo's range FFT)."""
        return 1 << (self.adc_samples - 1).bit_length()

    @property
    def range_resolution_m(self) -> float:
        return C_MPS * self.sample_rate_ksps * 1e3 / (2.0 * self.slope_mhz_per_us * 1e12 * self.adc_samples)

    @property
    def range_bin_m(self) -> float:
        return C_MPS * self.sample_rate_ksps * 1e3 / (2.0 * self.slope_mhz_per_us * 1e12 * self.range_fft_len)

    @property
    def max_range_m(self) -> float:
        return self.range_bin_m * self.range_fft_len

    @property
    def bandwidth_mhz(self) -> float:
        """Swept bandwidth during sampling: slope * N / fs."""
        return self.slope_mhz_per_us * self.adc_samples / (self.sample_rate_ksps * 1e-3)


def _number(where: str, name: str, text: str, *, integer: bool = False) -> float:
    try:
        return int(text) if integer else float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise RadarConfigError(f"{where}: {name} must be {kind}, got {text!r}") from None


def parse_profile(lines: list[str] | str | Path, *, name: str = "") -> ChirpProfile:
    """The chirp profile of a demo configuration: a path, or its lines (comments ``%`` allowed)."""
    if isinstance(lines, (str, Path)) and not (isinstance(lines, str) and "\n" in lines):
        path = Path(lines)
        name = name or str(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise RadarConfigError(f"{path}: cannot read the radar configuration: {exc}") from exc
        lines = text.splitlines()
    elif isinstance(lines, str):
        lines = lines.splitlines()
    name = name or "radar configuration"
    profiles: list[ChirpProfile] = []
    frame_ms: float | None = None
    bias_m = 0.0
    for no, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("%"):
            continue
        words = line.split()
        cmd, args = words[0], words[1:]
        if cmd == "profileCfg":
            where = f"{name} line {no} (profileCfg)"
            if len(args) < len(_PROFILE_FIELDS):
                raise RadarConfigError(f"{where}: needs {len(_PROFILE_FIELDS)} fields "
                                       f"({' '.join(_PROFILE_FIELDS)}), got {len(args)}")
            v = {f: a for f, a in zip(_PROFILE_FIELDS, args)}
            prof = ChirpProfile(
                start_freq_ghz=_number(where, "startFreq", v["startFreq"]),
                idle_time_us=_number(where, "idleTime", v["idleTime"]),
                adc_start_time_us=_number(where, "adcStartTime", v["adcStartTime"]),
                ramp_end_time_us=_number(where, "rampEndTime", v["rampEndTime"]),
                slope_mhz_per_us=_number(where, "freqSlopeConst", v["freqSlopeConst"]),
                adc_samples=int(_number(where, "numAdcSamples", v["numAdcSamples"], integer=True)),
                sample_rate_ksps=_number(where, "digOutSampleRate", v["digOutSampleRate"]),
                source=f"{name} line {no}")
            _check_profile(where, prof)
            profiles.append(prof)
        elif cmd == "compRangeBiasAndRxChanPhase":
            if not args:
                raise RadarConfigError(f"{name} line {no} (compRangeBiasAndRxChanPhase): needs rangeBias first")
            bias_m = _number(f"{name} line {no} (compRangeBiasAndRxChanPhase)", "rangeBias", args[0])
            if not abs(bias_m) < 1.0:
                raise RadarConfigError(f"{name} line {no} (compRangeBiasAndRxChanPhase): rangeBias must be within "
                                       f"+-1 m, got {args[0]}")
        elif cmd == "frameCfg":
            where = f"{name} line {no} (frameCfg)"
            if len(args) < 5:
                raise RadarConfigError(f"{where}: needs at least 5 fields ({' '.join(_FRAME_FIELDS[:5])}), got {len(args)}")
            frame_ms = _number(where, "framePeriodicity", args[4])
            if not frame_ms > 0.0:
                raise RadarConfigError(f"{where}: framePeriodicity must be > 0 ms, got {args[4]}")
    if not profiles:
        raise RadarConfigError(f"{name}: no profileCfg line: the range scale cannot be known")
    first = profiles[0]
    for other in profiles[1:]:
        if abs(other.range_bin_m - first.range_bin_m) > 1e-9 * first.range_bin_m:
            raise RadarConfigError(f"{other.source} (profileCfg): a second profile with range bin {other.range_bin_m:.5f} m "
                                   f"differs from {first.source}'s {first.range_bin_m:.5f} m (one range scale expected)")
    return ChirpProfile(**{**first.__dict__, "frame_period_ms": frame_ms, "range_bias_m": bias_m})


def _check_profile(where: str, p: ChirpProfile) -> None:
    if not 10.0 <= p.start_freq_ghz <= 100.0:
        raise RadarConfigError(f"{where}: startFreq must be in GHz (10..100), got {p.start_freq_ghz:g}")
    if p.slope_mhz_per_us <= 0.0:
        raise RadarConfigError(f"{where}: freqSlopeConst must be > 0 MHz/us (a down-chirp is not supported), "
                               f"got {p.slope_mhz_per_us:g}")
    if p.adc_samples < 2:
        raise RadarConfigError(f"{where}: numAdcSamples must be >= 2, got {p.adc_samples}")
    if p.sample_rate_ksps <= 0.0:
        raise RadarConfigError(f"{where}: digOutSampleRate must be > 0 ksps, got {p.sample_rate_ksps:g}")
    if p.ramp_end_time_us <= 0.0 or p.adc_start_time_us < 0.0 or p.idle_time_us < 0.0:
        raise RadarConfigError(f"{where}: idleTime/adcStartTime must be >= 0 and rampEndTime > 0 us, got "
                               f"{p.idle_time_us:g}/{p.adc_start_time_us:g}/{p.ramp_end_time_us:g}")
    sampling_us = p.adc_samples / (p.sample_rate_ksps * 1e-3)
    if p.adc_start_time_us + sampling_us > p.ramp_end_time_us * 1.0001:
        raise RadarConfigError(f"{where}: sampling ends after the ramp: adcStartTime {p.adc_start_time_us:g} us + "
                               f"numAdcSamples/digOutSampleRate {sampling_us:.2f} us > rampEndTime {p.ramp_end_time_us:g} us")
