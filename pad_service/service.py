"""The pad service core: polls the firmware and the I2C sensors, applies the budget policy,
decides readiness, keeps sessions, logs, and hands every new status to its listeners (the
Zenoh node, the WebSocket clients).

Concurrency: one asyncio loop runs the firmware loop, the sensor loop and the status loop
(and the HTTP server, see :mod:`pad_service.api`). Zenoh calls in from its own threads; those
paths only read immutable snapshots (:meth:`PadService.latest_status`, :meth:`current_info`)
or go through the thread-safe :class:`~pad_service.sessions.SessionManager`.

Firmware loop (>= 5 Hz, default 10 Hz): read the status block (and in simulation the plant
block), heartbeat every ``heartbeat_s``, write the budget plan when it changes (and every
``PLAN_REASSERT_S`` in case the firmware restarted). Line noise (a corrupted or missing reply,
after :class:`~pad_service.modbus.FirmwareLink`'s own retries) skips the rest of that poll and
counts it (``missed_polls``); the port stays open. A port error, or noise that lasts longer than
the stale bound, closes the port and reopens it with exponential backoff (``reconnect_min_s``
doubling to ``reconnect_max_s``). Without a good poll for ``stale_after_s`` the status is STALE.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from pad_service.budget import BudgetPlan, plan_budget
from pad_service.clock import Clock, SystemClock
from pad_service.config import ServiceConfig, load_credentials
from pad_service.errors import PadLinkError, PadLinkNoise, SensorError, StoreError
from pad_service.i2c import INA226, MLX90614, SMBusLike
from pad_service.modbus import FirmwareInfo, FirmwareLink, FirmwareStatus, SimPlant
from pad_service.readiness import MarkerSample, Readiness, ReadinessInputs, ReadinessTracker
from pad_service.sessions import SessionEvent, SessionManager
from pad_service.store import Severity, Store
from protocol.trust import Credentials, Verified
from protocol.messages import (
    MarkerStatus,
    PadInfo,
    PadState,
    PadStatus,
    PhaseHint,
    PlantState,
    Polarity,
    VehicleState,
)

log = logging.getLogger("tland.pad")

PLAN_REASSERT_S = 2.0
STALE_CHECK_S = 0.05
REFERENCE_DEADBAND_K = 0.2
WATCHDOG_AUTO_CLEAR_S = 10.0
GLOBAL_ONLY_FAULTS = frozenset({"watchdog", "supply_undervoltage", "supply_overvoltage", "internal"})
POWER_MISMATCH_PERSIST_S = 2.0
SENSOR_MAX_AGE_FACTOR = 4.0  # a sensor value older than this many poll periods is not used


@dataclasses.dataclass
class OperatorControls:
    heating_on: bool = True
    standby: bool = False
    contrast_target_k: float | None = None


@dataclasses.dataclass(frozen=True, kw_only=True)
class LinkHealth:
    connected: bool
    last_good_age_s: float | None
    problem: str | None
    reconnects: int
    errors: int
    polls: int
    poll_rate_hz: float | None
    missed_polls: int = 0
    """Polls skipped because the line was noisy (no reconnect)."""
    counters: dict[str, int] = dataclasses.field(default_factory=dict)
    """The link's requests, crc_errors, timeouts, retries, failed (:class:`~pad_service.modbus.LinkCounters`)."""


class PadService:
    def __init__(self, config: ServiceConfig, *, link: FirmwareLink, bus: SMBusLike | None,
                 clock: Clock | None = None, store: Store | None = None, sim: bool = False,
                 credentials: Credentials | None = None):
        self.config = config
        self.credentials = credentials or load_credentials(config)
        """The pad's signer (info, status, session replies) and the fleet trust store."""
        self.clock = clock or SystemClock()
        self.link = link
        self.sim = sim
        self.store = store or Store(config.store.data_dir, retention_s=config.store.retention_s)
        self.pad_id = config.pad_id
        self._info_base = config.pad
        self.ina = INA226(bus, address=config.i2c.ina226_address, shunt_ohm=config.i2c.shunt_ohm,
                          max_current_a=config.i2c.max_current_a) if bus is not None and config.i2c.enabled else None
        self.mlx = MLX90614(bus, address=config.i2c.mlx90614_address) if bus is not None and config.i2c.enabled else None
        self._ina_configured = False
        self.controls = OperatorControls()
        self.sessions = SessionManager(pad_id=self.pad_id, trust=self.credentials.trust, clock=self.clock,
                                       config=config.sessions, on_event=self._on_session_event)
        self.sessions.verifier.refusals.on_log = lambda cause, n, detail: self.event(
            "trust", f"refused {n} unverifiable message(s) ({cause}); latest: {detail}", Severity.WARNING,
            {"cause": cause, "count": n})
        self.readiness = ReadinessTracker(config.readiness)
        self._lock = threading.Lock()
        # firmware side
        self.fw_status: FirmwareStatus | None = None
        self.fw_info: FirmwareInfo | None = None
        self.plant: SimPlant | None = None
        self._last_good_mono: float | None = None
        self._link_problem: str | None = "not connected yet"
        self._link_connected = False
        self._reconnects = 0
        self._link_errors = 0
        self._polls = 0
        self._missed_polls = 0
        self._last_noise: str | None = None
        self._prev_poll_mono: float | None = None
        self._poll_period_s: float | None = None
        self._last_uptime: int | None = None
        self._pending_clear = False
        self._last_auto_clear_mono = -math.inf
        self._plan_dirty = True
        self._sim_ops: list[tuple[str, dict[str, Any]]] = []
        self.sim_extra_load_w = 0.0  # --sim: load on the supply the firmware does not see
        s = config.sim
        self.sim_world: dict[str, float] = {} if s is None else {
            "ambient_c": s.ambient_c, "background_c": s.background_c if s.background_c is not None else s.ambient_c}
        # sensors
        self.supply_power_w: float | None = None
        self._supply_mono: float | None = None
        self.background_c: float | None = None
        self.ambient_c: float | None = None
        self._ir_mono: float | None = None
        self._sensor_problems: dict[str, str] = {}
        self._mismatch_since: float | None = None
        # policy and status
        self.polarity = Polarity.HOT
        self.plan: BudgetPlan | None = None
        self._seq = 0
        self._status: PadStatus | None = None
        self._readiness: Readiness | None = None
        self._last_published: tuple | None = None
        self._last_publish_mono = -math.inf
        self._last_telemetry_mono = -math.inf
        self._prev_faults: set[str] = set()
        self.status_listeners: list[Callable[[PadStatus], None]] = []
        self.event_listeners: list[Callable[[dict[str, Any]], None]] = []
        self.plant_listeners: list[Callable[[PlantState], None]] = []
        self.vehicle_listeners: list[Callable[[dict[str, Any] | None], None]] = []
        """Called with :meth:`vehicle_view` whenever the session holder's state arrives."""
        self._wake: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping = False
        self.dashboard_url: str | None = None  # advertised in PadInfo (the fleet page links to it)

    # ---- snapshots for other threads ------------------------------------------------------------
    def latest_status(self) -> PadStatus:
        with self._lock:
            status = self._status
        return status if status is not None else self._build_status()

    def current_info(self) -> PadInfo:
        markers = [m.model_copy(update={"polarity": self.polarity}) for m in self._info_base.markers]
        update: dict[str, Any] = {"markers": markers,
                                  "contrast_target_k": self.controls.contrast_target_k or self._info_base.contrast_target_k}
        if self.fw_info is not None:
            update["firmware_version"] = self.fw_info.version
        if self.dashboard_url and self._info_base.dashboard_url is None:
            update["dashboard_url"] = self.dashboard_url
        return self._info_base.model_copy(update=update)

    def link_health(self) -> LinkHealth:
        age = None if self._last_good_mono is None else self.clock.monotonic_s() - self._last_good_mono
        return LinkHealth(connected=self._link_connected, last_good_age_s=age, problem=self._link_problem,
                          reconnects=self._reconnects, errors=self._link_errors, polls=self._polls,
                          poll_rate_hz=None if self._poll_period_s is None else round(1.0 / self._poll_period_s, 2),
                          missed_polls=self._missed_polls, counters=self.link.counters.snapshot())

    # ---- events ---------------------------------------------------------------------------------
    def event(self, kind: str, message: str, severity: Severity = Severity.INFO, data: dict[str, Any] | None = None) -> None:
        lvl = {Severity.INFO: logging.INFO, Severity.WARNING: logging.WARNING, Severity.ERROR: logging.ERROR}[severity]
        log.log(lvl, "%s: %s", kind, message)
        try:
            ev = self.store.add_event(stamp_s=self.clock.wall_s(), kind=kind, message=message, severity=severity, data=data)
        except StoreError as exc:
            log.error("event not stored: %s", exc)
            return
        for cb in list(self.event_listeners):
            try:
                cb(ev)
            except Exception:
                log.exception("event listener failed")

    def _on_session_event(self, ev: SessionEvent) -> None:
        sev = Severity.WARNING if ev.kind in ("rejected",) else Severity.INFO
        self.event("session", ev.message, sev, {"action": ev.kind, "session_id": ev.session_id, "vehicle_id": ev.vehicle_id})
        self.poke()

    def poke(self) -> None:
        """Ask the status loop to re-evaluate now (thread-safe)."""
        self._plan_dirty = True
        loop, wake = self._loop, self._wake
        if loop is not None and wake is not None:
            try:
                loop.call_soon_threadsafe(wake.set)
            except RuntimeError:
                pass

    # ---- controls (HTTP) -------------------------------------------------------------------------
    def set_heating(self, on: bool, who: str = "operator") -> str:
        self.controls.heating_on = bool(on)
        msg = f"heating switched {'on' if on else 'off'} by {who}"
        self.event("control", msg, data={"operator": who})
        self.poke()
        return msg

    def set_standby(self, on: bool, who: str = "operator") -> str:
        self.controls.standby = bool(on)
        if on:
            self.sessions.force_release(f"pad put in standby by {who}: session ended")
        msg = f"standby {'on' if on else 'off'} ({who})"
        self.event("control", msg, data={"operator": who})
        self.poke()
        return msg

    def set_contrast(self, contrast_k: float, who: str = "operator") -> str:
        if not (isinstance(contrast_k, (int, float)) and math.isfinite(contrast_k) and 1.0 <= contrast_k <= 30.0):
            raise ValueError(f"contrast_k must be between 1 and 30 K, got {contrast_k!r}")
        self.controls.contrast_target_k = float(contrast_k)
        self.readiness.reset()
        msg = f"contrast target set to {contrast_k:g} K by {who}"
        self.event("control", msg, data={"operator": who})
        self.poke()
        return msg

    def clear_faults(self, who: str = "operator") -> str:
        self._pending_clear = True
        msg = f"fault clear requested by {who}"
        self.event("control", msg, data={"operator": who})
        self.poke()
        return msg

    # ---- simulation controls (--sim only) ---------------------------------------------------------
    def inject_fault(self, marker_id: int, faults: list[str]) -> str:
        try:
            channel = self._info_base.marker(marker_id).fw_channel
        except KeyError:
            raise ValueError(f"no marker {marker_id} on this pad") from None
        known = {d.name for d in self.link.rm.bits("sim_faults")}
        bad = [f for f in faults if f not in known]
        if bad:
            raise ValueError(f"unknown simulated fault(s) {', '.join(map(str, bad))} (known: {', '.join(sorted(known))})")
        self._sim_ops.append(("inject", {"channel": channel, "names": list(faults)}))
        msg = f"simulation: marker {marker_id} (channel {channel}) " + (f"faults injected: {', '.join(faults)}" if faults else "repaired")
        self.event("sim", msg, Severity.WARNING if faults else Severity.INFO)
        return msg

    def set_world(self, *, ambient_c: float | None = None, background_c: float | None = None,
                  extra_load_w: float | None = None) -> str:
        for name, v in (("ambient_c", ambient_c), ("background_c", background_c)):
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not -40 <= v <= 80):
                raise ValueError(f"{name} must be a number in -40..80, got {v!r}")
        if extra_load_w is not None:
            if isinstance(extra_load_w, bool) or not isinstance(extra_load_w, (int, float)) or not 0 <= extra_load_w <= 20:
                raise ValueError(f"extra_load_w must be a number in 0..20, got {extra_load_w!r}")
            self.sim_extra_load_w = float(extra_load_w)
        if ambient_c is not None or background_c is not None:
            if ambient_c is not None:
                self.sim_world["ambient_c"] = float(ambient_c)
            if background_c is not None:
                self.sim_world["background_c"] = float(background_c)
            self._sim_ops.append(("world", dict(self.sim_world)))
        msg = (f"simulation: world ambient {self.sim_world['ambient_c']:g} C, background {self.sim_world['background_c']:g} C, "
               f"extra supply load {self.sim_extra_load_w:g} W")
        self.event("sim", msg)
        return msg

    def phase_hint(self, hint: Verified[PhaseHint]) -> bool:
        ok = self.sessions.apply_phase(hint)
        if ok:
            self.poke()
        return ok

    def vehicle_state(self, state: Verified[VehicleState]) -> bool:
        """The session holder's own state (position, height): kept for the dashboard, handed to
        :attr:`vehicle_listeners`. Dropped (counted) unless its signer holds the session it names."""
        if not self.sessions.apply_vehicle_state(state):
            return False
        view = self.vehicle_view()
        for cb in list(self.vehicle_listeners):
            try:
                cb(view)
            except Exception:
                log.exception("vehicle listener failed")
        return True

    def vehicle_view(self) -> dict[str, Any] | None:
        """The session holder's latest state as the HTTP API shows it, or None (no session, or no
        state from the holder in this session). ``age_s``: seconds since it arrived (pad clock)."""
        s = self.sessions.current()
        st = s.vehicle_state if s is not None else None
        if s is None or st is None or s.vehicle_state_wall_s is None:
            return None
        return {**st.model_dump(mode="json", exclude={"schema_version"}), "received_s": s.vehicle_state_wall_s,
                "age_s": max(0.0, self.clock.wall_s() - s.vehicle_state_wall_s)}

    # ---- policy ----------------------------------------------------------------------------------
    def contrast_target_k(self) -> float:
        return self.controls.contrast_target_k or self.config.readiness.contrast_target_k

    def controls_state(self) -> dict[str, Any]:
        """The operator settings now (what the dashboard's controls show)."""
        return {"heating_on": self.controls.heating_on, "standby": self.controls.standby,
                "contrast_target_k": self.contrast_target_k(),
                "contrast_target_is_default": self.controls.contrast_target_k is None}

    def _heating_allowed(self) -> tuple[bool, str]:
        if self.controls.standby:
            return False, "pad in standby (operator)"
        if not self.controls.heating_on:
            return False, "heating switched off by the operator"
        return True, ""

    def compute_plan(self) -> BudgetPlan:
        allowed, _ = self._heating_allowed()
        session = self.sessions.current()
        # Polarity is part of the geometry a vehicle fetched at the start of its session: it never
        # flips under a vehicle, only between sessions.
        ambient = self.ambient_c if session is None else None
        plan = plan_budget(self._info_base, self.config.budget, heating_on=allowed, session_active=session is not None,
                           height_m=session.height_m if session else None, phase=session.phase if session else None,
                           contrast_target_k=self.contrast_target_k(), background_c=self._fresh_background(),
                           ambient_c=ambient, current_polarity=self.polarity)
        if plan.polarity is not self.polarity:
            old, self.polarity = self.polarity, plan.polarity
            est = ", ".join(f"{k} {v:.1f} W" for k, v in plan.estimated_power_w.items())
            self.event("polarity", f"marker polarity {old.value} -> {plan.polarity.value} (estimated {est})", Severity.WARNING)
            self.readiness.reset(keep_was_ready=True)
        return plan

    def _fresh_background(self) -> float | None:
        if self._ir_mono is None or self.background_c is None:
            return None
        if self.clock.monotonic_s() - self._ir_mono > SENSOR_MAX_AGE_FACTOR / self.config.i2c.poll_hz + 0.5:
            return None
        return self.background_c

    # ---- firmware loop ----------------------------------------------------------------------------
    async def firmware_loop(self) -> None:
        fw = self.config.firmware
        backoff = fw.reconnect_min_s
        period = 1.0 / fw.poll_hz
        hb = 0
        while not self._stopping:
            try:
                await self.link.connect()
                self.fw_info = await self.link.read_info()
                await self.link.configure(watchdog_timeout_s=fw.watchdog_timeout_s)
                if self.sim and self.config.sim is not None:
                    # A (re)started padfw-sim comes up at its defaults: give it the current world.
                    await self.link.write_sim_world(time_scale=self.config.sim.time_scale, supply_v=self.config.sim.supply_v,
                                                    **self.sim_world)
                if self._reconnects or self._link_problem:
                    self.event("link", f"firmware link up on {self.link.port} (firmware {self.fw_info.version})")
                self._link_connected, self._link_problem = True, None
                backoff = fw.reconnect_min_s
                last_hb = -math.inf
                last_plan_mono = -math.inf
                last_plan: tuple | None = None
                last_ref: float | None = None
                first = True
                noisy_since: float | None = None
                while not self._stopping:
                    t0 = self.clock.monotonic_s()
                    try:
                        last_hb, last_plan_mono, last_plan, last_ref, hb = await self._poll_once(
                            first, hb, last_hb, last_plan_mono, last_plan, last_ref)
                        first, noisy_since = False, None
                    except PadLinkNoise as exc:
                        # One poll lost to a noisy line: counted and skipped, the port stays open.
                        # Only noise that outlasts the stale bound is treated as a lost link.
                        self._missed_polls += 1
                        noisy_since = t0 if noisy_since is None else noisy_since
                        if t0 - noisy_since >= self.config.readiness.stale_after_s:
                            raise
                        self._last_noise = str(exc)
                        self._evaluate(fresh=False)
                    await self._sleep(max(0.0, period - (self.clock.monotonic_s() - t0)))
            except (PadLinkError, Exception) as exc:  # the loop must outlive any single failure
                if not isinstance(exc, PadLinkError):
                    log.exception("firmware loop: unexpected error")
                    exc = PadLinkError(f"internal error in the firmware loop: {type(exc).__name__}: {exc}")
                self._link_errors += 1
                was = self._link_connected
                self._link_connected = False
                self.link.close()
                problem = str(exc)
                if was or self._link_problem != problem:
                    self.event("link", f"firmware link problem: {problem}; reconnecting in {backoff:.1f} s", Severity.WARNING)
                self._link_problem = problem
                self._reconnects += 1
                self._evaluate(fresh=False)
                await self._sleep(backoff)
                backoff = min(backoff * 2.0, fw.reconnect_max_s)
        self.link.close()

    async def _poll_once(self, first: bool, hb: int, last_hb: float, last_plan_mono: float, last_plan: tuple | None,
                         last_ref: float | None) -> tuple[float, float, tuple | None, float | None, int]:
        """One poll: status (and plant), heartbeat, pending operator/sim writes, the plan. Each
        step's bookkeeping changes only after its write was acknowledged, so a poll cut short
        by :class:`PadLinkNoise` is simply done again next time."""
        fw = self.config.firmware
        status = await self.link.read_status()
        plant = None
        if self.sim:
            try:
                plant = await self.link.read_sim_state()
            except PadLinkNoise:
                plant = None  # the status is fresh all the same; the plant view waits a poll
        self._on_fw_status(status, plant, first)
        now = self.clock.monotonic_s()
        if now - last_hb >= fw.heartbeat_s:
            await self.link.heartbeat(hb + 1)
            hb, last_hb = hb + 1, now
        if self._pending_clear:
            await self.link.clear_faults(0xFFFF)
            self._pending_clear = False
            self.readiness.reset()
            self.event("faults", "latched faults cleared in the firmware")
        while self._sim_ops:
            op, kw = self._sim_ops[0]
            if op == "inject":
                await self.link.inject_sim_fault(kw["channel"], kw["names"])
            else:
                await self.link.write_sim_world(**kw)
            self._sim_ops.pop(0)
        plan = self.compute_plan()
        ref = self._fresh_background()
        if ref is not None and last_ref is not None and abs(ref - last_ref) < REFERENCE_DEADBAND_K:
            ref = last_ref  # sensor noise is not worth a bus write
        key = (plan.power_limit_w, plan.channels, plan.heating_on, ref)
        if key != last_plan or self._plan_dirty or now - last_plan_mono >= PLAN_REASSERT_S:
            dirty_before = self._plan_dirty
            self._plan_dirty = False  # a poke during the write sets it again
            try:
                await self.link.write_plan(plan, reference_temp_c=ref)
            except PadLinkError:
                self._plan_dirty = self._plan_dirty or dirty_before
                raise
            last_ref = ref
            if self.plan is None or self.plan.reason != plan.reason:
                self.event("budget", f"budget: {plan.reason} (limit {plan.power_limit_w:g} W)")
            self.plan, last_plan, last_plan_mono = plan, key, now
        self._evaluate(fresh=True)
        return last_hb, last_plan_mono, last_plan, last_ref, hb

    async def _sleep(self, dt_s: float) -> None:
        await asyncio.sleep(dt_s)

    def _on_fw_status(self, status: FirmwareStatus, plant: SimPlant | None, first: bool) -> None:
        now = self.clock.monotonic_s()
        if self._last_uptime is not None and status.uptime_s + 1 < self._last_uptime:
            self.event("firmware", f"firmware restarted (uptime {self._last_uptime} s -> {status.uptime_s} s)", Severity.WARNING)
            self._plan_dirty = True
            self.readiness.reset()
        self._last_uptime = status.uptime_s
        faults = set(status.faults)
        if faults == {"watchdog"} and (first or now - self._last_auto_clear_mono >= WATCHDOG_AUTO_CLEAR_S):
            # Our own silence tripped the watchdog (link down, process stalled); heartbeats flow
            # again now, so the cause is gone: clear it, and say so. Any other fault waits for
            # the operator.
            self._pending_clear = True
            self._last_auto_clear_mono = now
            self.event("faults", "watchdog fault latched while the service was silent; heartbeats resumed, clearing it",
                       Severity.WARNING)
        new, gone = faults - self._prev_faults, self._prev_faults - faults
        if new:
            self.event("fault", f"firmware faults raised: {', '.join(sorted(new))}", Severity.ERROR, {"faults": sorted(faults)})
        if gone:
            self.event("fault", f"firmware faults cleared: {', '.join(sorted(gone))}", Severity.INFO, {"faults": sorted(faults)})
        self._prev_faults = faults
        with self._lock:
            self.fw_status, self._last_good_mono = status, now
            if plant is not None:
                self.plant = plant
        self._polls += 1
        if self._prev_poll_mono is not None and now > self._prev_poll_mono:
            dt = now - self._prev_poll_mono
            self._poll_period_s = dt if self._poll_period_s is None else 0.9 * self._poll_period_s + 0.1 * dt
        self._prev_poll_mono = now
        if plant is not None:
            self._publish_plant(plant)

    def _publish_plant(self, plant: SimPlant) -> None:
        if not self.plant_listeners:
            return
        by_channel = {m.fw_channel: m.marker_id for m in self._info_base.markers}
        msg = PlantState(pad_id=self.pad_id, stamp_s=self.clock.wall_s(), sim_time_s=max(0.0, plant.sim_time_s),
                         ambient_c=plant.ambient_c, background_c=plant.background_c,
                         face_temp_c={by_channel[c]: t for c, t in plant.face_temp_c.items() if c in by_channel},
                         sink_temp_c={by_channel[c]: t for c, t in plant.sink_temp_c.items() if c in by_channel},
                         power_w={by_channel[c]: max(0.0, p) for c, p in plant.power_w.items() if c in by_channel},
                         time_scale=max(0.1, plant.time_scale))
        for cb in list(self.plant_listeners):
            try:
                cb(msg)
            except Exception:
                log.exception("plant listener failed")

    # ---- sensor loop ----------------------------------------------------------------------------
    async def sensor_loop(self) -> None:
        if self.ina is None and self.mlx is None:
            if self.config.i2c.enabled:
                self._sensor_failed("i2c", f"I2C bus {self.config.i2c.bus} is not available: no supply power "
                                           "(INA226) and no background temperature (MLX90614)")
            while not self._stopping:  # nothing to poll, but this loop's end must not end the service
                await self._sleep(1.0)
            return
        period = 1.0 / self.config.i2c.poll_hz
        while not self._stopping:
            # smbus2 blocks; a simulated bus is instant, a real one takes a few ms per transfer.
            try:
                await asyncio.to_thread(self.read_sensors) if not self.sim else self.read_sensors()
            except Exception:
                log.exception("sensor loop: unexpected error")
            await self._sleep(period)

    def read_sensors(self) -> None:
        now = self.clock.monotonic_s()
        if self.ina is not None:
            try:
                if not self._ina_configured:
                    self.ina.configure()
                    self._ina_configured = True
                reading = self.ina.read()
                self.supply_power_w, self._supply_mono = reading.power_w, now
                self._sensor_ok("ina226")
            except SensorError as exc:
                self._ina_configured = False  # reconfigure next time (a reset chip lost its calibration)
                self._sensor_failed("ina226", f"supply monitor INA226: {exc}")
        if self.mlx is not None:
            try:
                r = self.mlx.read()
                self.background_c, self.ambient_c, self._ir_mono = r.object_temp_c, r.ambient_temp_c, now
                self._sensor_ok("mlx90614")
            except SensorError as exc:
                self._sensor_failed("mlx90614", f"background thermometer MLX90614: {exc}")

    def _sensor_ok(self, name: str) -> None:
        if self._sensor_problems.pop(name, None) is not None:
            self.event("sensor", f"{name} reads again")

    def _sensor_failed(self, name: str, problem: str) -> None:
        if self._sensor_problems.get(name) != problem:
            self.event("sensor", problem, Severity.WARNING)
        self._sensor_problems[name] = problem

    # ---- status ----------------------------------------------------------------------------------
    async def status_loop(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        period = 1.0 / max(self.config.zenoh.status_hz, 2.0)
        while not self._stopping:
            try:
                # Wake often enough that STALE shows within ~50 ms of the staleness limit.
                await asyncio.wait_for(self._wake.wait(), timeout=min(period, STALE_CHECK_S))
            except asyncio.TimeoutError:
                pass
            self._wake.clear()
            try:
                self.sessions.expire()
                self._evaluate(fresh=False)
            except Exception:  # a bad status must not end the loop that reports staleness
                log.exception("status loop: evaluation failed")

    def _thermal_time_s(self) -> float:
        if self.sim and self.plant is not None:
            return self.plant.sim_time_s
        return self.clock.monotonic_s()

    def _thermal_rate(self) -> float | None:
        """Thermal-clock seconds per real second (padfw-sim's time scale; 1 on hardware); None
        under padfw-sim until its plant state (and so its time scale) has been read."""
        if not self.sim:
            return 1.0
        if self.plant is not None and self.plant.time_scale > 0:
            return self.plant.time_scale
        return None

    def _evaluate(self, *, fresh: bool) -> None:
        """Build a status; on a fresh poll also advance the readiness memory."""
        status = self._build_status(advance=fresh)
        now = self.clock.monotonic_s()
        with self._lock:
            self._status = status
        key = (status.state, tuple(status.reasons), tuple(status.faults),
               status.session.session_id if status.session else None, self.polarity)
        changed = key != self._last_published
        # 10 % margin so the periodic rate stays above status_hz despite the loop granularity
        if changed or now - self._last_publish_mono >= 0.9 / self.config.zenoh.status_hz:
            if self._last_published is None or key[0] != self._last_published[0]:
                sev = Severity.INFO if status.state in (PadState.READY, PadState.WARMING, PadState.OFF) else Severity.WARNING
                self.event("state", f"pad state {status.state.value}" + (f": {'; '.join(status.reasons[:3])}" if status.reasons else ""),
                           sev, {"state": status.state.value, "reasons": status.reasons})
            self._last_published, self._last_publish_mono = key, now
            for cb in list(self.status_listeners):
                try:
                    cb(status)
                except Exception:
                    log.exception("status listener failed")
        if now - self._last_telemetry_mono >= self.config.store.telemetry_period_s and self.fw_status is not None and fresh:
            self._last_telemetry_mono = now
            try:
                self.store.add_telemetry(stamp_s=status.stamp_s, row=telemetry_row(status))
            except StoreError as exc:
                log.error("telemetry not stored: %s", exc)

    def _build_status(self, advance: bool = False) -> PadStatus:
        with self._lock:
            fw = self.fw_status
            last_good = self._last_good_mono
        now = self.clock.monotonic_s()
        age = None if last_good is None else now - last_good
        bg = self._fresh_background()
        plan = self.plan
        target = self.contrast_target_k()
        allowed, off_reason = self._heating_allowed()
        heating_on = allowed and (plan.heating_on if plan is not None else True)
        if allowed and plan is not None and not plan.heating_on:
            off_reason = plan.reason
        samples = []
        global_faults = tuple(f for f in (fw.faults if fw else ()) if f in GLOBAL_ONLY_FAULTS)
        for m in self._info_base.markers:
            ch = fw.channel(m.fw_channel) if fw is not None and m.fw_channel < len(fw.channels) else None
            cmd = plan.channel(m.fw_channel) if plan is not None else None
            faults = tuple(f for f in (ch.faults if ch else ()) if f not in GLOBAL_ONLY_FAULTS)
            samples.append(MarkerSample(marker_id=m.marker_id, polarity=self.polarity, required=m.required_for_ready,
                                        enabled=cmd.enabled if cmd is not None else heating_on,
                                        face_temp_c=ch.face_temp_c if ch else None, faults=faults))
        problems = list(self._sensor_problems.values())
        supply = None
        if self._supply_mono is not None and now - self._supply_mono <= SENSOR_MAX_AGE_FACTOR / self.config.i2c.poll_hz + 0.5:
            supply = self.supply_power_w
        fw_power = fw.total_power_w if fw else None
        compare_supply = None
        if supply is not None and fw_power is not None:
            net = max(0.0, supply - self.config.i2c.quiescent_w)
            if abs(net - fw_power) > self.config.readiness.power_mismatch_w:
                self._mismatch_since = self._mismatch_since if self._mismatch_since is not None else now
                if now - self._mismatch_since >= POWER_MISMATCH_PERSIST_S:
                    compare_supply = net
            else:
                self._mismatch_since = None
        inputs = ReadinessInputs(t_s=self._thermal_time_s(), data_age_s=age, heating_on=heating_on, background_temp_c=bg,
                                 markers=tuple(samples), faults=global_faults, firmware_power_w=fw_power,
                                 supply_power_w=compare_supply, problems=tuple(problems), off_reason=off_reason or "heating is off",
                                 contrast_target_k=target)
        if advance or self._readiness is None:
            r = self.readiness.update(inputs)
        else:
            # Between polls: re-check staleness and controls without advancing the hold timers.
            r = self.readiness.peek(inputs)
        self._readiness = r
        reasons = list(r.reasons)
        if r.state is PadState.WARMING and plan is not None and plan.channels and plan.channels[0].contrast_k < target:
            reasons.insert(0, plan.reason)  # keep-warm: the pad holds less than the landing contrast on purpose
        if r.state is PadState.STALE and self._link_problem:
            reasons.append(f"link: {self._link_problem}")
        markers = []
        for m, s in zip(self._info_base.markers, samples):
            ch = fw.channel(m.fw_channel) if fw is not None and m.fw_channel < len(fw.channels) else None
            mr = r.markers.get(m.marker_id)
            contrast = None
            if ch is not None and ch.face_temp_c is not None and bg is not None:
                contrast = ch.face_temp_c - bg
            markers.append(MarkerStatus(
                marker_id=m.marker_id, enabled=s.enabled, polarity=self.polarity,
                face_temp_c=ch.face_temp_c if ch else None, sink_temp_c=ch.sink_temp_c if ch else None,
                contrast_k=contrast, target_contrast_k=target,
                duty_permille=ch.duty_permille if ch else 0, power_w=max(0.0, ch.power_w) if ch else 0.0,
                at_contrast=bool(mr and mr.at_contrast), faults=list(ch.faults) if ch else []))
        session = self.sessions.current()
        with self._lock:
            self._seq += 1
            seq = self._seq
        ready = r.state is PadState.READY
        rate = self._thermal_rate()  # an ETA in unknown units is not published
        return PadStatus(
            pad_id=self.pad_id, seq=seq, stamp_s=self.clock.wall_s(), state=r.state, ready=ready, markers=markers,
            total_power_w=max(0.0, fw_power) if fw_power is not None and age is not None else 0.0,
            # The limit the firmware reports in force, read in the same poll as the total it caps.
            budget_w=min(fw.power_limit_active_w, 10.0) if fw is not None else
            (min(plan.power_limit_w, 10.0) if plan is not None else self.config.budget.total_w),
            supply_power_w=supply, background_temp_c=bg, reasons=[] if ready else reasons,
            # Readiness runs on the plant's clock; consumers wait in real seconds.
            time_to_ready_s=None if r.time_to_ready_s is None or rate is None else max(0.0, r.time_to_ready_s) / rate,
            faults=[] if ready else sorted(set(fw.faults)) if fw else [],
            session=session.summary() if session else None,
            firmware_version=self.fw_info.version if self.fw_info else None,
        )

    def stop(self) -> None:
        self._stopping = True
        self.poke()


def telemetry_row(status: PadStatus) -> dict[str, Any]:
    return {
        "state": status.state.value,
        "total_power_w": round(status.total_power_w, 3),
        "supply_power_w": None if status.supply_power_w is None else round(status.supply_power_w, 3),
        "budget_w": status.budget_w,
        "background_c": None if status.background_temp_c is None else round(status.background_temp_c, 2),
        "markers": [
            {"marker_id": m.marker_id, "face_c": m.face_temp_c, "sink_c": m.sink_temp_c,
             "contrast_k": None if m.contrast_k is None else round(m.contrast_k, 2),
             "duty_permille": m.duty_permille, "power_w": round(m.power_w, 3)}
            for m in status.markers
        ],
    }


def wall_time() -> float:
    return time.time()
