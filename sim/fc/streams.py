"""Which telemetry the simulated flight controller sends, and how often: what was asked for.

``StreamTable(flavour)`` answers MAV_CMD_SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM and tells the
server, per message, when the next one is due. HEARTBEAT (1 Hz), STATUSTEXT and TIMESYNC answers
are not streams: they always go out.

ArduPilot-like: nothing is streamed until asked (the SRn_* rates of ArduCopter's TCP/serial links
default to 0; measured with ArduCopter 4.5.7 SITL: in 3 s only HEARTBEAT).
    * SET_MESSAGE_INTERVAL (GCS_MAVLINK::set_message_interval): param2 interval in us; -1 stops,
      0 restores the default (the stream group's SRn rate: 0, so it stops), < 1000 us is 1 ms.
      A message this stand-in cannot send is MAV_RESULT_DENIED (measured for HIGHRES_IMU, which
      ArduCopter never sends, and TIMESYNC). EXTENDED_SYS_STATE and HOME_POSITION only this way.
    * REQUEST_DATA_STREAM (no acknowledgement): sets every message of the group to the rate;
      start_stop 0 stops the group; MAV_DATA_STREAM_ALL is every group. The groups are
      ArduCopter's (GCS_Mavlink.cpp STREAM_*_msgs, as far as this stand-in sends them):
      RAW_SENSORS RAW_IMU, SCALED_IMU2, SCALED_IMU3; EXTENDED_STATUS SYS_STATUS; POSITION
      GLOBAL_POSITION_INT, LOCAL_POSITION_NED; EXTRA1 ATTITUDE; EXTRA3 SYSTEM_TIME, DISTANCE_SENSOR.
      The last of the two requests for a message wins.
    LOCAL_POSITION_NED and HOME_POSITION start only once the estimator has its origin
      (``AutopilotLogic.estimator_ready``; ArduCopter SITL: at "EKF3 IMU0 origin set", 19 s).
PX4-like: the offboard link's default set streams unasked (measured in PX4 v1.15 SIH on the
    offboard link: HIGHRES_IMU ~60 Hz, LOCAL_POSITION_NED ~36 Hz, TIMESYNC and DISTANCE_SENSOR
    ~12 Hz, EXTENDED_SYS_STATE and SYS_STATUS 6 Hz, HOME_POSITION 0.8 Hz; ATTITUDE and
    GLOBAL_POSITION_INT not at first): :data:`PX4_DEFAULT_HZ`. SET_MESSAGE_INTERVAL changes a
    rate (0: back to the default, -1 stops). REQUEST_DATA_STREAM is ignored. ATTITUDE and
    GLOBAL_POSITION_INT, accepted at once, start only when the estimator is up (measured: asked
    for at 2 s, both came from 31 s, 1 s before the pre-arm bit).
"""

from __future__ import annotations

from onboard.link._mav import mavlink
from onboard.link.messages import message_name
from onboard.link.modes import Autopilot

NEEDS_ESTIMATOR = {Autopilot.ARDUPILOT: ("LOCAL_POSITION_NED", "HOME_POSITION"),
                   Autopilot.PX4: ("ATTITUDE", "GLOBAL_POSITION_INT")}
"""Sent only once the estimator is up (``AutopilotLogic.estimator_ready``)."""
ARDUPILOT_MESSAGES = ("ATTITUDE", "RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "LOCAL_POSITION_NED",
                      "GLOBAL_POSITION_INT", "DISTANCE_SENSOR", "EXTENDED_SYS_STATE", "SYS_STATUS", "HOME_POSITION",
                      "SYSTEM_TIME")
PX4_MESSAGES = ("ATTITUDE", "HIGHRES_IMU", "SCALED_IMU", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "DISTANCE_SENSOR",
                "EXTENDED_SYS_STATE", "SYS_STATUS", "HOME_POSITION", "SYSTEM_TIME", "TIMESYNC")
PX4_DEFAULT_HZ = {"HIGHRES_IMU": 50.0, "LOCAL_POSITION_NED": 30.0, "DISTANCE_SENSOR": 10.0, "EXTENDED_SYS_STATE": 5.0,
                  "SYS_STATUS": 5.0, "HOME_POSITION": 0.5, "TIMESYNC": 10.0}
ARDUPILOT_GROUPS: dict[int, tuple[str, ...]] = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_IMU", "SCALED_IMU2", "SCALED_IMU3"),
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS",),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "DISTANCE_SENSOR"),
}


class StreamTable:
    def __init__(self, flavour: Autopilot) -> None:
        self.flavour = flavour
        self.supported = ARDUPILOT_MESSAGES if flavour is Autopilot.ARDUPILOT else PX4_MESSAGES
        self._default = {} if flavour is Autopilot.ARDUPILOT else dict(PX4_DEFAULT_HZ)
        self._hz: dict[str, float] = dict(self._default)
        self._next: dict[str, float] = {}

    def rate_hz(self, name: str) -> float:
        """The rate ``name`` is sent at now (0: not sent)."""
        return self._hz.get(name, 0.0)

    def rates(self) -> dict[str, float]:
        return {k: v for k, v in self._hz.items() if v > 0}

    def set_message_interval(self, message_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL; returns the MAV_RESULT."""
        name = message_name(message_id)
        if name not in self.supported:
            return mavlink.MAV_RESULT_DENIED
        if interval_us == 0:
            hz = self._default.get(name, 0.0)
        elif interval_us < 0:
            hz = 0.0
        else:
            hz = 1e6 / max(interval_us, 1000.0)
        self._set(name, hz)
        return mavlink.MAV_RESULT_ACCEPTED

    def request_data_stream(self, stream_id: int, rate_hz: float, start: bool) -> list[str]:
        """REQUEST_DATA_STREAM (ArduPilot only); returns the messages it set."""
        if self.flavour is not Autopilot.ARDUPILOT:
            return []
        if stream_id == mavlink.MAV_DATA_STREAM_ALL:
            names = [n for group in ARDUPILOT_GROUPS.values() for n in group]
        else:
            names = list(ARDUPILOT_GROUPS.get(stream_id, ()))
        for n in names:
            self._set(n, float(rate_hz) if start and rate_hz > 0 else 0.0)
        return names

    def _set(self, name: str, hz: float) -> None:
        self._hz[name] = hz
        self._next.pop(name, None)  # the new rate starts now

    def due(self, name: str, t_s: float) -> bool:
        hz = self._hz.get(name, 0.0)
        if hz <= 0:
            return False
        nxt = self._next.get(name)
        if nxt is None or t_s + 1e-9 >= nxt:
            period = 1.0 / hz
            self._next[name] = t_s + period if nxt is None else max(nxt + period, t_s - period)
            return True
        return False
