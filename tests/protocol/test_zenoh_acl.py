"""The generator of the role-scoped zenoh access control (protocol/zenoh_acl.py)."""

from __future__ import annotations

import json
import subprocess

import pytest
import zenoh

from protocol.errors import InvalidIdError
from protocol.trust import Role
from protocol.zenoh_acl import Member, access_control
from tests.conftest import TLAND


def test_two_devices_with_one_certificate_name_are_refused():
    with pytest.raises(ValueError, match="common name 'pad-01' is used by pad:pad-01 and vehicle:uav-01"):
        access_control([Member(role=Role.PAD, device_id="pad-01"),
                        Member(role=Role.VEHICLE, device_id="uav-01", common_name="pad-01")])


def test_an_id_that_would_widen_a_key_is_refused():
    with pytest.raises(InvalidIdError):
        Member(role=Role.PAD, device_id="*")
    with pytest.raises(ValueError, match="role must be one of"):
        Member(role=Role.ROOT, device_id="root")


def test_a_pad_enforcing_for_its_visitors_leaves_the_pads_out():
    acl = access_control([Member(role=Role.PAD, device_id="pad-01"), Member(role=Role.VEHICLE, device_id="v1")],
                         include_pads=False)
    assert [s["id"] for s in acl["subjects"]] == ["vehicle:v1"]
    assert all(r["id"].startswith("vehicle:v1/") for r in acl["rules"])


def test_tland_keys_zenoh_acl_prints_a_section_zenoh_loads():
    out = subprocess.run([TLAND, "keys", "zenoh-acl", "--pad", "pad-01", "--vehicle", "uav-01=uav-01.fleet",
                          "--registry", "registry"], capture_output=True, text=True, check=True).stdout
    cfg = zenoh.Config.from_json5("{" + out + "}")
    acl = json.loads(cfg.get_json("access_control"))
    assert acl["default_permission"] == "deny"
    assert {"id": "vehicle:uav-01", "cert_common_names": ["uav-01.fleet"]}.items() <= {
        k: v for s in acl["subjects"] if s["id"] == "vehicle:uav-01" for k, v in s.items()}.items()
