"""MAVLink connection URLs: pymavlink's forms as pymavlink takes them, MAVSDK's translated.

    check_url("udpin://0.0.0.0:14540")        -> "udpin:0.0.0.0:14540"    (syntax only)
    check_url("serial:///dev/ttyACM0:57600")  -> "/dev/ttyACM0,57600"
    prepare_url(url)                          # check_url, then the local resources (probe_url)
    parse_url(url) -> MavlinkUrl              # what the URL means: transport, listening or not, ...

Accepted as pymavlink takes them (``mavutil.mavlink_connection``), passed on unchanged:

    udpin:HOST:PORT      listen for UDP; PX4's companion link sends to 14540: udpin:0.0.0.0:14540
    udpout:HOST:PORT     send UDP to HOST:PORT (the autopilot answers to our source address)
    udp:HOST:PORT        pymavlink's older spelling of udpin: (it listens)
    HOST:PORT            pymavlink takes a bare address as udp: (it listens)
    udpbcast:HOST:PORT   UDP broadcast
    tcp:HOST:PORT        TCP client; ArduPilot SITL serves SERIAL1 on tcp:127.0.0.1:5762
    tcpin:HOST:PORT      TCP server for one connection
    mcast:[ADDR:]PORT    UDP multicast (pymavlink's default group 239.255.145.50:14550 for mcast:)
    uds:PATH, unix:PATH  Unix domain socket
    /dev/ttyACM0         serial device at pymavlink's default 115200 baud
    /dev/ttyACM0,57600   serial device and baud (COM3,57600 on Windows)

Translated (MAVSDK's ``add_any_connection`` forms, src/mavsdk/core/cli_arg.cpp):

    udpin://HOST:PORT            -> udpin:HOST:PORT
    udpout://HOST:PORT           -> udpout:HOST:PORT
    udp://:PORT, udp://0.0.0.0:PORT -> udpin:0.0.0.0:PORT (listen; PX4's docs use udp://:14540)
    tcp://HOST:PORT, tcpout://HOST:PORT -> tcp:HOST:PORT
    tcp://:PORT, tcpin://HOST:PORT -> tcpin:...
    serial:///dev/ttyACM0:57600  -> /dev/ttyACM0,57600
    serial:/dev/ttyACM0[:BAUD]   -> /dev/ttyACM0,BAUD (tland's own earlier form, 921600 baud by default)

Refused with the list above: anything else, and ``udp://HOST:PORT`` with a specific HOST, which
MAVSDK 1 took as "listen on HOST" and MAVSDK 2 takes as "send to HOST" (write udpin:// or
udpout:// instead); ``serial_flowcontrol://`` (pymavlink's URL cannot ask for RTS/CTS); log files
and websockets (not a flight controller link here).

:func:`probe_url` checks what is local before anything is sent: a serial device exists, and a
port tland is to listen on is free. pymavlink binds its UDP listener with SO_REUSEADDR, so on
Linux a second process binds the same port without an error and the two split the autopilot's
packets between them; the probe binds first without SO_REUSEADDR, which fails while any other
socket holds the port.
"""

from __future__ import annotations

import enum
import errno
import os
import re
import socket
from dataclasses import dataclass

from onboard.link.errors import LinkConnectError

PX4_EXAMPLE = "udpin:0.0.0.0:14540"
"""PX4's offboard (companion) link: the autopilot sends to UDP 14540 on the companion computer."""
ARDUPILOT_SITL_EXAMPLE = "tcp:127.0.0.1:5762"
"""ArduCopter SITL's SERIAL1 (SERIAL0 = 5760 is the ground station's, and SITL waits for it)."""
LEGACY_SERIAL_BAUD = 921600
"""Baud of tland's earlier ``serial:DEVICE`` form without one (what it used before)."""

ACCEPTED_FORMS = f"""\
  udpin:HOST:PORT        listen for UDP (PX4's companion link: {PX4_EXAMPLE})
  udpout:HOST:PORT       send UDP to the autopilot
  tcp:HOST:PORT          TCP client (ArduPilot SITL: {ARDUPILOT_SITL_EXAMPLE})
  tcpin:HOST:PORT        TCP server for one connection
  udp:HOST:PORT, HOST:PORT, udpbcast:HOST:PORT, mcast:ADDR:PORT, uds:PATH   (pymavlink's other forms)
  /dev/ttyACM0,57600     serial device and baud (/dev/ttyACM0 alone: 115200; COM3,57600 on Windows)
  MAVSDK forms, translated: udpin://HOST:PORT, udpout://HOST:PORT, udp://:PORT, tcp://HOST:PORT,
                         tcpin://HOST:PORT, tcpout://HOST:PORT, serial:///dev/ttyACM0:57600"""


class Transport(enum.Enum):
    UDP = "udp"
    TCP = "tcp"
    SERIAL = "serial"
    UNIX = "unix"


@dataclass(frozen=True)
class MavlinkUrl:
    """One parsed URL: what was given, what pymavlink is given, and what it means."""

    given: str
    pymavlink: str
    transport: Transport
    listens: bool
    """True when tland binds a port and waits for the autopilot (udpin, udp, tcpin)."""
    host: str | None = None
    port: int | None = None
    device: str | None = None
    baud: int | None = None

    def describe(self) -> str:
        if self.transport is Transport.SERIAL:
            return f"serial {self.device} at {self.baud or 115200} baud"
        if self.transport is Transport.UNIX:
            return f"unix socket {self.device}"
        if self.host is None:
            return f"{self.transport.value.upper()} {self.pymavlink}"
        verb = "listening on" if self.listens else "to"
        return f"{self.transport.value.upper()} {verb} {self.host}:{self.port}"


def _refuse(url: str, why: str) -> LinkConnectError:
    return LinkConnectError(f"MAVLink URL {url!r}: {why}; expected one of\n{ACCEPTED_FORMS}")


def _host_port(url: str, scheme: str, rest: str) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep or not host or ":" in host or not port.isdigit() or not 0 < int(port) < 65536:
        raise _refuse(url, f"expected {scheme}HOST:PORT with a port 1-65535")
    return host, int(port)


_DEVICE = re.compile(r"^(/.+|COM[0-9]+)$")
_MAVSDK = re.compile(r"^(udpin|udpout|udp|tcpin|tcpout|tcp|serial|serial_flowcontrol)://(.*)$")
_PYMAVLINK_HOSTPORT = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
_LOG_SUFFIXES = (".tlog", ".bin", ".log", ".px4log", ".mavlink", ".raw")


def _serial(url: str, device: str, baud: str | int | None) -> MavlinkUrl:
    if not _DEVICE.match(device):
        raise _refuse(url, f"serial device {device!r} must be a path (/dev/ttyACM0) or COMn")
    if baud is None:
        return MavlinkUrl(url, device, Transport.SERIAL, False, device=device)
    if not str(baud).isdigit() or int(baud) <= 0:
        raise _refuse(url, f"baud {baud!r} must be a positive whole number")
    return MavlinkUrl(url, f"{device},{int(baud)}", Transport.SERIAL, False, device=device, baud=int(baud))


def _mavsdk(url: str, scheme: str, rest: str) -> MavlinkUrl:
    if scheme in ("serial", "serial_flowcontrol"):
        if scheme == "serial_flowcontrol":
            raise _refuse(url, "hardware flow control cannot be asked for in a pymavlink URL; use serial://")
        device, sep, baud = rest.rpartition(":")
        if not sep:
            raise _refuse(url, "MAVSDK's serial:// needs a baud: serial:///dev/ttyACM0:57600")
        return _serial(url, device, baud)
    host, sep, port = rest.rpartition(":")
    wildcard = host in ("", "0.0.0.0")
    if scheme == "udp":
        if not wildcard:
            raise _refuse(url, f"udp://{host}:... means 'listen on {host}' in MAVSDK 1 and 'send to {host}' in "
                               f"MAVSDK 2; say which: udpin://{host}:{port} or udpout://{host}:{port}")
        scheme = "udpin"
    elif scheme == "tcp":
        scheme = "tcpin" if wildcard else "tcp"
    elif scheme == "tcpout":
        scheme = "tcp"
    if scheme in ("udpin", "tcpin") and host == "":
        host = "0.0.0.0"
    h, p = _host_port(url, f"{scheme}://", f"{host}{sep}{port}")
    return _pymavlink_hostport(url, scheme, h, p)


def _pymavlink_hostport(url: str, scheme: str, host: str, port: int) -> MavlinkUrl:
    if scheme in ("udpout", "tcp") and host == "0.0.0.0":
        raise _refuse(url, f"cannot send to 0.0.0.0; to listen for the autopilot write "
                           f"{'udpin' if scheme == 'udpout' else 'tcpin'}:0.0.0.0:{port}")
    transport = Transport.TCP if scheme.startswith("tcp") else Transport.UDP
    listens = scheme in ("udpin", "udp", "tcpin")
    return MavlinkUrl(url, f"{scheme}:{host}:{port}", transport, listens, host=host, port=port)


def parse_url(url: str) -> MavlinkUrl:
    """What ``url`` means, or :class:`LinkConnectError` listing the accepted forms (no I/O)."""
    if not isinstance(url, str) or not url.strip():
        raise _refuse(str(url), "empty")
    url = url.strip()
    m = _MAVSDK.match(url)
    if m:
        return _mavsdk(url, m.group(1), m.group(2))
    scheme, sep, rest = url.partition(":")
    if sep and scheme in _PYMAVLINK_HOSTPORT:
        host, port = _host_port(url, f"{scheme}:", rest)
        return _pymavlink_hostport(url, scheme, host, port)
    if sep and scheme == "mcast":  # mcast:, mcast:PORT, mcast:ADDR:PORT; multicast ports are shared by design
        if rest and not re.match(r"^([0-9.]+:)?[0-9]+$", rest):
            raise _refuse(url, "expected mcast:, mcast:PORT or mcast:ADDR:PORT")
        return MavlinkUrl(url, url, Transport.UDP, False)
    if sep and scheme in ("uds", "unix"):
        if not rest:
            raise _refuse(url, f"expected {scheme}:PATH")
        return MavlinkUrl(url, url, Transport.UNIX, False, device=rest)
    if scheme == "serial" and sep:  # tland's earlier serial:DEVICE[:BAUD]
        device, sep2, baud = rest.rpartition(":")
        if not sep2 or not baud.isdigit():
            device, baud = rest, str(LEGACY_SERIAL_BAUD)
        return _serial(url, device, baud)
    if url.lower().endswith(_LOG_SUFFIXES):
        raise _refuse(url, "a log file is not a flight controller link")
    if url.startswith("/") or re.match(r"^COM[0-9]+(,|$)", url):
        device, _, baud = url.partition(",")
        return _serial(url, device, baud or None)
    if re.match(r"^[A-Za-z0-9.\-]+:[0-9]+$", url):  # bare HOST:PORT, pymavlink's udp listener
        host, port = _host_port(url, "", url)
        return MavlinkUrl(url, url, Transport.UDP, True, host=host, port=port)
    raise _refuse(url, "unknown form")


def check_url(url: str) -> str:
    """The pymavlink form of ``url`` (syntax only, nothing is opened)."""
    return parse_url(url).pymavlink


def probe_url(u: MavlinkUrl) -> None:
    """Raise :class:`LinkConnectError` if what the URL needs on this computer is missing or taken."""
    if u.transport is Transport.SERIAL:
        if u.device and u.device.startswith("/") and not os.path.exists(u.device):
            raise LinkConnectError(f"serial device {u.device} does not exist (is the flight controller connected? "
                                   f"see ls /dev/serial/by-id/)")
        return
    if not u.listens or u.host is None or u.port is None:
        return
    kind = socket.SOCK_DGRAM if u.transport is Transport.UDP else socket.SOCK_STREAM
    name = "UDP" if u.transport is Transport.UDP else "TCP"
    try:
        s = socket.socket(socket.AF_INET, kind)
    except OSError as exc:
        raise LinkConnectError(f"cannot open a {name} socket: {exc}") from exc
    try:
        if kind == socket.SOCK_STREAM:
            # a TCP listener's old connections in TIME_WAIT must not count; a live listener still does
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((u.host, u.port))
    except socket.gaierror as exc:
        raise LinkConnectError(f"MAVLink URL {u.given!r}: unknown host {u.host!r} ({exc})") from exc
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise LinkConnectError(f"{name} port {u.port} is already in use by another process: another tland "
                                   f"onboard or a ground station? (MAVLink URL {u.given!r})") from exc
        if exc.errno == errno.EADDRNOTAVAIL:
            raise LinkConnectError(f"MAVLink URL {u.given!r}: {u.host} is not an address of this computer "
                                   f"(listen on 0.0.0.0 or one of its own addresses)") from exc
        if exc.errno == errno.EACCES:
            raise LinkConnectError(f"MAVLink URL {u.given!r}: no permission to listen on port {u.port}") from exc
        raise LinkConnectError(f"MAVLink URL {u.given!r}: cannot listen on {u.host}:{u.port}: {exc}") from exc
    finally:
        s.close()


def prepare_url(url: str) -> str:
    """:func:`check_url` and :func:`probe_url`: the pymavlink URL, ready to be opened."""
    u = parse_url(url)
    probe_url(u)
    return u.pymavlink
