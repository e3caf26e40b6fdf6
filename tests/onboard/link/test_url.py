"""MAVLink URLs: pymavlink's forms kept, MAVSDK's translated, the rest refused; local resources probed."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from onboard.link import LinkConnectError, MavLink, ScaledClock
from onboard.link._mav import mavutil
from onboard.link.url import Transport, check_url, parse_url, prepare_url, probe_url
from onboard.mission import DEFAULT_MAVLINK_URL


@pytest.mark.parametrize("url", [
    "udpin:0.0.0.0:14540", "udpout:127.0.0.1:14580", "udp:0.0.0.0:14550", "udpbcast:192.168.1.255:14550",
    "tcp:127.0.0.1:5762", "tcpin:0.0.0.0:5760", "localhost:14550", "/dev/ttyACM0", "/dev/ttyACM0,57600",
    "COM3,57600", "mcast:", "mcast:14550", "uds:/run/mavlink.sock",
])
def test_pymavlink_forms_pass_unchanged(url):
    assert check_url(url) == url


@pytest.mark.parametrize("url, expected", [
    ("udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
    ("udpin://:14540", "udpin:0.0.0.0:14540"),
    ("udpout://192.168.1.5:14580", "udpout:192.168.1.5:14580"),
    ("udp://:14540", "udpin:0.0.0.0:14540"),
    ("udp://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
    ("tcp://127.0.0.1:5762", "tcp:127.0.0.1:5762"),
    ("tcpout://127.0.0.1:5762", "tcp:127.0.0.1:5762"),
    ("tcp://:5760", "tcpin:0.0.0.0:5760"),
    ("tcpin://0.0.0.0:5760", "tcpin:0.0.0.0:5760"),
    ("serial:///dev/ttyACM0:57600", "/dev/ttyACM0,57600"),
    ("serial:/dev/ttyACM0:921600", "/dev/ttyACM0,921600"),
    ("serial:/dev/ttyACM0", "/dev/ttyACM0,921600"),
])
def test_mavsdk_forms_are_translated(url, expected):
    assert check_url(url) == expected


def test_translations_mean_what_pymavlink_makes_of_them():
    u = parse_url("udp://:14540")
    assert u.transport is Transport.UDP and u.listens and (u.host, u.port) == ("0.0.0.0", 14540)
    assert not parse_url("udpout://10.0.0.2:14580").listens
    s = parse_url("serial:///dev/ttyUSB0:57600")
    assert (s.transport, s.device, s.baud) == (Transport.SERIAL, "/dev/ttyUSB0", 57600)


@pytest.mark.parametrize("url, why", [
    ("http://example", "unknown form"),
    ("udp:127.0.0.1", "HOST:PORT"),
    ("udpin:0.0.0.0:99999", "HOST:PORT"),
    ("udpout:0.0.0.0:14540", "cannot send to 0.0.0.0"),
    ("udp://192.168.1.5:14540", "udpin://192.168.1.5:14540 or udpout://192.168.1.5:14540"),
    ("serial:///dev/ttyACM0", "needs a baud"),
    ("serial_flowcontrol:///dev/ttyACM0:57600", "flow control"),
    ("flight.tlog", "log file"),
    ("ttyACM0", "unknown form"),
    ("", "empty"),
])
def test_other_forms_are_refused_with_the_accepted_list_and_both_examples(url, why):
    with pytest.raises(LinkConnectError) as err:
        check_url(url)
    msg = str(err.value)
    assert why in msg
    assert "udpin:0.0.0.0:14540" in msg and "tcp:127.0.0.1:5762" in msg and "serial:///dev/ttyACM0:57600" in msg


def test_default_is_px4_offboard_convention():
    assert DEFAULT_MAVLINK_URL == "udpin:0.0.0.0:14540"
    u = parse_url(DEFAULT_MAVLINK_URL)
    assert u.listens and u.port == 14540


def test_missing_serial_device_is_named(tmp_path):
    dev = tmp_path / "ttyACM7"
    with pytest.raises(LinkConnectError, match=f"serial device {dev} does not exist"):
        prepare_url(f"serial://{dev}:57600")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_udp_port_held_by_another_process_is_an_error_although_pymavlink_would_bind_it():
    port = _free_udp_port()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys; from pymavlink import mavutil\n"
        f"c = mavutil.mavlink_connection('udpin:0.0.0.0:{port}')\n"
        "print('bound', flush=True); sys.stdin.read()")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "bound"
        # what goes wrong without the probe: pymavlink binds the same port a second time
        second = mavutil.mavlink_connection(f"udpin:0.0.0.0:{port}")
        second.close()
        with pytest.raises(LinkConnectError, match=f"UDP port {port} is already in use by another process: "
                                                   "another tland onboard or a ground station"):
            prepare_url(f"udpin://0.0.0.0:{port}")
        with pytest.raises(LinkConnectError, match="already in use"):
            MavLink(f"udpin:127.0.0.1:{port}", clock=ScaledClock(1.0))
    finally:
        holder.stdin.close()
        holder.wait(5)
    assert prepare_url(f"udpin:0.0.0.0:{port}") == f"udpin:0.0.0.0:{port}"


def test_tcp_listener_in_use_is_an_error():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(LinkConnectError, match=f"TCP port {port} is already in use"):
            probe_url(parse_url(f"tcpin:127.0.0.1:{port}"))


def test_listening_on_a_foreign_address_is_explained():
    with pytest.raises(LinkConnectError, match="not an address of this computer"):
        prepare_url("udpin:192.0.2.1:14540")
