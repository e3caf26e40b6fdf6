"""Flights against real autopilots (``../shared/sitl``) and, with the same tests, against their
stand-in ``tland sim-fc``, so the two cannot drift apart.

Each flight is one :func:`sim.sitl.flight.fly_isolated` run: a fresh pad, a fresh autopilot, a
fresh ``tland onboard``, in a private network namespace; its report (JSON, with the autopilot's
STATUSTEXT and mode sequence) is printed when a test fails and kept in the test's tmp folder.
Without the SITL builds the real-autopilot tests skip with the reason; under CI=true they fail.
"""

from __future__ import annotations

import json

import pytest

from sim.sitl.flight import FlightSpec, fly_isolated, summary_line
from sim.sitl.paths import SitlMissing, arducopter_binary, in_ci


def require_arducopter() -> None:
    try:
        arducopter_binary()
    except SitlMissing as exc:
        if in_ci():
            pytest.fail(f"CI=true and {exc}")
        pytest.skip(str(exc))


@pytest.fixture
def arducopter_sitl() -> None:
    """Skips (fails under CI=true) without the ArduCopter SITL build."""
    require_arducopter()


@pytest.fixture
def flight(tmp_path, request):
    """``flight(**spec_fields) -> report``; the report is attached to a failing test's output."""
    reports = []

    def run(**kw) -> dict:
        spec = FlightSpec(**kw)
        if spec.autopilot == "arducopter-sitl":
            require_arducopter()
        report = fly_isolated(spec, tmp_path / f"flight{len(reports)}")
        reports.append(report)
        print(summary_line(report))
        return report

    yield run
    for i, r in enumerate(reports):
        (tmp_path / f"report{i}.json").write_text(json.dumps(r, indent=1))
