"""onboard/README.md, the integrator's page, says what the code does: the parameter tables are the
check's own table, the timeouts are the config's defaults, the exit codes are the app's."""

from __future__ import annotations

import re
from pathlib import Path

from onboard.autopilot_setup import RULES, update_readme
from onboard.mission.app import EXIT_CODES, SIGNAL_EXIT_CODES
from onboard.mission.config import OnboardConfig, Outcome

README = Path(__file__).resolve().parents[2] / "onboard" / "README.md"


def test_parameter_tables_are_generated_from_the_check_table():
    text = README.read_text()
    assert update_readme(text) == text, "run: python -m onboard.autopilot_setup onboard/README.md"


def test_every_parameter_of_the_table_is_in_the_readme():
    text = README.read_text()
    missing = [r.name for r in RULES if f"`{r.name}`" not in text]
    assert missing == []


def test_every_autopilot_and_mode_has_its_section():
    text = README.read_text()
    for ap in ("px4", "ardupilot"):
        for profile in ("own", "autopilot", "gnss-denied"):
            assert f"<!-- tland:params {ap} {profile} -->" in text


def test_timeouts_are_the_config_defaults():
    text = README.read_text()
    rows = re.findall(r"^\| [^|]+ \| `(\w+)` \| ([0-9.]+) s \|$", text, re.MULTILINE)
    assert len(rows) >= 8
    defaults = OnboardConfig()
    for field, value in rows:
        assert getattr(defaults, field) == float(value), field


def test_exit_codes_are_the_apps():
    text = README.read_text()
    codes = {int(c): m for c, m in re.findall(r"^\| (\d+) \| (.+) \|$", text, re.MULTILINE)}
    assert EXIT_CODES == {Outcome.LANDED: 0, Outcome.DIVERT: 3}
    assert SIGNAL_EXIT_CODES == {"SIGINT": 130, "SIGTERM": 143}
    assert set(codes) == {0, 1, 2, 3, 130, 143}
    assert "landed" in codes[0] and "diverted" in codes[3] and "bad input" in codes[2]
