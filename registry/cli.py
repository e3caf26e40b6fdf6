"""``tland registry``: the fleet landing-site registry, a site router, simulated pads.

    tland registry [serve] [--db PATH | --dsn URL] [--http HOST:PORT] [--zenoh-connect EP]...
    tland registry router --listen EP [--connect EP]...      one site's Zenoh router
    tland registry simpads --count N --connect EP ...         N lightweight simulated pads

Each prints one machine-readable line on stdout when it is up, for scripts and test fixtures::

    tland-registry ready http=http://127.0.0.1:8090 zenoh=tcp/127.0.0.1:7447 pads=3
    tland-router ready zenoh=tcp/127.0.0.1:7450
    tland-simpads ready count=200 zenoh=tcp/127.0.0.1:7450

and logs to stderr. SIGINT / SIGTERM stop them cleanly (the store is flushed).
"""

from __future__ import annotations

import argparse
import logging
import signal
import socket
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from protocol import clikit
from registry.errors import RegistryError
from registry.zenoh_config import DEFAULT_CONNECT, MODES, ZenohSettings

DEFAULT_HTTP = "127.0.0.1:8090"
DEFAULT_DB = clikit.default_out("registry", "registry.db")

_DESCRIPTION = """\
The fleet landing-site registry. It discovers pads over Zenoh by their liveliness tokens
(tland/pad/*/alive), fetches each pad's info, follows its status, keeps records and a status
history in SQLite (WAL; the default) or PostgreSQL (--dsn; replicas may share one), and answers "which pads are ready near me":

  over Zenoh:  tland/registry/pads?near=LAT,LON;radius_m=R;ready=true;limit=N
               tland/registry/pad/{pad_id}?since=UNIX_S;limit=N
  over HTTP:   /api/pads, /api/pads/nearest, /api/pads/{pad_id}, /api/health; the fleet page at /

Other commands: `tland registry router --help` (a site's Zenoh router),
`tland registry simpads --help` (simulated pads for load tests).
"""


def _host_port(text: str, option: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"{option} expects HOST:PORT, got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{option} port must be an integer, got {port!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"{option} port must be 0..65535, got {p}")
    return host, p


def _lat_lon(text: str) -> tuple[float, float]:
    try:
        lat_s, lon_s = text.split(",")
        lat, lon = float(lat_s), float(lon_s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"LAT,LON out of range: {text!r}")
    return lat, lon


def _add_zenoh(p: argparse.ArgumentParser, default_mode: str) -> None:
    g = p.add_argument_group("zenoh (multicast scouting is off; give endpoints)")
    g.add_argument("--zenoh-mode", choices=MODES, default=default_mode, help="zenoh session mode")
    g.add_argument("--zenoh-listen", action="append", default=[], metavar="EP",
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7460 (repeatable)")
    g.add_argument("--zenoh-connect", action="append", default=[], metavar="EP",
                   help="endpoint to connect to: a pad, a site router (repeatable)")
    g.add_argument("--zenoh-config", metavar="FILE", default=None,
                   help="zenoh JSON5 file for TLS/mTLS and access control (as the pad service's); "
                        "mode and endpoints given here apply on top")


def _settings(args: argparse.Namespace, default_connect: tuple[str, ...] = ()) -> ZenohSettings:
    connect = tuple(args.zenoh_connect)
    if not connect and not args.zenoh_listen:
        connect = default_connect
    if args.zenoh_config and not args.zenoh_connect:
        connect = ()  # the file says where to connect
    return ZenohSettings(mode=args.zenoh_mode, listen=tuple(args.zenoh_listen), connect=connect,
                         config_file=args.zenoh_config, where="--zenoh-*")


def _logging(args: argparse.Namespace) -> None:
    clikit.setup_logging(args, noisy=("zenoh", "uvicorn"))


def _wait_for_signal() -> None:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.wait(1.0):
        pass


# -- serve -----------------------------------------------------------------------------------

def serve_main(argv: list[str]) -> int:
    p = clikit.parser("tland registry", _DESCRIPTION)
    store = p.add_mutually_exclusive_group()
    store.add_argument("--db", type=Path, metavar="PATH",
                       help=f"SQLite database file, printed at start (default: {DEFAULT_DB} under the current directory)")
    store.add_argument("--dsn", help="store URL instead of --db: sqlite:///ABS/PATH, or postgresql://USER[:PASSWORD]@HOST[:PORT]/DB "
                            "(libpq syntax; several registries may share one PostgreSQL database, see registry/README.md)")
    p.add_argument("--http", default=DEFAULT_HTTP, metavar="HOST:PORT",
                   help=f"HTTP API and fleet page (default {DEFAULT_HTTP}; port 0 = pick a free one and print it)")
    p.add_argument("--no-http", action="store_true", help="Zenoh only, no HTTP server")
    _add_zenoh(p, "peer")
    p.add_argument("--max-status-age-s", type=clikit.positive_float, default=None, metavar="S",
                   help="a READY status older than this many seconds no longer counts as ready (default 5 s)")
    p.add_argument("--history-interval-s", type=clikit.positive_float, default=None, metavar="S",
                   help="write a history sample at least this often per online pad, seconds (default 10 s)")
    p.add_argument("--history-keep-days", type=clikit.positive_float, default=None, metavar="DAYS",
                   help="delete status history older than this many days, in batches every ten minutes (default 30 days)")
    p.add_argument("--dashboard-url", metavar="TEMPLATE",
                   help="link for pads whose info has no dashboard_url, e.g. http://{pad_id}.pads.lan:8080/")
    p.add_argument("--web-dir", type=Path, default=None, help="fleet page directory (default: web/fleet in the repo)")
    trust = p.add_argument_group("trust (registry/README.md, Trust)")
    trust.add_argument("--key", type=Path, metavar="FILE", help="the registry's own private key, which signs its answers "
                       "(tland keys new --role registry; its certificate FILE.cert beside it); required (default: none)")
    trust.add_argument("--trust", type=Path, metavar="FILE", help="the fleet trust store pads are verified against "
                       "(tland keys fleet-init); required (default: none)")
    clikit.add_logging(p)
    args = p.parse_args(argv)
    _logging(args)
    try:
        host, port = _host_port(args.http, "--http")
    except argparse.ArgumentTypeError as exc:
        p.error(str(exc))

    from registry.app import WEB_DIR, create_app
    from registry.service import Registry, RegistryConfig
    from registry.backends import open_store

    try:
        settings = _settings(args, DEFAULT_CONNECT)
        kw: dict[str, object] = {}
        if args.max_status_age_s is not None:
            kw["max_status_age_s"] = args.max_status_age_s
        if args.history_interval_s is not None:
            kw["history_interval_s"] = args.history_interval_s
        if args.history_keep_days is not None:
            kw["history_keep_s"] = args.history_keep_days * 86400.0
        config = RegistryConfig(zenoh=settings, dashboard_url_template=args.dashboard_url, **kw)  # type: ignore[arg-type]
    except RegistryError as exc:
        print(f"tland registry: {exc}", file=sys.stderr)
        return 2
    try:
        db = args.db if args.db is not None or args.dsn is not None else DEFAULT_DB
        if db is not None:
            db.parent.mkdir(parents=True, exist_ok=True)
            clikit.announce("tland registry", "database", db)
        store_ = open_store(db=db, dsn=args.dsn)
    except RegistryError as exc:
        print(f"tland registry: {exc}", file=sys.stderr)
        return 2
    from protocol.trust import Credentials, KeyFileError, Role
    try:
        credentials = Credentials.load(args.key, args.trust, role=Role.REGISTRY)
    except KeyFileError as exc:
        store_.close()
        print(f"tland registry: {exc}", file=sys.stderr)
        return 2

    registry = Registry(config, store_, credentials=credentials)
    try:
        registry.start()
    except RegistryError as exc:
        store_.close()
        print(f"tland registry: {exc}", file=sys.stderr)
        return 1
    try:
        if args.no_http:
            print(f"tland-registry ready http=- zenoh={settings.describe()} pads={registry.snapshot_stats().pads}", flush=True)
            _wait_for_signal()
            return 0
        import uvicorn

        sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            print(f"tland registry: --http {args.http}: cannot bind: {exc}", file=sys.stderr)
            return 1
        sock.listen(128)
        bound = sock.getsockname()[1]
        app = create_app(registry, args.web_dir or WEB_DIR)
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off"))
        print(f"tland-registry ready http=http://{host}:{bound} zenoh={settings.describe()} "
              f"pads={registry.snapshot_stats().pads}", flush=True)
        # uvicorn re-raises SIGINT/SIGTERM after its graceful shutdown, to the handler that was
        # installed before it: make that a no-op so the finally below closes the store.
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: None)
        server.run(sockets=[sock])
        return 0
    finally:
        registry.close()
        store_.close()


# -- router ----------------------------------------------------------------------------------

def router_main(argv: list[str]) -> int:
    p = clikit.parser(
        "tland registry router",
        description="Run one site's Zenoh router (a zenoh Python session in router mode). Pads of "
                    "the site connect to it; the registry connects to every site's router, or the "
                    "routers connect to each other (--connect) and the registry to any one. "
                    "See registry/README.md.")
    p.add_argument("--listen", action="append", required=True, metavar="EP", help="endpoint to listen on (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="EP", help="another site's router (repeatable)")
    p.add_argument("--zenoh-config", metavar="FILE", default=None,
                   help="zenoh JSON5 file for mTLS and the fleet's access control "
                        "(protocol/zenoh_examples/router.json5); mode and endpoints above go on top")
    clikit.add_logging(p)
    args = p.parse_args(argv)
    _logging(args)
    from registry.zenoh_config import open_session

    try:
        settings = ZenohSettings(mode="router", listen=tuple(args.listen), connect=tuple(args.connect),
                                 config_file=args.zenoh_config, where="router")
        session = open_session(settings)
    except RegistryError as exc:
        print(f"tland registry router: {exc}", file=sys.stderr)
        return 1
    try:
        print(f"tland-router ready zenoh={','.join(args.listen)} zid={session.zid()}", flush=True)
        _wait_for_signal()
    finally:
        session.close()
    return 0


# -- simpads ---------------------------------------------------------------------------------

def simpads_main(argv: list[str]) -> int:
    p = clikit.parser(
        "tland registry simpads",
        description="Run N lightweight simulated pads in one process (liveliness token, info and "
                    "status queryables, status published every --period-s). No thermal model: a "
                    "seeded share of them is READY, the rest WARMING. For load tests of the registry.")
    p.add_argument("--count", type=clikit.positive_int, default=200, metavar="N", help="number of simulated pads")
    p.add_argument("--prefix", default="sim", help="pad ids are PREFIX-000, PREFIX-001, ...")
    p.add_argument("--site", type=_lat_lon, default=(48.0803, 11.6380), metavar="LAT,LON", help="centre of the fleet")
    p.add_argument("--spread-m", type=clikit.nonneg_float, default=20_000.0, metavar="M",
                   help="pads are scattered in a disc of this radius, metres")
    p.add_argument("--ready-fraction", type=clikit.fraction, default=0.7, metavar="F",
                   help="share of the pads that are READY (0..1; the rest are WARMING)")
    p.add_argument("--period-s", type=clikit.positive_float, default=1.0, metavar="S",
                   help="each pad publishes its status every this many seconds")
    p.add_argument("--seed", type=int, default=0, help="seed of the pads' positions and states")
    p.add_argument("--fleet", type=Path, required=True, metavar="DIR",
                   help="a fleet directory with fleet-root.key (tland keys fleet-init): each simulated pad gets its "
                        "own certified key there, made on first use (required; simulation only)")
    _add_zenoh(p, "peer")
    clikit.add_logging(p)
    args = p.parse_args(argv)
    _logging(args)
    import random

    from protocol.messages import PadState
    from registry.simpad import SimPadFleet, fleet_infos

    try:
        settings = _settings(args)
        from protocol.trust import Fleet
        keys_dir = Fleet(args.fleet)
        fleet = SimPadFleet(fleet_infos(args.count, center=args.site, spread_m=args.spread_m, seed=args.seed,
                                        prefix=args.prefix), settings=settings, period_s=args.period_s,
                            signer_for=keys_dir.signer)
        rng = random.Random(args.seed)
        for pad_id in fleet.pad_ids:
            fleet.set_state(pad_id, PadState.READY if rng.random() < args.ready_fraction else PadState.WARMING,
                            publish=False)
        fleet.start()
    except (RegistryError, ValueError) as exc:
        print(f"tland registry simpads: {exc}", file=sys.stderr)
        return 1
    try:
        print(f"tland-simpads ready count={args.count} zenoh={settings.describe()}", flush=True)
        _wait_for_signal()
    finally:
        fleet.close()
    return 0


SUBCOMMANDS = {"serve": serve_main, "router": router_main, "simpads": simpads_main}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in SUBCOMMANDS:
        return SUBCOMMANDS[argv[0]](argv[1:])
    return serve_main(argv)
