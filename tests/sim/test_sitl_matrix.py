"""``tland experiment sitl-flights``'s flights: the issue's table needs every real-autopilot case."""

from __future__ import annotations

from sim.sitl.flight import matrix_specs


def test_each_real_autopilot_flies_gnss_denied_and_wrong_in_both_modes_set_up_for_external_navigation():
    from sim.sitl import arducopter, px4

    specs = matrix_specs(["arducopter-sitl", "px4-sitl", "sim-fc-ardupilot"])
    for ap, setup in (("arducopter-sitl", arducopter.gnss_denied_params()), ("px4-sitl", px4.gnss_denied_params())):
        mine = [s for s in specs if s.autopilot == ap]
        cases = {(s.mode, s.gnss) for s in mine}
        assert cases == {(m, g) for m in ("own", "autopilot") for g in ("on", "denied", "offset")}, ap
        for s in mine:
            if s.gnss != "on":
                assert s.params == setup and "--vision-position" in s.onboard_args, (ap, s)
                assert s.gnss_fault_at_m < s.takeoff_height_m, (ap, s)
    # the stand-in simulates no GNSS fault; PX4 1.15 SIH no wind (a row saying 3 m/s would be false)
    assert all(s.gnss == "on" for s in specs if s.autopilot.startswith("sim-fc"))
    assert all(s.wind_mps == 0.0 for s in specs if s.autopilot == "px4-sitl")
    assert any(s.wind_mps > 0 for s in specs if s.autopilot == "arducopter-sitl")
