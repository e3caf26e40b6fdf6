"""``tland pad --sim``: the pad service on simulated hardware.

:func:`main` is ``tland pad --sim`` (``tland`` sends a ``pad`` command line that has ``--sim``
here): the same parser and options as :func:`pad_service.cli.main`, run on :class:`SimHardware`,
which the service's runner takes by injection (so :mod:`pad_service` never imports the simulator).

:class:`PadfwSupervisor` starts padfw-sim (built on demand by :mod:`sim.padfw`) on a fresh
pseudo-terminal, points the stable symlink ``<data_dir>/padfw.tty`` at it, writes its pid to
``<data_dir>/padfw-sim.pid``, and starts it again (after ``restart_delay_s``, 2 s: longer than the service's 1 s staleness
limit, so a crash is always visible as STALE) whenever it exits
(killed by a test, crashed): the service keeps opening the symlink and so recovers on its own.
``TLAND_PADFW_SIM=/path/to/padfw-sim`` uses a prebuilt executable instead of building one.
padfw-sim runs in its own session (process group): a signal to the service's group (Ctrl-C at a
terminal, the demo's ``killpg``) reaches the service alone, which switches the heaters off through
the firmware and only then stops it (:meth:`PadfwSupervisor.stop`, from the runner's shutdown).

:func:`make_sim_bus` wires a :class:`~sim.padbus.SimSMBus` whose INA226 measures the
plant's true electrical power (plus ``quiescent_w`` of electronics) at the supply voltage, and
whose MLX90614 sees the plant's true ground temperature, both with seeded sensor noise.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import os
import random
import signal
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pad_service import cli as pad_cli
from pad_service.config import ServiceConfig
from pad_service.errors import PadServiceError
from pad_service.modbus import SimPlant
from sim.padbus import SimINA226, SimMLX90614, SimSMBus
from sim.padfw import PadfwBuildError, PadfwSim, PadfwSimError, build_padfw

if TYPE_CHECKING:
    from pad_service.service import PadService

log = logging.getLogger("tland.pad.sim")

PADFW_ENV = "TLAND_PADFW_SIM"  # path of a prebuilt padfw-sim executable (skips the build)
SIM_QUIESCENT_W = 0.35  # controller, fans and the INA226 itself
MLX_NOISE_K = 0.05
INA_NOISE_A = 0.002


def find_padfw_sim() -> Path:
    """The padfw-sim executable: ``$TLAND_PADFW_SIM``, else :func:`sim.padfw.build_padfw` (builds
    if needed)."""
    override = os.environ.get(PADFW_ENV)
    if override:
        return Path(override)
    try:
        return Path(build_padfw())
    except PadfwBuildError as exc:
        raise PadServiceError(f"cannot build padfw-sim: {exc}") from exc


def kill_stale_padfw(pid_path: Path) -> int | None:
    """Kill the padfw-sim a previous, killed service left behind (its pid file survived it).
    Only a process whose command line is padfw-sim's is touched. Returns the pid killed."""
    try:
        pid = int(pid_path.read_text().strip())
    except (OSError, ValueError):
        return None
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
    except OSError:
        cmdline = b""
    if not cmdline.endswith(b"padfw-sim"):
        return None
    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:
        return None
    log.warning("killed padfw-sim pid %d left behind by a previous run", pid)
    return pid


class PadfwSupervisor:
    """Keeps one :class:`sim.padfw.PadfwSim` running behind a stable symlink."""

    def __init__(self, data_dir: Path, *, time_scale: float, ambient_c: float, restart_delay_s: float = 2.0):
        self.data_dir = Path(data_dir)
        self.time_scale = time_scale
        self.ambient_c = ambient_c
        self.restart_delay_s = restart_delay_s
        self.link_path = self.data_dir / "padfw.tty"
        self.pid_path = self.data_dir / "padfw-sim.pid"
        self.sim: PadfwSim | None = None
        self.starts = 0
        self._stopping = False
        self._exe: Path | None = None

    def start(self) -> Path:
        """Start padfw-sim and return the stable symlink to its pty."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        if self.sim is None:
            kill_stale_padfw(self.pid_path)
        try:
            if self._exe is None:
                self._exe = find_padfw_sim()
            # Own process group: Ctrl-C of `tland pad --sim` (SIGINT to the whole foreground group)
            # must not stop the firmware before the service has switched the heaters off through it.
            sim = PadfwSim(time_scale=self.time_scale, ambient_c=self.ambient_c, binary=self._exe,
                           new_session=True).start()
        except (PadfwBuildError, PadfwSimError, ValueError, OSError) as exc:
            raise PadServiceError(f"cannot start padfw-sim: {exc}") from exc
        tmp = self.link_path.with_suffix(".tmp")
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        os.symlink(sim.port, tmp)
        os.replace(tmp, self.link_path)
        self.pid_path.write_text(f"{sim.pid}\n")
        self.sim = sim
        self.starts += 1
        log.info("padfw-sim pid %d on %s (-> %s), time scale %g", sim.pid, sim.port, self.link_path, self.time_scale)
        return self.link_path

    async def supervise(self, on_restart: Callable[[str], None] | None = None) -> None:
        while not self._stopping:
            sim = self.sim
            if sim is not None and not sim.running:
                msg = f"padfw-sim (pid {sim.pid}) exited with {sim.returncode}; restarting in {self.restart_delay_s:g} s"
                log.warning(msg)
                if on_restart:
                    on_restart(msg)
                await asyncio.sleep(self.restart_delay_s)
                if self._stopping:
                    break
                try:
                    await asyncio.to_thread(self.start)
                except PadServiceError as exc:
                    log.error("padfw-sim restart failed: %s", exc)
                    await asyncio.sleep(2.0)
                continue
            await asyncio.sleep(0.1)

    def stop(self) -> None:
        self._stopping = True
        if self.sim is not None and self.sim.running:
            self.sim.stop(timeout_s=3.0)
        try:
            self.pid_path.unlink()
        except OSError:
            pass


def make_sim_bus(plant: Callable[[], SimPlant | None], supply_v: Callable[[], float], *,
                 extra_load_w: Callable[[], float] = lambda: 0.0, ina_address: int = 0x40,
                 mlx_address: int = 0x5A, shunt_ohm: float = 0.01, ambient_c: float = 20.0, seed: int = 0) -> tuple[SimSMBus, SimINA226, SimMLX90614]:
    rng = random.Random(seed)

    def supply() -> tuple[float, float]:
        p = plant()
        v = supply_v() or 12.0
        watts = (p.total_power_w if p is not None else 0.0) + SIM_QUIESCENT_W + extra_load_w()
        return v, watts / v + rng.gauss(0.0, INA_NOISE_A)

    def ir() -> tuple[float, float]:
        p = plant()
        if p is None:
            return ambient_c, ambient_c
        return p.background_c + rng.gauss(0.0, MLX_NOISE_K), p.ambient_c + rng.gauss(0.0, MLX_NOISE_K)

    ina = SimINA226(supply, address=ina_address, shunt_ohm=shunt_ohm)
    mlx = SimMLX90614(ir, address=mlx_address)
    return SimSMBus([ina, mlx]), ina, mlx


class SimHardware:
    """The pad's hardware for :func:`pad_service.runner.run`: padfw-sim under a
    :class:`PadfwSupervisor` (unless ``attach_port``: then the configured firmware port, e.g. a
    padfw-sim someone else runs) and the simulated I2C bus of :func:`make_sim_bus`."""

    simulated = True

    def __init__(self, cfg: ServiceConfig, attach_port: bool = False):
        self.supervisor: PadfwSupervisor | None = None
        if not attach_port:
            s = cfg.sim
            if s is None:
                raise PadServiceError("simulated hardware needs the [sim] configuration (load_config(..., sim=True))")
            self.supervisor = PadfwSupervisor(cfg.store.data_dir, time_scale=s.time_scale, ambient_c=s.ambient_c)

    def start(self, cfg: ServiceConfig) -> ServiceConfig:
        if self.supervisor is not None:
            port = self.supervisor.start()
            cfg = dataclasses.replace(cfg, firmware=dataclasses.replace(cfg.firmware, port=str(port)))
        return dataclasses.replace(cfg, i2c=dataclasses.replace(cfg.i2c, quiescent_w=max(cfg.i2c.quiescent_w, SIM_QUIESCENT_W)))

    def open_bus(self, cfg: ServiceConfig, service: Callable[[], PadService | None]) -> SimSMBus:
        def plant() -> SimPlant | None:
            s = service()
            return s.plant if s is not None else None

        def supply_v() -> float:
            s = service()
            return s.fw_status.supply_v if s is not None and s.fw_status else 12.0

        def extra_load_w() -> float:
            s = service()
            return s.sim_extra_load_w if s is not None else 0.0

        bus, _, _ = make_sim_bus(plant, supply_v, extra_load_w=extra_load_w, ina_address=cfg.i2c.ina226_address,
                                 mlx_address=cfg.i2c.mlx90614_address, shunt_ohm=cfg.i2c.shunt_ohm,
                                 ambient_c=cfg.sim.ambient_c if cfg.sim else 20.0)
        return bus

    def background(self, event: Callable[[str], None]) -> Coroutine[Any, Any, None] | None:
        return self.supervisor.supervise(event) if self.supervisor is not None else None

    def stop(self) -> None:
        if self.supervisor is not None:
            self.supervisor.stop()


def main(argv: list[str]) -> int:
    """``tland pad --sim ...``: :func:`pad_service.cli.main` on :class:`SimHardware`."""
    return pad_cli.main(argv, sim_hardware=SimHardware)
