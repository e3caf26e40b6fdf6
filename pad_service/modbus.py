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

Reconnection with backoff is the caller's loop (:class:`pad_service.service.PadService`): after
an error the link is closed and reopened, so a port that vanished (USB unplugged, padfw-sim
restarted behind a stable symlink) is found again.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from typing import Any

from pymodbus.client import AsyncModbusSerialClient
from pymodbus.exceptions import ModbusException

from pad_service.budget import BudgetPlan
from pad_service.errors import PadLinkError, PadLinkExceptionReply
from protocol.errors import RegisterMapError
from protocol.messages import Polarity
from protocol.regmap import RegisterMap, load_register_map

MODBUS_EXCEPTIONS = {1: "illegal function", 2: "illegal data address", 3: "illegal data value", 4: "server device failure"}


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
                 regmap: RegisterMap | None = None):
        self.port = port
        self.baudrate = baudrate
        self.device_id = device_id
        self.timeout_s = timeout_s
        self.rm = regmap or load_register_map()
        self._client: AsyncModbusSerialClient | None = None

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
        self._client = client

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

    async def _call(self, what: str, coro: Any) -> Any:
        task = asyncio.ensure_future(coro)
        # On shutdown the request is cancelled and pymodbus turns that into its own exception:
        # retrieve it, so asyncio does not report it as never retrieved.
        task.add_done_callback(lambda t: t.cancelled() or t.exception())
        try:
            rr = await asyncio.wait_for(task, timeout=self.timeout_s * 2 + 0.2)
        except asyncio.TimeoutError as exc:
            raise PadLinkError(f"{what}: no reply within {self.timeout_s:g} s") from exc
        except (ModbusException, OSError) as exc:
            raise PadLinkError(f"{what}: {exc}") from exc
        if rr is None:
            raise PadLinkError(f"{what}: no reply")
        if rr.isError():
            code = int(getattr(rr, "exception_code", 0) or 0)
            raise PadLinkExceptionReply(f"{what}: Modbus exception {code} ({MODBUS_EXCEPTIONS.get(code, 'unknown')})", code)
        return rr

    async def read_input(self, start: int, count: int) -> list[int]:
        c = self._need()
        rr = await self._call(f"read input {start:#06x}+{count}", c.read_input_registers(start, count=count, device_id=self.device_id))
        regs = list(rr.registers)
        if len(regs) != count:
            raise PadLinkError(f"read input {start:#06x}: got {len(regs)} registers, asked for {count}")
        return regs

    async def read_holding(self, start: int, count: int) -> list[int]:
        c = self._need()
        rr = await self._call(f"read holding {start:#06x}+{count}", c.read_holding_registers(start, count=count, device_id=self.device_id))
        return list(rr.registers)

    async def write_words(self, start: int, words: list[int]) -> None:
        c = self._need()
        if len(words) == 1:
            await self._call(f"write {start:#06x}", c.write_register(start, words[0], device_id=self.device_id))
        else:
            await self._call(f"write {start:#06x}+{len(words)}", c.write_registers(start, words, device_id=self.device_id))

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
