"""The autopilot's land detector ends a landing only near the ground by tland's own radar; a radar
that fell silent on the way down (below its minimum range) counts as near the ground, one that fell
silent high up does not.

Seen in a fresh-clone run (ArduCopter 4.5.7 SITL, GNSS off at 13 m, ``--mode own``): the vehicle
touched down 2.2 cm off the pad centre, ArduCopter said ON_GROUND 1.9 s later, but its rangefinder
(RNGFND1_MIN_CM 10) had no return on the ground, so tland took no ground contact. Blind and with
its vertical velocity dead-reckoned at 0.67 m/s it left the touchdown for a hold after 3 s and
asked for a re-acquire climb (refused: no fresh radar height) until ArduCopter's EKF failsafe
disarmed it; the flight ended "handover" instead of landed."""

from __future__ import annotations

from types import SimpleNamespace

from onboard.guidance import GuidanceConfig, GuidancePhase
from onboard.link.mavlink import LandedState
from onboard.mission.loops import RADAR_MAX_AGE_S
from tests.onboard.mission.test_height_pairing import _Host as HeightHost


class _Host(HeightHost):
    """The height-pairing host plus the state the ground-contact check reads."""

    def __init__(self) -> None:
        super().__init__()
        self._landing = True
        self._ground_contact_t: float | None = None
        self.guidance = SimpleNamespace(config=GuidanceConfig())
        self.events: list[dict] = []

    def emit(self, event: str, **fields) -> None:
        self.events.append({"event": event, **fields})

    def step(self, t: float, landed: LandedState, phase: GuidancePhase = GuidancePhase.TOUCHDOWN) -> bool:
        self.now = t
        self._check_ground_contact(SimpleNamespace(landed=landed), SimpleNamespace(phase=phase))
        return self._ground_contact_t is not None


def descend_to(host: _Host, last_return_m: float, t_end: float) -> None:
    """A descent at 0.4 m/s whose radar returns stop at ``last_return_m`` at ``t_end``."""
    for k in range(20):
        host.sample(t_end - 0.05 * (19 - k), last_return_m + 0.02 * (19 - k))


def test_on_ground_with_a_fresh_low_radar_height_is_ground_contact():
    host = _Host()
    descend_to(host, 0.12, 10.0)
    assert not host.step(10.1, LandedState.LANDING)
    assert host.step(10.2, LandedState.ON_GROUND)
    assert host.events[-1]["event"] == "ground_contact"


def test_on_ground_after_the_radar_fell_silent_below_its_minimum_range_is_ground_contact():
    host = _Host()
    descend_to(host, 0.20, 10.0)
    t = host.now = 10.0 + RADAR_MAX_AGE_S + 0.5  # no return since: the radar is under its minimum range
    assert host._height() is None
    assert not host.step(t, LandedState.LANDING)
    assert not host.step(t + 0.5, LandedState.IN_AIR)
    assert host.step(t + 2.0, LandedState.ON_GROUND)
    ev = host.events[-1]
    assert ev["event"] == "ground_contact" and ev["height_m"] is None and ev["last_radar_height_m"] == 0.2


def test_on_ground_after_the_radar_fell_silent_high_up_is_not_ground_contact():
    host = _Host()
    descend_to(host, 1.5, 10.0)  # a dropout at 1.5 m: a land detector's ON_GROUND there is not believed
    assert not host.step(12.0, LandedState.ON_GROUND)
    assert host.events == []


def test_on_ground_with_a_fresh_radar_height_well_above_the_ground_is_not_ground_contact():
    host = _Host()
    descend_to(host, 1.0, 10.0)
    assert not host.step(10.1, LandedState.ON_GROUND)


def test_no_radar_return_ever_is_not_ground_contact():
    host = _Host()
    assert not host.step(5.0, LandedState.ON_GROUND)


def test_outside_a_landing_nothing_is_ground_contact():
    host = _Host()
    host._landing = False
    descend_to(host, 0.12, 10.0)
    assert not host.step(10.1, LandedState.ON_GROUND)
