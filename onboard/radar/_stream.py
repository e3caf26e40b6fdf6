"""Frame synchronisation on a byte stream that may be split anywhere, corrupted or cut.

The parser keeps a buffer, looks for the 8-byte magic word, checks the header, waits for
``totalPacketLen`` bytes and decodes the frame. Anything that does not decode is counted and
skipped: the parser moves one byte past the bad magic word and searches again, so one corrupted
frame costs that frame only. A frame that was cut short on the wire (lost bytes) is recognised by a
magic word inside its claimed length, and dropped in favour of the frame that starts there.
"""

from __future__ import annotations

from dataclasses import dataclass

from onboard.radar._tlv import MAGIC, MAX_FRAME_LEN, RadarFrame, parse_frame, parse_header
from onboard.radar.errors import RadarFormatError


@dataclass
class StreamCounters:
    frames: int = 0
    corrupt: int = 0
    truncated: int = 0
    discarded_bytes: int = 0
    last_error: str = ""


class FrameStream:
    """Feed raw bytes, get decoded :class:`RadarFrame` objects back; never raises on bad input."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.counters = StreamCounters()

    def feed(self, data: bytes, t_rx_s: float = 0.0) -> list[RadarFrame]:
        self._buf += data
        out: list[RadarFrame] = []
        while True:
            frame = self._next(t_rx_s)
            if frame is None:
                break
            out.append(frame)
        # Never let garbage without a magic word grow the buffer without bound.
        if len(self._buf) > 2 * MAX_FRAME_LEN:
            self._discard(len(self._buf) - len(MAGIC))
        return out

    def _discard(self, n: int) -> None:
        if n > 0:
            del self._buf[:n]
            self.counters.discarded_bytes += n

    def _next(self, t_rx_s: float) -> RadarFrame | None:
        while True:
            start = self._buf.find(MAGIC)
            if start < 0:
                # keep a possible partial magic word at the end
                self._discard(len(self._buf) - (len(MAGIC) - 1))
                return None
            self._discard(start)
            try:
                hdr = parse_header(self._buf)
            except RadarFormatError as exc:
                if "needs" in str(exc):
                    return None  # header not complete yet
                self._bad(str(exc))
                continue
            inner = self._buf.find(MAGIC, len(MAGIC), min(hdr.total_len, len(self._buf)))
            if inner > 0:
                self.counters.truncated += 1
                self.counters.last_error = f"frame {hdr.frame_number} cut short: next magic word at byte {inner}"
                self._discard(inner)
                continue
            if len(self._buf) < hdr.total_len:
                return None
            try:
                frame = parse_frame(memoryview(self._buf)[: hdr.total_len], t_rx_s=t_rx_s)
            except RadarFormatError as exc:
                self._bad(str(exc))
                continue
            self._discard(hdr.total_len)
            self.counters.discarded_bytes -= hdr.total_len  # a good frame is not discarded
            self.counters.frames += 1
            return frame

    def _bad(self, reason: str) -> None:
        self.counters.corrupt += 1
        self.counters.last_error = reason
        self._discard(1)  # step past this magic word and search again
