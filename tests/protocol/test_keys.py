"""Key expressions: the DESIGN.md table, and ids that would break or widen a key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from protocol import keys
from protocol.errors import InvalidIdError

DESIGN = Path(__file__).resolve().parents[3] / "shared" / "DESIGN.md"


@pytest.mark.parametrize(
    "bad",
    ["", "a/b", "pad*", "pad$x", "pad#1", "what?", "pad@site", "pad 1", "pad\t1", "pad\n", "x" * 65, "nul\x00"],
)
@pytest.mark.parametrize("builder", [keys.pad_info, keys.pad_status, keys.pad_session, keys.pad_alive, keys.vehicle_state])
def test_builders_reject_forbidden_ids(builder, bad):
    with pytest.raises(InvalidIdError):
        builder(bad)


def test_id_error_names_the_problem():
    with pytest.raises(InvalidIdError, match=r"forbidden character\(s\) \*"):
        keys.pad_info("pad*")
    with pytest.raises(InvalidIdError, match="at most 64"):
        keys.vehicle_state("v" * 65)
    with pytest.raises(InvalidIdError, match="empty"):
        keys.pad_status("")


def test_longest_allowed_id_is_accepted():
    assert keys.pad_info("p" * 64) == f"tland/pad/{'p' * 64}/info"


def test_keys_match_the_design_table():
    expected = {
        keys.pad_info("P1"): "tland/pad/P1/info",
        keys.pad_status("P1"): "tland/pad/P1/status",
        keys.pad_session("P1"): "tland/pad/P1/session",
        keys.pad_session_phase("P1", "S1"): "tland/pad/P1/session/S1/phase",
        keys.pad_session_all("P1", "S1"): "tland/pad/P1/session/S1/**",
        keys.pad_alive("P1"): "tland/pad/P1/alive",
        keys.vehicle_state("V1"): "tland/vehicle/V1/state",
        keys.REGISTRY_PADS: "tland/registry/pads",
    }
    for built, want in expected.items():
        assert built == want


def test_every_key_in_design_md_has_a_builder():
    if not DESIGN.exists():
        pytest.skip(f"{DESIGN} not present beside this checkout")
    table = re.findall(r"^\| `(tland/[^`]+)` \|", DESIGN.read_text(), flags=re.M)
    assert table, "DESIGN.md key table not found"
    subst = {"{pad_id}": "PAD", "{session_id}": "SES", "{vehicle_id}": "VEH"}
    ours = {
        keys.pad_info("PAD"), keys.pad_status("PAD"), keys.pad_session("PAD"), keys.pad_session_all("PAD", "SES"),
        keys.pad_alive("PAD"), keys.vehicle_state("VEH"), keys.REGISTRY_ALL,
    }
    for row in table:
        concrete = row
        for k, v in subst.items():
            concrete = concrete.replace(k, v)
        assert concrete in ours, f"DESIGN.md key {row} has no builder in protocol/keys.py"


def test_pad_id_from_key_round_trips():
    assert keys.pad_id_from_key(keys.pad_alive("north-7")) == "north-7"
    with pytest.raises(InvalidIdError):
        keys.pad_id_from_key("tland/vehicle/v/state")
