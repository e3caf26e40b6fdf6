"""Constants and helpers of the dashboard tests (imported by conftest.py and the test modules)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from sim.testing.pad import SimPadProcess, start_sim_pad

REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "artifacts" / "screenshots"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
OPERATOR_TOKEN = "dashboard-test-operator-token"
# padfw-sim runs the plant this many times faster than real time: the markers warm in about 10 s,
# slow enough for the page to show WARMING first, fast enough for a short test run.
TIME_SCALE = 3.0
DESKTOP = {"width": 1400, "height": 1000}
PHONE = {"width": 390, "height": 844}
FIRST_SCREEN_DESKTOP = {"width": 1440, "height": 900}
"""The screens whose first view must hold the answer, the session and the newest events."""
FIRST_SCREEN_PHONE = PHONE


def wait_until(pred: Callable[[], object], timeout_s: float, what: str, period_s: float = 0.1) -> object:
    deadline = time.monotonic() + timeout_s
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(period_s)


def start_pad(tmp: Path, **kw) -> SimPadProcess:
    kw.setdefault("time_scale", TIME_SCALE)
    kw.setdefault("operator_token", OPERATOR_TOKEN)
    return start_sim_pad(tmp, **kw)


class TestVehicle:
    """A vehicle on Zenoh, as far as the dashboard's session panel needs one: reserve a session
    (signed with its own key in the pad's fleet), send phase hints, release. Scouting off, connects to the pad."""

    __test__ = False  # not a pytest class

    def __init__(self, pad: SimPadProcess, vehicle_id: str = "uav-test-7"):
        import zenoh

        from pad_service.node import zenoh_config

        self.pad = pad
        self.vehicle_id = vehicle_id
        self.session_id: str | None = None
        self._z = zenoh.open(zenoh_config(mode="client", connect=[pad.zenoh_endpoint]))

    def _ask(self, action, intent, session_id=None):
        import secrets

        from protocol import keys
        from protocol.messages import SessionReply, SessionRequest

        req = SessionRequest(pad_id=self.pad.pad_id, vehicle_id=self.vehicle_id, intent=intent, action=action,
                             session_id=session_id, nonce=secrets.token_urlsafe(12), stamp_s=time.time())
        k = keys.pad_session(self.pad.pad_id)
        for reply in self._z.get(k, payload=self.pad.vehicle(self.vehicle_id).signer.sign_message(req, k), timeout=5.0):
            if reply.ok is None:
                raise AssertionError(f"session query refused: {reply.err.payload.to_bytes()!r}")
            return self.pad.fleet.read(SessionReply, reply.ok.payload.to_bytes())
        raise AssertionError("no answer to the session query")

    def reserve(self, intent_value: str = "landing"):
        from protocol.messages import Intent, SessionAction

        rep = self._ask(SessionAction.RESERVE, Intent(intent_value))
        assert rep.granted, rep.reason
        self.session_id = rep.session_id
        self.intent = Intent(intent_value)
        return rep

    def phase(self, phase_value: str, height_m: float | None) -> None:
        from protocol import keys
        from protocol.messages import PhaseHint, VehiclePhase

        hint = PhaseHint(pad_id=self.pad.pad_id, session_id=self.session_id, vehicle_id=self.vehicle_id,
                         phase=VehiclePhase(phase_value), height_m=height_m, stamp_s=time.time())
        k = keys.pad_session_phase(self.pad.pad_id, self.session_id)
        self._z.put(k, self.pad.vehicle(self.vehicle_id).signer.sign_message(hint, k))

    def renew(self):
        from protocol.messages import SessionAction

        rep = self._ask(SessionAction.RENEW, self.intent, self.session_id)
        assert rep.granted, rep.reason
        return rep

    def state(self, phase_value: str, *, x_m: float | None, y_m: float | None, height_m: float | None,
              yaw_rad: float | None = None, signer_id: str | None = None, session_id: str | None = None) -> None:
        """Publish a VehicleState on ``tland/vehicle/{id}/state``, signed by this vehicle's key (or
        by ``signer_id``'s, to play an impostor), for the pad that holds the session."""
        from protocol import keys
        from protocol.messages import VehiclePhase, VehicleState

        msg = VehicleState(vehicle_id=self.vehicle_id, stamp_s=time.time(), phase=VehiclePhase(phase_value),
                           pad_id=self.pad.pad_id, session_id=session_id or self.session_id, x_m=x_m, y_m=y_m,
                           z_m=None if height_m is None else -height_m, yaw_rad=yaw_rad, height_m=height_m,
                           estimate_healthy=True)
        k = keys.vehicle_state(self.vehicle_id)
        self._z.put(k, self.pad.vehicle(signer_id or self.vehicle_id).signer.sign_message(msg, k))

    def release(self):
        from protocol.messages import SessionAction

        rep = self._ask(SessionAction.RELEASE, self.intent, self.session_id)
        self.session_id = None
        return rep

    def close(self) -> None:
        self._z.close()
