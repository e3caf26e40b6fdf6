"""``tland pad``: run the pad service.

    tland pad --sim                      padfw-sim on a pseudo-terminal + simulated I2C, no set-up
    tland pad --config pad.toml          real hardware (serial port, I2C bus) as configured

On start it prints one line to stdout, for scripts and test fixtures:

    tland-pad ready http=http://127.0.0.1:8080 zenoh=tcp/127.0.0.1:7447 pad_id=pad-01

and logs to stderr. Ctrl-C (SIGINT) or SIGTERM stops it cleanly (heaters off first).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from pad_service.config import (
    DEFAULT_HTTP,
    DEFAULT_ZENOH_LISTEN,
    DEV_OPERATOR_TOKEN,
    REPO_WEB_DIR,
    ServiceConfig,
    SimConfig,
    ZenohMode,
    load_config,
    pad_info_from_file,
    parse_host_port,
)
from pad_service.errors import ConfigError, PadServiceError
from protocol import clikit
from protocol.errors import InvalidIdError
from protocol.keys import validate_id
from protocol.messages import Site
from protocol.zenoh_config import open_error

if TYPE_CHECKING:
    from pad_service.runner import Hardware


def build_parser() -> argparse.ArgumentParser:
    p = clikit.parser(
        "tland pad",
        description="Run the landing pad service: Modbus master to the pad firmware, I2C sensors (INA226 supply "
                    "power, MLX90614 background), power budget, thermal readiness, landing sessions over Zenoh, "
                    "a persistent event log and the HTTP API + dashboard.",
        epilog="With --sim the service starts padfw-sim (the firmware on a plant model) on a pseudo-terminal and "
               "simulated I2C chips; without --key/--trust it generates a throw-away fleet (root, trust store, this pad's "
               f"key) in a temporary directory and prints where; the operator token defaults to {DEV_OPERATOR_TOKEN!r} "
               "(never on a field pad). A field pad needs its own key: see tland keys --help. "
               f"With --sim and no --config the event log and padfw-sim's tty link go to {clikit.default_out('pad-data')}/ "
               "under the current directory (--data-dir); a config's [store] data_dir is relative to the config file.",
    )
    src = p.add_argument_group("what to run")
    src.add_argument("--sim", action="store_true", help="simulated hardware: padfw-sim on a pty + simulated I2C")
    src.add_argument("--config", type=Path, help="pad.toml (see pad_service/examples/pad.toml); --sim may use one too")
    src.add_argument("--pad", type=Path, metavar="FILE", help="PadInfo JSON with the geometry (overrides the config's)")
    ident = p.add_argument_group("identity")
    ident.add_argument("--pad-id", metavar="ID", help="this pad's id (default: the config's, else pad-01)")
    ident.add_argument("--name", help="the pad's human-readable name in its info (default: the config's)")
    ident.add_argument("--site", metavar="LAT,LON", help="site in degrees, optionally LAT,LON,ALT_M,HEADING_DEG")
    net = p.add_argument_group("network")
    net.add_argument("--zenoh-listen", metavar="ENDPOINT", action="append",
                     help=f"zenoh listen endpoint (repeatable; default {DEFAULT_ZENOH_LISTEN})")
    net.add_argument("--zenoh-connect", metavar="ENDPOINT", action="append", help="zenoh endpoint to connect to (repeatable)")
    net.add_argument("--zenoh-mode", choices=[m.value for m in ZenohMode],
                     help="zenoh session mode; client needs --zenoh-connect (default: the config's, else peer)")
    net.add_argument("--zenoh-config", type=Path, metavar="FILE", help="zenoh JSON5 config (TLS/mTLS, access control)")
    net.add_argument("--http", metavar="HOST:PORT", help=f"HTTP bind (default {DEFAULT_HTTP}; port 0 picks a free one)")
    net.add_argument("--no-http", action="store_true", help="do not serve HTTP")
    net.add_argument("--public-url", metavar="URL", help="dashboard URL advertised in the pad info (default: the bound one)")
    net.add_argument("--tls-cert", type=Path, metavar="PEM", help="serve HTTPS (and wss://) with this certificate; "
                     "needs --tls-key ([http] tls_cert_file)")
    net.add_argument("--tls-key", type=Path, metavar="PEM", help="the certificate's private key ([http] tls_key_file)")
    net.add_argument("--allowed-host", metavar="HOST", action="append",
                     help="a Host header value the HTTP API answers (repeatable; default: loopback, the bound address "
                          "and the --public-url host; '*' answers any): requests naming another host get 400")
    net.add_argument("--web-dir", type=Path, help=f"dashboard directory served at / (default {REPO_WEB_DIR})")
    hw = p.add_argument_group("hardware")
    hw.add_argument("--firmware-port", metavar="DEV", help="serial port of the firmware (with --sim: attach to this "
                                                              "port, e.g. a running padfw-sim, instead of starting one)")
    hw.add_argument("--baud", type=clikit.positive_int, metavar="BAUD",
                    help="serial baud rate of the firmware link (default: the config's, else 115200)")
    data = p.add_argument_group("data and security")
    data.add_argument("--data-dir", type=Path, metavar="DIR",
                      help=f"where the SQLite event log (pad.db) and padfw-sim's tty link live; printed at start "
                           f"(default: the config's [store] data_dir, else {clikit.default_out('pad-data')})")
    data.add_argument("--operator-token", metavar="TOKEN", help="bearer token for the HTTP controls")
    data.add_argument("--lease-s", type=clikit.positive_float, metavar="S", help="session lease in seconds (default 15 s)")
    data.add_argument("--key", type=Path, metavar="FILE", help="this pad's private key (tland keys new --role pad); "
                      "its certificate FILE.cert beside it (default: [trust] key_file of the config)")
    data.add_argument("--trust", type=Path, metavar="FILE", help="the fleet trust store (tland keys fleet-init; "
                      "default: [trust] trust_file of the config)")
    sim = p.add_argument_group("simulation (--sim)")
    sim.add_argument("--time-scale", type=clikit.float_in(0.1, 1000), metavar="N",
                     help="padfw-sim runs N simulated seconds per wall second, 0.1..1000 (default 1)")
    sim.add_argument("--ambient-c", type=clikit.float_in(-40, 60), metavar="T",
                     help="air temperature of the plant model, degC, -40..60 (default 20)")
    sim.add_argument("--background-c", type=clikit.float_in(-40, 80), metavar="T",
                     help="ground temperature, degC, -40..80 (default: the ambient)")
    p.add_argument("--print-config", action="store_true", help="print the resulting configuration and exit")
    clikit.add_logging(p)
    return p


def _site(text: str, base: Site) -> Site:
    parts = [x.strip() for x in text.split(",")]
    if len(parts) not in (2, 3, 4):
        raise ConfigError("command line", "--site", f"must be LAT,LON[,ALT_M[,HEADING_DEG]], got {text!r}")
    try:
        nums = [float(x) for x in parts]
    except ValueError:
        raise ConfigError("command line", "--site", f"must be numbers, got {text!r}") from None
    try:
        return Site(lat_deg=nums[0], lon_deg=nums[1], alt_m=nums[2] if len(nums) > 2 else base.alt_m,
                    heading_deg=nums[3] if len(nums) > 3 else base.heading_deg)
    except ValueError as exc:
        raise ConfigError("command line", "--site", str(exc).splitlines()[-1].strip()) from None


def config_from_args(args: argparse.Namespace) -> ServiceConfig:
    if not args.sim and args.config is None:
        raise ConfigError("command line", "", "give --config pad.toml (real hardware) or --sim")
    cfg = load_config(args.config, sim=args.sim)
    pad = pad_info_from_file(args.pad) if args.pad else cfg.pad
    upd: dict = {}
    if args.pad_id:
        try:
            upd["pad_id"] = validate_id(args.pad_id, "pad id")
        except InvalidIdError as exc:
            raise ConfigError("command line", "--pad-id", str(exc)) from None
    if args.name:
        upd["name"] = args.name
    if args.site:
        upd["site"] = _site(args.site, pad.site)
    if upd:
        pad = pad.model_copy(update=upd)
    zen = cfg.zenoh
    if args.zenoh_listen:
        zen = dataclasses.replace(zen, listen=tuple(args.zenoh_listen))
    if args.zenoh_connect:
        zen = dataclasses.replace(zen, connect=tuple(args.zenoh_connect))
    if args.zenoh_mode:
        zen = dataclasses.replace(zen, mode=ZenohMode(args.zenoh_mode))
        if zen.mode is ZenohMode.CLIENT:
            zen = dataclasses.replace(zen, listen=tuple(args.zenoh_listen or ()))
    if args.zenoh_config:
        if not args.zenoh_config.is_file():
            raise ConfigError("command line", "--zenoh-config", f"does not exist: {args.zenoh_config}")
        zen = dataclasses.replace(zen, config_file=args.zenoh_config)
    if zen.mode is ZenohMode.CLIENT and not zen.connect:
        raise ConfigError("command line", "--zenoh-connect", "is needed in client mode")
    http = cfg.http
    if args.http:
        host, port = parse_host_port(args.http)
        http = dataclasses.replace(http, host=host, port=port)
    if args.no_http:
        http = dataclasses.replace(http, enabled=False)
    if args.public_url:
        if not args.public_url.startswith(("http://", "https://")):
            raise ConfigError("command line", "--public-url", f"must start with http:// or https://, got {args.public_url!r}")
        http = dataclasses.replace(http, public_url=args.public_url)
    if args.tls_cert or args.tls_key:
        for flag, path in (("--tls-cert", args.tls_cert), ("--tls-key", args.tls_key)):
            if path is not None and not path.is_file():
                raise ConfigError("command line", flag, f"does not exist: {path}")
        http = dataclasses.replace(http, tls_cert_file=args.tls_cert or http.tls_cert_file,
                                   tls_key_file=args.tls_key or http.tls_key_file)
        if (http.tls_cert_file is None) != (http.tls_key_file is None):
            raise ConfigError("command line", "--tls-cert/--tls-key", "HTTPS (tls) needs both the certificate and its key")
    if args.allowed_host:
        http = dataclasses.replace(http, allowed_hosts=tuple(h.lower() for h in args.allowed_host))
    if args.operator_token:
        if len(args.operator_token) < 8:
            raise ConfigError("command line", "--operator-token", "must be at least 8 characters")
        http = dataclasses.replace(http, operator_token=args.operator_token)
    http = dataclasses.replace(http, web_dir=args.web_dir or http.web_dir or REPO_WEB_DIR)
    fw = cfg.firmware
    if args.firmware_port:
        fw = dataclasses.replace(fw, port=args.firmware_port)
    if args.baud:
        from pad_service.config import BAUD_RATES
        if args.baud not in BAUD_RATES:
            raise ConfigError("command line", "--baud", f"must be one of {', '.join(map(str, BAUD_RATES))}")
        fw = dataclasses.replace(fw, baudrate=args.baud)
    store = cfg.store
    if args.data_dir:
        store = dataclasses.replace(store, data_dir=args.data_dir)
    elif args.config is None:  # --sim without a config: under ./out, not the current directory itself
        store = dataclasses.replace(store, data_dir=clikit.default_out("pad-data"))
    key_file = args.key or cfg.key_file
    trust_file = args.trust or cfg.trust_file
    sessions = cfg.sessions
    if args.lease_s is not None:
        try:
            sessions = dataclasses.replace(sessions, lease_s=args.lease_s)
        except ValueError as exc:
            raise ConfigError("command line", "--lease-s", str(exc)) from None
    simcfg = cfg.sim
    if args.sim:
        simcfg = simcfg or SimConfig()
        if args.time_scale is not None:
            if not 0.1 <= args.time_scale <= 1000:
                raise ConfigError("command line", "--time-scale", f"must be in 0.1..1000, got {args.time_scale:g}")
            simcfg = dataclasses.replace(simcfg, time_scale=args.time_scale)
        if args.ambient_c is not None:
            if not -40 <= args.ambient_c <= 60:
                raise ConfigError("command line", "--ambient-c", f"must be in -40..60 C, got {args.ambient_c:g}")
            simcfg = dataclasses.replace(simcfg, ambient_c=args.ambient_c)
        if args.background_c is not None:
            if not -40 <= args.background_c <= 80:
                raise ConfigError("command line", "--background-c", f"must be in -40..80 C, got {args.background_c:g}")
            simcfg = dataclasses.replace(simcfg, background_c=args.background_c)
    elif any(v is not None for v in (args.time_scale, args.ambient_c, args.background_c)):
        raise ConfigError("command line", "--time-scale/--ambient-c/--background-c", "only apply with --sim")
    return dataclasses.replace(cfg, pad=pad, zenoh=zen, http=http, firmware=fw, store=store, key_file=key_file, trust_file=trust_file, sim=simcfg,
                               sessions=sessions)


def _throwaway_fleet(cfg: ServiceConfig) -> ServiceConfig:
    """``--sim`` without keys: a fresh fleet in a temporary directory (said on stderr)."""
    import tempfile

    from protocol.trust import make_fleet
    d = Path(tempfile.mkdtemp(prefix="tland-sim-fleet-"))
    fleet = make_fleet(d, fleet="sim-throwaway", pads=[cfg.pad_id])
    print(f"tland pad: --sim without --key/--trust: generated a throw-away fleet in {d} (trust store {fleet.trust}; "
          f"certify vehicles with `tland keys new --role vehicle --id ID --out {d}` and "
          f"`tland keys sign --root {fleet.root_path} {d}/ID.pub`)", file=sys.stderr)
    return dataclasses.replace(cfg, key_file=fleet.key(cfg.pad_id), trust_file=fleet.trust)


def operator_main(argv: list[str]) -> int:
    """``tland pad operator add NAME``: a named account in the pad config (:mod:`pad_service.operators`)."""
    from pad_service.operators import Role, account_toml, hash_token, new_token, validate_name
    p = clikit.parser("tland pad operator", "Manage the pad's named operator accounts.")
    sub = p.add_subparsers(dest="cmd", required=True)
    add = sub.add_parser("add", help="add an account: makes a token, prints it once, appends its salted hash to the config",
                         description="Make a random token for NAME, print it once (it is stored nowhere), and append "
                                     "[[http.operators]] with its scrypt hash to the config. The dashboard's login takes "
                                     "NAME and the token; the API takes Authorization: Bearer NAME:TOKEN.")
    add.add_argument("name", help="the account name (the dashboard's login name)")
    add.add_argument("--config", type=Path, required=True, help="the pad.toml to add the account to")
    add.add_argument("--role", choices=[r.value for r in Role], default=Role.OPERATOR.value,
                     help="operator: may act; viewer: may log in and watch")
    args = p.parse_args(argv)
    import tomllib
    try:
        name = validate_name(args.name)
        doc = tomllib.loads(args.config.read_text()) if args.config.exists() else {}
    except (ValueError, OSError) as exc:  # tomllib.TOMLDecodeError is a ValueError
        print(f"tland pad operator: {args.config}: {exc}", file=sys.stderr)
        return 2
    if any(isinstance(o, dict) and o.get("name") == name for o in doc.get("http", {}).get("operators", [])):
        print(f"tland pad operator: {args.config} already has an operator {name!r}", file=sys.stderr)
        return 2
    token = new_token()
    with open(args.config, "a") as f:
        f.write(account_toml(name, Role(args.role), hash_token(token)))
    print(f"added {args.role} {name} to {args.config}; log in as {name} with this token (shown once):")
    print(token)
    return 0


def main(argv: list[str], *, sim_hardware: Callable[[ServiceConfig, bool], Hardware] | None = None) -> int:
    """``sim_hardware(cfg, attach_port)`` makes the simulated hardware ``--sim`` runs on; the
    simulator passes it (``tland pad --sim`` runs :func:`sim.padrun.main`), this package cannot."""
    if argv[:1] == ["operator"]:
        return operator_main(argv[1:])
    args = build_parser().parse_args(argv)
    level = clikit.setup_logging(args, noisy=("uvicorn.access", "zenoh"))
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL if level > logging.DEBUG else logging.DEBUG)
    try:
        cfg = config_from_args(args)
    except ConfigError as exc:
        print(f"tland pad: {exc}", file=sys.stderr)
        return 2
    if args.sim and (cfg.key_file is None or cfg.trust_file is None):
        cfg = _throwaway_fleet(cfg)
    if args.print_config:
        from pad_service.config import to_json
        print(to_json(cfg))
        return 0
    clikit.announce("tland pad", "data (event log pad.db)", cfg.store.data_dir)
    from pad_service.runner import PadHardware, run
    if args.sim and sim_hardware is None:
        print("tland pad: --sim needs the simulator (sim.padrun), which `tland pad --sim` runs", file=sys.stderr)
        return 2
    try:
        hardware = sim_hardware(cfg, args.firmware_port is not None) if sim_hardware and args.sim else PadHardware()
        return run(cfg, hardware=hardware)
    except PadServiceError as exc:
        if isinstance(exc, ConfigError) and exc.source == "zenoh" and exc.__cause__ is not None:
            exc = open_error(exc.__cause__, listen=cfg.zenoh.listen, connect=cfg.zenoh.connect)  # no Rust paths
        print(f"tland pad: {exc}", file=sys.stderr)
        return 1
