"""Modbus RTU master for the pad firmware (pymodbus async serial client over pyserial).

:class:`FirmwareLink` is the thin boundary: one method per thing the service does on the bus,
values in engineering units through :mod:`protocol.regmap` (the map in
``protocol/registers.toml`` is the only source of addresses and scales), every pymodbus or
serial failure translated to :class:`~pad_service.errors.PadLinkError`.

    link = FirmwareLink(port="/dev/ttyUSB0", baudrate=115200, device_id=1, timeout_s=0.25)
    await link.connect()
    status = await link.read_status()            # one FC 04 of the 80-register status block
    await link.heartbeat(n)                      # feeds the firmware watchdog
    await link.write_plan(plan, reference_temp_c=bg)   # FC 16 per channel + globals
    await link.clear_faults()                    # mask 0xFFFF
    plant = await link.read_sim_state()          # padfw-sim only (host build)

Line noise is handled here: a reply that fails its CRC or framing is noticed as soon as a
reply's worth of bytes has arrived without a valid frame (not after the timeout), and the
request is sent again, up to ``retries`` times (reads and writes alike: every write the service
makes is idempotent). :attr:`FirmwareLink.counters` counts CRC/framing errors, timeouts and
retries. What still fails raises :class:`~pad_service.errors.PadLinkNoise`: the caller skips that
poll, it does not reconnect. A frame is accepted only with a valid CRC-16 (pymodbus), the
expected function code and register count; CRC-16 catches every corruption of an odd number
of bits and every burst up to 16 bits.

Reconnection with backoff is the caller's loop (:class:`pad_service.service.PadService`): after
a port error (or noise that lasts past the stale bound) the link is closed and reopened, so a
port that vanished (USB unplugged, padfw-sim restarted behind a stable symlink) is found again.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from typing import Any

from pymodbus.client import AsyncModbusSerialClient
from pymodbus.exceptions import ModbusException
from pymodbus.framer import FramerRTU

from pad_service.budget import BudgetPlan
from pad_service.errors import PadLinkError, PadLinkExceptionReply, PadLinkNoise
from protocol.errors import RegisterMapError
from protocol.messages import Polarity
from protocol.regmap import RegisterMap, load_register_map

MODBUS_EXCEPTIONS = {1: "illegal function", 2: "illegal data address", 3: "illegal data value", 4: "server device failure"}
DEFAULT_RETRIES = 5
RETRY_WINDOW_TIMEOUTS = 2.0  # no new attempt after this many timeouts' worth of time on one request
WRITE_REPLY_BYTES = 8  # FC 06 / FC 16 echo: id, fc, address, value|count, crc
EXCEPTION_REPLY_BYTES = 5
LATE_REPLY_S = 0.02


class _BadFrame(Exception):
    """A reply's worth of bytes arrived and none of it is a valid frame (CRC or framing error)."""


@dataclasses.dataclass
class LinkCounters:
    """Since the service started (kept across reconnects)."""

    requests: int = 0
    crc_errors: int = 0
    """Replies that arrived whole but failed the CRC or framing check."""
    timeouts: int = 0
    """Requests with no (complete) reply within the timeout."""
    retries: int = 0
    """Requests sent again after one of the above."""
    failed: int = 0
    """Requests that failed after all their retries."""

    def snapshot(self) -> dict[str, int]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ChannelReading:
    channel: int
    face_temp_c: float | None
    sink_temp_c: float | None
    target_temp_c: float | None
    contrast_k: float | None
    duty_permille: int
    current_a: float
    power_w: float
    power_alloc_w: float
    faults: tuple[str, ...]
    state: str


@dataclasses.dataclass(frozen=True, kw_only=True)
class FirmwareStatus:
    fw_state: str
    faults: tuple[str, ...]
    total_power_w: float
    power_limit_active_w: float
    supply_v: float
    uptime_s: int
    control_ticks: int
    watchdog_left_s: float
    heartbeat_count: int
    channels: tuple[ChannelReading, ...]

    def channel(self, n: int) -> ChannelReading:
        for c in self.channels:
            if c.channel == n:
                return c
        raise KeyError(n)


@dataclasses.dataclass(frozen=True, kw_only=True)
class FirmwareInfo:
    version: str
    regmap_version: int
    channel_count: int
    reset_reason: str
    has_sim_blocks: bool
    bus_crc_errors: int
    bus_garbage: int


@dataclasses.dataclass(frozen=True, kw_only=True)
class SimPlant:
    sim_time_s: float
    ambient_c: float
    background_c: float
    time_scale: float
    face_temp_c: dict[int, float]
    sink_temp_c: dict[int, float]
    current_a: dict[int, float]
    power_w: dict[int, float]

    @property
    def total_power_w(self) -> float:
        return sum(self.power_w.values())


def _opt(v: float | int) -> float | None:
    return None if isinstance(v, float) and math.isnan(v) else float(v)


class FirmwareLink:
    def __init__(self, *, port: str, baudrate: int = 115200, device_id: int = 1, timeout_s: float = 0.25,
                 regmap: RegisterMap | None = None, retries: int = DEFAULT_RETRIES):
        self.port = port
        self.baudrate = baudrate
        self.device_id = device_id
        self.timeout_s = timeout_s
        self.retries = retries
        self.rm = regmap or load_register_map()
        self.counters = LinkCounters()
        self._client: AsyncModbusSerialClient | None = None
        self._expect_bytes = 0  # length of the reply to the request in flight

    @property
    def connected(self) -> bool:
        return self._client is not None and self._client.connected

    async def connect(self) -> None:
        self.close()
        # reconnect_delay=0: no pymodbus background reconnects; the service's loop owns backoff.
        client = AsyncModbusSerialClient(self.port, baudrate=self.baudrate, bytesize=8, parity="N", stopbits=1,
                                         timeout=self.timeout_s, retries=0, reconnect_delay=0, name="padfw")
        try:
            ok = await client.connect()
        except (OSError, ModbusException, ValueError) as exc:
            client.close()
            raise PadLinkError(f"cannot open {self.port}: {exc}") from exc
        if not ok:
            client.close()
            raise PadLinkError(f"cannot open {self.port}")
        self._watch_frames(client)
        self._client = client

    def _watch_frames(self, client: AsyncModbusSerialClient) -> None:
        """Fail a request as soon as its reply has arrived corrupted. pymodbus alone waits for the
        timeout (a corrupted frame is just "not complete yet" to its framer) and closes the port
        itself after a few timeouts in a row; the retries and reconnects are this class's and the
        service's. Hooks pymodbus's transaction manager (3.10/3.11); without it the timeout
        still catches a corrupted reply, only later."""
        ctx = getattr(client, "ctx", None)
        original = getattr(ctx, "callback_data", None)
        if ctx is None or original is None or not hasattr(ctx, "response_future"):
            return
        if hasattr(ctx, "max_until_disconnect"):
            ctx.max_until_disconnect = ctx.count_until_disconnect = 1 << 30

        def callback_data(data: bytes, addr: Any = None) -> int:
            fut = ctx.response_future
            expect = self._expect_bytes
            if expect and not fut.done() and len(data) >= expect and not data[1] & 0x80:
                # A whole reply's worth: check its CRC here, in one pass (pymodbus's framer would
                # re-scan every offset and length of a bad frame, ~20 ms in Python per arrival).
                if not FramerRTU.check_CRC(data[:expect - 2], int.from_bytes(data[expect - 2:expect], "big")):
                    fut.set_exception(_BadFrame(f"{len(data)} bytes, CRC mismatch"))
                    return len(data)
            used = original(data, addr)
            if expect and not fut.done() and len(data) - used >= max(expect, EXCEPTION_REPLY_BYTES):
                fut.set_exception(_BadFrame(f"{len(data) - used} bytes without a valid frame"))
                return len(data)
            return used

        ctx.callback_data = callback_data

    def close(self) -> None:
        if self._client is not None:
            try:
                self._client.close()
            except Exception:  # closing a dead transport must never raise into the loop
                pass
            self._client = None

    # ---- raw access ---------------------------------------------------------------------------
    def _need(self) -> AsyncModbusSerialClient:
        if self._client is None or not self._client.connected:
            raise PadLinkError(f"not connected to {self.port}")
        return self._client

    async def _call(self, what: str, request: Any, reply_bytes: int) -> Any:
        """``request(client)`` makes the pymodbus coroutine; sent again on a corrupted or missing
        reply, up to ``retries`` times and while the request is younger than two timeouts."""
        c = self.counters
        c.requests += 1
        loop = asyncio.get_running_loop()
        give_up = loop.time() + self.timeout_s * RETRY_WINDOW_TIMEOUTS
        problem, attempts, rr = "", 0, None
        while True:
            if attempts and (attempts > self.retries or loop.time() > give_up):
                c.failed += 1
                raise PadLinkNoise(f"{what}: {problem} ({attempts} attempts)")
            if attempts:
                c.retries += 1
            attempts += 1
            client = self._need()
            self._expect_bytes = reply_bytes
            task = asyncio.ensure_future(request(client))
            # On shutdown the request is cancelled and pymodbus turns that into its own exception:
            # retrieve it, so asyncio does not report it as never retrieved.
            task.add_done_callback(lambda t: t.cancelled() or t.exception())
            try:
                rr = await asyncio.wait_for(task, timeout=self.timeout_s * 2 + 0.2)
            except _BadFrame as exc:
                c.crc_errors += 1
                problem = f"CRC or framing error ({exc})"
                continue
            except asyncio.TimeoutError:
                c.timeouts += 1
                problem = f"no reply within {self.timeout_s:g} s"
                await self._flush()
                continue
            except (ModbusException, OSError) as exc:
                if self._client is None or not self._client.connected:
                    raise PadLinkError(f"{what}: {exc}") from exc
                # pymodbus's own timeout (ModbusIOException "No response received"): the port is
                # still open, so it is noise, not a lost link
                c.timeouts += 1
                problem = f"no valid reply within {self.timeout_s:g} s"
                await self._flush()
                continue
            finally:
                self._expect_bytes = 0
            break
        if rr is None:
            raise PadLinkError(f"{what}: no reply")
        if rr.isError():
            code = int(getattr(rr, "exception_code", 0) or 0)
            raise PadLinkExceptionReply(f"{what}: Modbus exception {code} ({MODBUS_EXCEPTIONS.get(code, 'unknown')})", code)
        return rr

    async def _flush(self) -> None:
        """After a timeout: let a late reply arrive and drop it, so it cannot be taken for the
        reply to the next request (RTU frames carry no transaction id)."""
        await asyncio.sleep(LATE_REPLY_S)
        ctx = getattr(self._client, "ctx", None)
        if ctx is not None and hasattr(ctx, "recv_buffer"):
            ctx.recv_buffer = b""

    async def read_input(self, start: int, count: int) -> list[int]:
        rr = await self._call(f"read input {start:#06x}+{count}",
                              lambda c: c.read_input_registers(start, count=count, device_id=self.device_id), 5 + 2 * count)
        regs = list(rr.registers)
        if len(regs) != count:
            raise PadLinkError(f"read input {start:#06x}: got {len(regs)} registers, asked for {count}")
        return regs

    async def read_holding(self, start: int, count: int) -> list[int]:
        rr = await self._call(f"read holding {start:#06x}+{count}",
                              lambda c: c.read_holding_registers(start, count=count, device_id=self.device_id), 5 + 2 * count)
        return list(rr.registers)

    async def write_words(self, start: int, words: list[int]) -> None:
        if len(words) == 1:
            await self._call(f"write {start:#06x}", lambda c: c.write_register(start, words[0], device_id=self.device_id),
                             WRITE_REPLY_BYTES)
        else:
            await self._call(f"write {start:#06x}+{len(words)}",
                             lambda c: c.write_registers(start, words, device_id=self.device_id), WRITE_REPLY_BYTES)

    async def write_value(self, name: str, value: float) -> None:
        reg = self.rm.holding(name)
        try:
            words = reg.encode(value)
        except RegisterMapError as exc:
            raise PadLinkError(f"cannot write {name}: {exc}") from exc
        await self.write_words(reg.address, words)

    # ---- what the service does ----------------------------------------------------------------
    async def read_status(self) -> FirmwareStatus:
        block = self.rm.status_block
        raw = await self.read_input(block.start, block.length)
        v = self.rm.decode_block("input", block.start, raw)
        channels = []
        for n in range(self.rm.channels):
            p = f"ch{n}."
            channels.append(ChannelReading(
                channel=n,
                face_temp_c=_opt(v[p + "face_temp_c"]), sink_temp_c=_opt(v[p + "sink_temp_c"]),
                target_temp_c=_opt(v[p + "target_temp_c"]), contrast_k=_opt(v[p + "contrast_k"]),
                duty_permille=int(v[p + "duty_permille"]), current_a=float(v[p + "current_a"]),
                power_w=float(v[p + "power_w"]), power_alloc_w=float(v[p + "power_alloc_w"]),
                faults=tuple(self.rm.decode_faults(int(v[p + "faults"]))),
                state=self._enum("channel_state", int(v[p + "state"])),
            ))
        return FirmwareStatus(
            fw_state=self._enum("fw_state", int(v["fw_state"])),
            faults=tuple(self.rm.decode_faults(int(v["faults"]))),
            total_power_w=float(v["total_power_w"]), power_limit_active_w=float(v["power_limit_active_w"]),
            supply_v=float(v["supply_v"]), uptime_s=int(v["uptime_s"]), control_ticks=int(v["control_ticks"]),
            watchdog_left_s=float(v["watchdog_left_s"]), heartbeat_count=int(v["heartbeat_count"]),
            channels=tuple(channels),
        )

    def _enum(self, name: str, value: int) -> str:
        try:
            return self.rm.enum_name(name, value)
        except RegisterMapError:
            return f"unknown({value})"

    async def read_info(self) -> FirmwareInfo:
        block = self.rm.block("info")
        raw = await self.read_input(block.start, block.length)
        v = self.rm.decode_block("input", block.start, raw)
        return FirmwareInfo(
            version=f"{int(v['fw_version_major'])}.{int(v['fw_version_minor'])}.{int(v['fw_version_patch'])}",
            regmap_version=int(v["regmap_version"]), channel_count=int(v["channel_count"]),
            reset_reason=self._enum("reset_reason", int(v["reset_reason"])),
            has_sim_blocks=bool(v["has_sim_blocks"]), bus_crc_errors=int(v["bus_crc_errors"]),
            bus_garbage=int(v["bus_garbage"]),
        )

    async def heartbeat(self, counter: int) -> None:
        await self.write_value("heartbeat", counter & 0xFFFF)

    async def configure(self, *, watchdog_timeout_s: float) -> None:
        await self.write_value("watchdog_timeout_s", watchdog_timeout_s)

    async def write_plan(self, plan: BudgetPlan, *, reference_temp_c: float | None) -> None:
        """Globals (power limit, reference) then each channel's slot in one FC 16."""
        await self.write_value("power_limit_w", max(0.0, min(plan.power_limit_w, 10.0)))
        if reference_temp_c is not None and math.isfinite(reference_temp_c):
            await self.write_value("reference_temp_c", max(-40.0, min(85.0, reference_temp_c)))
        mode_contrast = self.rm.enum_value("mode", "contrast")
        for cmd in plan.channels:
            if not 0 <= cmd.channel < self.rm.channels:
                continue
            polarity = self.rm.enum_value("polarity", "cold" if cmd.polarity is Polarity.COLD else "hot")
            base = self.rm.holding(f"ch{cmd.channel}.enable").address
            # enable, mode, setpoint_c (left alone: rewrite its current value), contrast, polarity, priority
            setpoint_reg = self.rm.holding(f"ch{cmd.channel}.setpoint_c")
            words = [
                *self.rm.encode(f"ch{cmd.channel}.enable", 1 if cmd.enabled else 0),
                *self.rm.encode(f"ch{cmd.channel}.mode", mode_contrast),
                *setpoint_reg.encode(setpoint_reg.default if setpoint_reg.default is not None else 30.0),
                *self.rm.encode(f"ch{cmd.channel}.contrast_target_k", max(0.0, min(30.0, cmd.contrast_k))),
                *self.rm.encode(f"ch{cmd.channel}.polarity", polarity),
                *self.rm.encode(f"ch{cmd.channel}.priority", max(0, min(1000, cmd.priority))),
            ]
            assert self.rm.holding(f"ch{cmd.channel}.priority").address == base + len(words) - 1
            await self.write_words(base, words)

    async def clear_faults(self, mask: int = 0xFFFF) -> None:
        await self.write_value("clear_faults", mask)

    # ---- simulation only ----------------------------------------------------------------------
    async def read_sim_state(self) -> SimPlant:
        block = self.rm.block("sim_state")
        raw = await self.read_input(block.start, block.length)
        v = self.rm.decode_block("input", block.start, raw)
        ch = range(self.rm.channels)
        return SimPlant(
            sim_time_s=float(v["sim_time_s"]), ambient_c=float(v["sim_true_ambient_c"]),
            background_c=float(v["sim_true_background_c"]), time_scale=float(v["sim_time_scale_active"]),
            face_temp_c={n: float(v[f"ch{n}.sim_true_face_temp_c"]) for n in ch},
            sink_temp_c={n: float(v[f"ch{n}.sim_true_sink_temp_c"]) for n in ch},
            current_a={n: float(v[f"ch{n}.sim_true_current_a"]) for n in ch},
            power_w={n: float(v[f"ch{n}.sim_true_power_w"]) for n in ch},
        )

    async def write_sim_world(self, *, ambient_c: float | None = None, background_c: float | None = None,
                              time_scale: float | None = None, supply_v: float | None = None) -> None:
        if time_scale is not None:
            await self.write_value("sim_time_scale", time_scale)
        if ambient_c is not None:
            await self.write_value("sim_ambient_c", ambient_c)
        if background_c is not None:
            await self.write_value("sim_background_c", background_c)
        if supply_v is not None:
            await self.write_value("sim_supply_v", supply_v)

    async def inject_sim_fault(self, channel: int, names: list[str]) -> None:
        await self.write_value(f"ch{channel}.sim_inject", self.rm.encode_faults(names, "sim_faults"))
