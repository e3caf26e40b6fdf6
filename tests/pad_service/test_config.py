"""pad.toml validation: bad values are rejected with the file, field and reason."""

from __future__ import annotations

from pathlib import Path

import pytest

from pad_service.config import load_config
from pad_service.errors import ConfigError

EXAMPLE = Path(__file__).resolve().parents[2] / "pad_service" / "examples" / "pad.toml"


def write(tmp_path, text, name="pad.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_example_config_loads(tmp_path):
    cfg = load_config(EXAMPLE)
    assert cfg.pad_id == "pad-01" and cfg.firmware.baudrate == 115200
    assert cfg.key_file.name == "pad-01.key" and cfg.trust_file.name == "trust.toml"
    assert len(cfg.pad.markers) == 4


@pytest.mark.parametrize("text,field,reason", [
    ("[firmware]\nbaudrate = 1234\n", "firmware.baudrate", "must be one of"),
    ("[firmware]\npoll_hz = 2\n", "firmware.poll_hz", ">= 5"),
    ("[firmware]\ndevice_id = 0\n", "firmware.device_id", "1..247"),
    ("[pad]\npad_id = 'a/b'\n", "pad.pad_id", "forbidden"),
    ("[pad]\n[[pad.markers]]\nmarker_id = 0\nkind = 'blob'\nx_m = 0.0\ny_m = 0.0\nsize_m = -0.04\n", "pad.markers[0].size_m", "greater than 0"),
    ("[pad.site]\nlat_deg = 123.0\nlon_deg = 0.0\n", "pad.site", "90"),
    ("[budget]\ntotal_w = 12.0\n", "budget.total_w", "<= 10"),
    ("[budget]\nidle = 'sometimes'\n", "budget.idle", "off, keep-warm, ready"),
    ("[readiness]\ncontrast_target_k = 'eight'\n", "readiness.contrast_target_k", "must be float"),
    ("[zenoh]\nmode = 'router'\n", "zenoh.mode", "peer or client"),
    ("[zenoh]\nlisten = ['127.0.0.1:7447']\n", "zenoh.listen[0]", "endpoint"),
    ("[zenoh]\nmode = 'client'\n", "zenoh.connect", "router"),
    ("[http]\nbind = 'localhost'\n", "http.bind", "HOST:PORT"),
    ("[http]\nallowed_hosts = ['a.*.example']\n", "http.allowed_hosts[0]", "host name"),
    ("[http]\nallowed_hosts = [7]\n", "http.allowed_hosts[0]", "host name"),
    ("[http]\ntls_cert_file = 'missing.pem'\n", "http.tls_cert_file", "does not exist"),
    ("[http]\ntls_key_file = 'pad.toml'\n", "http.tls_cert_file", "together"),
    ("[i2c]\nina226_address = 0x10\n", "i2c.ina226_address", "64..79"),
    ("[sessions]\nfleet_key_file = 'fleet.key'\n", "sessions.fleet_key_file", "is gone"),
    ("[firmware]\nparity = 'E'\n", "firmware.parity", "not a known setting"),
])
def test_bad_values_name_file_field_and_reason(tmp_path, text, field, reason):
    text = "[trust]\nkey_file = 'pad.key'\ntrust_file = 'trust.toml'\n" + text
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    err = info.value
    assert err.source == str(path)
    assert err.field == field, str(err)
    assert reason in err.reason, str(err)
    assert str(err).startswith(f"{path}: {field} ")


def test_hardware_mode_requires_its_own_key_and_says_how_to_make_one(tmp_path):
    path = write(tmp_path, "[pad]\nname = 'x'\n")
    with pytest.raises(ConfigError, match="trust.key_file.*tland keys"):
        load_config(path)
    assert load_config(path, sim=True).key_file is None  # tland pad --sim makes a throw-away fleet


def test_toml_syntax_error_names_the_file(tmp_path):
    path = write(tmp_path, "[pad\n")
    with pytest.raises(ConfigError, match="not valid TOML") as info:
        load_config(path)
    assert info.value.source == str(path)


def test_the_example_zenoh_security_config_is_valid_zenoh():
    import zenoh
    cfg = zenoh.Config.from_file(str(EXAMPLE.with_name("zenoh-mtls.json5")))
    assert cfg.get_json("transport/link/tls/enable_mtls") == "true"
    assert cfg.get_json("access_control/default_permission") == '"deny"'


def test_allowed_hosts_default_to_loopback_the_bind_address_and_the_public_host(tmp_path):
    from pad_service.api import default_allowed_hosts
    assert default_allowed_hosts("127.0.0.1") == ("127.0.0.1", "localhost", "[::1]")
    assert "10.0.7.1" in default_allowed_hosts("10.0.7.1")
    assert default_allowed_hosts("0.0.0.0", "http://Pad-07.local:8080/") == ("127.0.0.1", "localhost", "[::1]", "pad-07.local")
    path = write(tmp_path, "[trust]\nkey_file = 'pad.key'\ntrust_file = 'trust.toml'\n[http]\nallowed_hosts = ['Pad.LOCAL', '*.fleet']\n")
    assert load_config(path).http.allowed_hosts == ("pad.local", "*.fleet")
