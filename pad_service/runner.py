"""Assembles and runs the whole service in one asyncio loop (see :mod:`pad_service.cli`).

The hardware is injected: :class:`PadHardware` is the real pad (the configured serial port and
I2C bus); ``tland pad --sim`` passes :class:`sim.padrun.SimHardware` (padfw-sim on a pty,
simulated I2C chips), so this package never imports the simulator.
"""

from __future__ import annotations

import asyncio
import json
import contextlib
import dataclasses
import logging
import signal
import socket
import sys
from collections.abc import Callable, Coroutine, Generator
from typing import Any, Protocol

import uvicorn

from pad_service.api import LiveHub, create_app, default_allowed_hosts
from pad_service.budget import BudgetPlan
from pad_service.clock import SystemClock
from pad_service.config import ServiceConfig, ZenohMode, to_json
from pad_service.httpsafe import MAX_WS_MESSAGE_BYTES
from pad_service.errors import ConfigError, PadLinkError, PadServiceError
from pad_service.modbus import FirmwareLink
from pad_service.node import PadNode, zenoh_config
from pad_service.service import PadService
from pad_service.store import Severity, Store

log = logging.getLogger("tland.pad")


class _Server(uvicorn.Server):
    """uvicorn without its own signal handling: the service owns SIGINT/SIGTERM."""

    @contextlib.contextmanager
    def capture_signals(self) -> Generator[None, None, None]:
        yield


class Hardware(Protocol):
    """What the service runs on. Methods are called in this order: :meth:`start` (blocking, in a
    worker thread) may start things and returns the configuration to use; :meth:`open_bus` gives
    the I2C bus (``service()`` is the running :class:`PadService`, or ``None`` before it exists);
    :meth:`background` is an optional task that runs as long as the service (it ends only on a
    bug); :meth:`stop` undoes :meth:`start`, on every way out."""

    simulated: bool  # the firmware is padfw-sim: read its plant state, offer the /api/sim controls

    def start(self, cfg: ServiceConfig) -> ServiceConfig: ...
    def open_bus(self, cfg: ServiceConfig, service: Callable[[], PadService | None]) -> Any: ...
    def background(self, event: Callable[[str], None]) -> Coroutine[Any, Any, None] | None: ...
    def stop(self) -> None: ...


class PadHardware:
    """The real pad: the configured serial port and the I2C bus through smbus2."""

    simulated = False

    def start(self, cfg: ServiceConfig) -> ServiceConfig:
        return cfg

    def open_bus(self, cfg: ServiceConfig, service: Callable[[], PadService | None]) -> Any:
        if not cfg.i2c.enabled:
            return None
        try:
            import smbus2
            return smbus2.SMBus(cfg.i2c.bus)
        except (OSError, ImportError) as exc:
            log.error("I2C bus %d cannot be opened (%s): running without supply and background sensors", cfg.i2c.bus, exc)
            return None

    def background(self, event: Callable[[str], None]) -> None:
        return None

    def stop(self) -> None:
        pass


def run(cfg: ServiceConfig, *, hardware: Hardware | None = None) -> int:
    return asyncio.run(_main(cfg, hardware or PadHardware()))


async def _main(cfg: ServiceConfig, hardware: Hardware) -> int:
    clock = SystemClock()
    store = Store(cfg.store.data_dir, retention_s=cfg.store.retention_s)
    sim = hardware.simulated
    cfg = await asyncio.to_thread(hardware.start, cfg)
    link = FirmwareLink(port=cfg.firmware.port, baudrate=cfg.firmware.baudrate, device_id=cfg.firmware.device_id,
                        timeout_s=cfg.firmware.timeout_s)
    holder: dict[str, PadService] = {}
    bus = hardware.open_bus(cfg, lambda: holder.get("s"))
    service = PadService(cfg, link=link, bus=bus, clock=clock, store=store, sim=sim)
    holder["s"] = service
    service.event("config", f"pad service starting ({'simulation' if sim else 'hardware'}) from {cfg.source}",
                  data={"config": json.loads(to_json(cfg))})

    zen = cfg.zenoh
    node = PadNode(service, zcfg=zenoh_config(mode=zen.mode.value, listen=zen.listen, connect=zen.connect,
                                              config_file=zen.config_file))
    try:
        node.open()
    except ConfigError:
        hardware.stop()
        raise

    hub = LiveHub()
    hub.bind(asyncio.get_running_loop())
    service.status_listeners.append(hub.on_status)
    service.event_listeners.append(hub.on_event)
    service.vehicle_listeners.append(hub.on_vehicle)
    server = None
    http_url = "-"
    if cfg.http.enabled:
        # IPPROTO_TCP spelled out: asyncio sets TCP_NODELAY only on connections of a socket that
        # says so; without it every reply's body waited ~40 ms for the client's delayed ACK (Nagle).
        sock = socket.socket(socket.AF_INET6 if ":" in cfg.http.host else socket.AF_INET, socket.SOCK_STREAM,
                             socket.IPPROTO_TCP)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((cfg.http.host, cfg.http.port))
        except OSError as exc:
            node.close()
            hardware.stop()
            raise ConfigError("command line", "--http", f"cannot bind {cfg.http.host}:{cfg.http.port}: {exc.strerror}") from None
        sock.listen(64)
        sock.setblocking(False)
        port = sock.getsockname()[1]
        hosts = cfg.http.allowed_hosts or default_allowed_hosts(cfg.http.host, cfg.http.public_url)
        app = create_app(service, hub=hub, web_dir=cfg.http.web_dir, operator_token=cfg.http.operator_token,
                         operators=cfg.http.operators, sim_controls=service if sim else None, allowed_hosts=hosts)
        tls = cfg.http.tls_cert_file is not None
        uconf = uvicorn.Config(app, log_level="warning", lifespan="off", access_log=False, ws="websockets-sansio",
                               ws_max_size=MAX_WS_MESSAGE_BYTES,
                               ssl_certfile=str(cfg.http.tls_cert_file) if tls else None,
                               ssl_keyfile=str(cfg.http.tls_key_file) if tls else None)
        server = _Server(uconf)
        try:
            uconf.load()  # reads the certificate and key
        except (OSError, ValueError) as exc:  # ssl.SSLError is an OSError
            node.close()
            hardware.stop()
            raise ConfigError(cfg.source, "http.tls_cert_file", f"cannot use {cfg.http.tls_cert_file} with its key: {exc}") from None
        server.lifespan = uconf.lifespan_class(uconf)
        await server.startup(sockets=[sock])
        host = cfg.http.host if ":" not in cfg.http.host else f"[{cfg.http.host}]"
        http_url = f"{'https' if tls else 'http'}://{host}:{port}"
        if cfg.http.public_url:
            service.dashboard_url = cfg.http.public_url
        elif cfg.http.host not in ("0.0.0.0", "::"):
            service.dashboard_url = http_url + "/"

    endpoint = (zen.listen[0] if zen.listen else None) if zen.mode is ZenohMode.PEER or zen.listen else None
    endpoint = endpoint or (zen.connect[0] if zen.connect else "-")
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)

    tasks = [asyncio.create_task(service.status_loop(), name="status"),
             asyncio.create_task(service.firmware_loop(), name="firmware"),
             asyncio.create_task(service.sensor_loop(), name="sensors")]
    background = hardware.background(lambda m: service.event("sim" if sim else "hardware", m, Severity.WARNING))
    if background is not None:
        tasks.append(asyncio.create_task(background, name="hardware"))
    print(f"tland-pad ready http={http_url} zenoh={endpoint} pad_id={service.pad_id}", flush=True)
    service.event("service", f"pad {service.pad_id} serving: http {http_url}, zenoh {endpoint}")

    done_task = asyncio.create_task(stop.wait())
    done, _ = await asyncio.wait([done_task, *tasks], return_when=asyncio.FIRST_COMPLETED)
    rc = 0
    for t in done:
        if t is not done_task:
            # The loops run until stopped; one that ends by itself is a bug: stop and say so.
            log.error("task %s ended unexpectedly: %r", t.get_name(), t.exception())
            rc = 1
    # ---- shutdown: heaters off first, then the network
    service.stop()
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)
    await _heaters_off(service)
    service.event("service", "pad service stopped")
    node.close()
    if server is not None:
        server.should_exit = True
        server.force_exit = True
        with contextlib.suppress(Exception):
            await asyncio.wait_for(server.shutdown(), timeout=3.0)
    hardware.stop()
    store.close()
    sys.stdout.flush()
    return rc


HEATERS_OFF_ATTEMPTS = 3
HEATERS_OFF_TIMEOUT_S = 2.0


async def _heaters_off(service: PadService) -> None:
    """Every channel disabled and the power limit at 0 W, acknowledged by the firmware, before the
    hardware is stopped. The firmware loop was cancelled, maybe mid-request (a late reply could be
    taken for the answer to this write): the port is reopened first, and a failed write retried."""
    plan = service.plan
    if plan is None:
        return
    off = BudgetPlan(power_limit_w=0.0, channels=tuple(dataclasses.replace(c, enabled=False) for c in plan.channels),
                     heating_on=False, band=None, polarity=plan.polarity, reason="service stopping", estimated_power_w={})
    problem: Exception | None = None
    try:
        for _ in range(HEATERS_OFF_ATTEMPTS):
            try:
                await asyncio.wait_for(service.link.connect(), HEATERS_OFF_TIMEOUT_S)
                await asyncio.wait_for(service.link.write_plan(off, reference_temp_c=None), HEATERS_OFF_TIMEOUT_S)
            except (PadLinkError, PadServiceError, asyncio.TimeoutError, OSError) as exc:
                problem = exc
                continue
            service.event("service", "heaters switched off (the firmware acknowledged every channel disabled, 0 W)")
            return
        log.warning("could not switch the heaters off on the way out: %s (the firmware watchdog will)", problem)
    finally:
        service.link.close()
