"""Reading an autopilot's parameters by name (PARAM_REQUEST_READ -> PARAM_VALUE), with timeouts.

    values = read_params(conn, ["PLND_ENABLED", "GUID_TIMEOUT"], target=(1, 1), bytewise=False)
    values["PLND_ENABLED"]        # 1.0, or None if the autopilot has no such parameter

PARAM_VALUE carries every value in a float field. ArduPilot converts integers to that float
(MAVLink's "C cast" encoding); PX4 copies an INT32's bytes into it ("bytewise", its
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): PX4's ``COM_RC_IN_MODE = 1`` arrives as the float
1.4e-45. :func:`decode_value` undoes that.

An autopilot that has no parameter of that name does not answer at all (ArduCopter 4.5, PX4
1.15), so a name counts as missing once every retry has timed out. Requests go out together and
are retried for the names still unanswered, so the missing ones cost ``retries * timeout_s`` once,
not each.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterable

MAV_PARAM_TYPE_REAL32 = 9
_BYTEWISE_INT = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}  # MAV_PARAM_TYPE_UINT8 .. INT32
DEFAULT_TIMEOUT_S = 0.7
DEFAULT_RETRIES = 3


def decode_value(value: float, param_type: int, *, bytewise: bool) -> float:
    """The parameter's value from PARAM_VALUE's float field."""
    if not bytewise or param_type not in _BYTEWISE_INT:
        return float(value)
    raw = struct.pack("<f", value)
    fmt = _BYTEWISE_INT[param_type]
    return float(struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0])


def read_params(conn, names: Iterable[str], *, target: tuple[int, int], bytewise: bool,
                timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = DEFAULT_RETRIES,
                clock: Callable[[], float] = time.monotonic) -> dict[str, float | None]:
    """``{name: value or None}`` for every name, read over the pymavlink connection ``conn``."""
    wanted = list(dict.fromkeys(names))
    for n in wanted:
        if not 0 < len(n) <= 16:
            raise ValueError(f"parameter name {n!r} must be 1-16 characters")
    values: dict[str, float | None] = {n: None for n in wanted}
    pending = set(wanted)
    for _ in range(max(1, retries)):
        if not pending:
            break
        for n in sorted(pending, key=wanted.index):
            conn.mav.param_request_read_send(target[0], target[1], n.encode("ascii"), -1)
        t_end = clock() + timeout_s
        while pending and clock() < t_end:
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=min(0.1, max(t_end - clock(), 0.01)))
            if msg is None:
                continue
            name = msg.param_id if isinstance(msg.param_id, str) else bytes(msg.param_id).decode("ascii", "replace")
            name = name.rstrip("\x00")
            if name in pending:
                values[name] = decode_value(msg.param_value, msg.param_type, bytewise=bytewise)
                pending.discard(name)
                t_end = clock() + timeout_s  # a slow link still answering: the timeout counts from the last answer
    return values
