"""``tland firmware-sim``: the pad firmware on a plant model, on the host (padfw-sim,
:mod:`sim.padfw`) or cross-compiled for Cortex-M0+ on QEMU (``--qemu``, :mod:`sim.padqemu`), serving
Modbus RTU on a new pseudo-terminal whose path is the first line of stdout."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from sim.padfw import PadfwBuildError, PadfwSim
from sim.padqemu import qemu_main


def main(argv: Sequence[str] | None = None) -> int:
    """``tland firmware-sim``: build if needed, then become padfw-sim (same stdout, signals)."""
    from protocol import clikit

    parser = clikit.parser(
        "tland firmware-sim",
        description="Build (if needed) and run padfw-sim: the pad firmware on a Peltier plant model, "
        "serving Modbus RTU (unit 1) on a new pseudo-terminal whose path is the first line of stdout. "
        "Runs until SIGTERM/SIGINT.",
    )
    parser.add_argument("--time-scale", type=clikit.float_in(0.1, 1000), default=1.0, metavar="N",
                        help="simulated seconds per real second, 0.1..1000 (Modbus stays real time)")
    parser.add_argument("--ambient-c", type=clikit.float_in(-40, 60), default=20.0, metavar="T",
                        help="air temperature at start, degC, -40..60")
    parser.add_argument("--port", metavar="DEV", help="attach to this serial device instead of creating a pty "
                        "(default: a new pty)")
    parser.add_argument("--seed", type=int, default=1, help="sensor noise seed")
    parser.add_argument("--emulate-line", action="store_true", help="delay replies by their time on a 115200 baud line")
    parser.add_argument("--qemu", action="store_true", help="run the core cross-compiled for Cortex-M0+ on QEMU's "
                        "mps2-an385 (pad_firmware/ports/qemu_mps2/) instead of the host build")
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.qemu:
        if args.port or args.emulate_line:
            parser.error("--port and --emulate-line are padfw-sim options, not --qemu ones")
        return qemu_main(args.time_scale, args.ambient_c, args.seed)
    try:
        sim = PadfwSim(time_scale=args.time_scale, ambient_c=args.ambient_c, seed=args.seed, port=args.port,
                       emulate_line=args.emulate_line)
        cmd = sim.command()
    except (ValueError, PadfwBuildError) as exc:
        print(f"tland firmware-sim: {exc}", file=sys.stderr)
        return 2
    sys.stdout.flush()
    os.execv(cmd[0], cmd)  # padfw-sim prints the device path itself and handles the signals
    return 0  # not reached


if __name__ == "__main__":
    raise SystemExit(main())
