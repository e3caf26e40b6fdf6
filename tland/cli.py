"""The one command line, ``tland``, and its subcommands.

Each subcommand lives in the package that owns it and is imported only when used, so
``tland protocol`` starts without importing OpenCV or zenoh. A subcommand entry is a function
``main(argv: list[str]) -> int`` that builds its own argparse parser (and so its own ``--help``).

``experiment NAME`` and ``bench NAME`` dispatch once more on NAME through the tables below.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence

# name -> ("module:function", one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "protocol": ("protocol.cli:main", "the contract: register map header, JSON schemas, validation"),
    "keys": ("protocol.keys_cli:main", "device keys and the fleet trust store: fleet-init, new, sign, show, revoke"),
    "firmware-sim": ("sim.firmware_sim:main", "build (if needed) and run padfw-sim, the pad firmware on a plant model"),
    "pad": ("tland.cli:pad_main", "run the pad service (--sim for simulated hardware)"),
    "registry": ("registry.cli:main", "run the fleet landing-site registry"),
    "onboard": ("onboard.cli:main", "run the onboard landing system next to a flight controller"),
    "sim-fc": ("sim.fc.cli:main", "run the MAVLink flight-controller simulator (PX4-like or ArduPilot-like)"),
    "render-sequence": ("sim.scenarios:main", "render a thermal recording of a scenario"),
    "replay": ("onboard.replay:main", "run detector and estimator on a recording"),
    "experiment": ("tland.cli:experiment_main", "run one of the paper's experiments (see `tland experiment --help`)"),
    "bench": ("tland.cli:bench_main", "run a benchmark (see `tland bench --help`)"),
    "demo": ("sim.demo:main", "run the whole system on simulated hardware"),
}

EXPERIMENTS: dict[str, tuple[str, str]] = {
    "perception": ("sim.experiments.perception:perception_main", "open-loop perception errors on a scenario vs the paper"),
    "step-takeoff": ("sim.experiments.accuracy:step_takeoff_main", "closed-loop stepwise takeoff (paper Fig. 10a)"),
    "circle": ("sim.experiments.accuracy:circle_main", "closed-loop 8 m circle with yaw through 360 deg (paper Fig. 10b)"),
    "hover-mocap": ("sim.experiments.accuracy:hover_mocap_main", "30 s hover at 0.5-2 m (paper Table 2)"),
    "takeoff-landing": ("sim.experiments.takeoff_landing:takeoff_landing_main", "from the pad to 15 m and back"),
    "landing-mc": ("sim.experiments.monte_carlo:landing_mc_main", "Monte Carlo landings from 15 m"),
    "faults": ("sim.experiments.faults:faults_main", "fault scenarios: not-ready pad, dropouts, outliers, frozen camera"),
    "sitl-flights": ("sim.sitl.flight:matrix_main", "the landing flights on real autopilots (SITL) and sim-fc, one table"),
}

BENCHES: dict[str, tuple[str, str]] = {
    "firmware": ("sim.bench.firmware:main", "pad firmware: warm-up vs bound, power cap, fault reaction, Modbus RTT, fuzz"),
    "pad": ("sim.bench.pad:main", "pad service: time to READY, Zenoh query/session latency, publish latency"),
    "perception": ("sim.bench.perception:main", "detector + estimator per-frame time vs a naive baseline, replay RSS"),
    "registry": ("sim.bench.registry:main", "registry under 200 simulated pads: query latency p50/p99"),
    "latency": ("sim.bench.latency:main", "onboard real-time path: frame-to-setpoint latency and setpoint rate"),
    "abuse": ("sim.bench.abuse:main", "pad service under abuse: /api/status p50/p99 with 200 dashboards and 300 malformed puts/s"),
    "noise": ("sim.bench.noise:main", "pad service on a byte-corrupting serial line: fresh status fraction, time STALE"),
}


class CommandUnavailable(RuntimeError):
    """A subcommand's module is not installed in this build."""


def _resolve(target: str) -> Callable[[list[str]], int]:
    module_name, _, func_name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        # Only "this very module is missing" means unavailable; a missing dependency inside it is a bug.
        if exc.name and module_name.startswith(exc.name):
            raise CommandUnavailable(f"{target} is not part of this build") from exc
        raise
    return getattr(module, func_name)


def _usage(prog: str, table: dict[str, tuple[str, str]], what: str) -> str:
    width = max(len(name) for name in table)
    lines = [f"usage: {prog} {what} [options]   ({prog} {what} --help for its options)"]
    if prog == "tland":
        lines.append("       tland --version")
    lines += ["", f"{what}s:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in table.items()]
    return "\n".join(lines)


def _dispatch(prog: str, table: dict[str, tuple[str, str]], what: str, argv: Sequence[str]) -> int:
    argv = list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage(prog, table, what))
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in table:
        print(f"{prog}: unknown {what} {name!r}\n\n{_usage(prog, table, what)}", file=sys.stderr)
        return 2
    try:
        func = _resolve(table[name][0])
    except CommandUnavailable as exc:
        print(f"{prog} {name}: not available: {exc}", file=sys.stderr)
        return 2
    return int(func(rest) or 0)


# `tland pad` runs the pad service; with --sim the simulator's entry point, which runs the same
# command line on simulated hardware (pad_service itself never imports sim).
PAD = "pad_service.cli:main"
PAD_SIM = "sim.padrun:main"


def pad_main(argv: list[str]) -> int:
    target = PAD_SIM if "--sim" in argv else PAD
    try:
        func = _resolve(target)
    except CommandUnavailable as exc:
        print(f"tland pad: not available: {exc}", file=sys.stderr)
        return 2
    return int(func(list(argv)) or 0)


def experiment_main(argv: list[str]) -> int:
    return _dispatch("tland experiment", EXPERIMENTS, "NAME", argv)


def bench_main(argv: list[str]) -> int:
    return _dispatch("tland bench", BENCHES, "NAME", argv)


def main(argv: Sequence[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if list(argv[:1]) in (["--version"], ["-V"]):
        from protocol.clikit import version

        print(f"tland {version()}")
        return 0
    try:
        return _dispatch("tland", COMMANDS, "COMMAND", argv)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
