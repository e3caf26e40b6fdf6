"""Message models: round trips, rejection of bad input with field paths, fuzzed bytes."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.errors import MessageValidationError
from protocol.messages import (
    ALL_MESSAGES,
    ErrorReply,
    Intent,
    MarkerKind,
    MarkerStatus,
    PadInfo,
    PadState,
    PadStatus,
    PhaseHint,
    Polarity,
    RegistryAnswer,
    RegistryPadHistory,
    RegistryPadRecord,
    RegistryQuery,
    SessionAction,
    SessionRelease,
    SessionReply,
    SessionRequest,
    SessionSummary,
    StatusSample,
    VehiclePhase,
    VehicleState,
    default_pad_info,
    parse,
)

STAMP_S = 1_765_000_000.0


def _status(**kw) -> PadStatus:
    base = dict(
        pad_id="pad-01", seq=7, stamp_s=STAMP_S, state=PadState.WARMING, ready=False,
        markers=[MarkerStatus(marker_id=0, enabled=True, polarity=Polarity.HOT, face_temp_c=25.0, sink_temp_c=21.0,
                              contrast_k=5.0, target_contrast_k=8.0, duty_permille=640, power_w=3.2)],
        total_power_w=9.1, supply_power_w=9.3, background_temp_c=20.0,
        reasons=["marker 0 contrast 5.0 K below 8.0 K"], time_to_ready_s=42.0,
        session=SessionSummary(session_id="s1", vehicle_id="v1", intent=Intent.LANDING, expires_s=STAMP_S + 30,
                               phase=VehiclePhase.APPROACH, height_m=6.5),
    )
    base.update(kw)
    return PadStatus(**base)


def _record() -> RegistryPadRecord:
    return RegistryPadRecord(pad_id="pad-01", info=default_pad_info(), last_status=_status(), online=True,
                             first_seen_s=STAMP_S - 100, last_seen_s=STAMP_S, distance_m=12.5)


def _examples():
    req = SessionRequest(pad_id="pad-01", vehicle_id="v1", intent=Intent.LANDING, nonce="n0nce-123", stamp_s=STAMP_S)
    q = RegistryQuery(near_lat_deg=48.1, near_lon_deg=11.6, radius_m=5000, ready_only=True, limit=3)
    return [
        default_pad_info(),
        _status(),
        _status(state=PadState.READY, ready=True, reasons=[], time_to_ready_s=None),
        req,
        SessionReply(pad_id="pad-01", vehicle_id="v1", nonce="n0nce-123", action=SessionAction.RESERVE, granted=True,
                     session_id="s1", expires_s=STAMP_S + 30, lease_s=30),
        SessionReply(pad_id="pad-01", vehicle_id="v2", nonce="n0nce-456", action=SessionAction.RESERVE, granted=False,
                     reason="pad is reserved by another vehicle"),
        PhaseHint(pad_id="pad-01", session_id="s1", vehicle_id="v1", phase=VehiclePhase.APPROACH, height_m=3.2, stamp_s=STAMP_S),
        SessionRelease(pad_id="pad-01", session_id="s1", vehicle_id="v1", stamp_s=STAMP_S),
        VehicleState(vehicle_id="v1", stamp_s=STAMP_S, phase=VehiclePhase.REFINE, pad_id="pad-01", x_m=0.01, y_m=-0.02,
                     z_m=-0.8, yaw_rad=0.3, height_m=0.8, estimate_healthy=True),
        q,
        RegistryAnswer(query=q, pads=[_record()]),
        RegistryPadHistory(record=_record(), history=[StatusSample(stamp_s=STAMP_S, state=PadState.READY, ready=True)]),
        ErrorReply(error="bad parameter", details=["limit: must be >= 1"]),
    ]


@pytest.mark.parametrize("msg", _examples(), ids=lambda m: type(m).__name__)
def test_round_trip_through_json_bytes(msg):
    again = parse(type(msg), msg.to_bytes())
    assert again == msg
    assert json.loads(msg.to_json())["schema_version"] == 1


def test_every_message_type_has_a_round_trip_example():
    assert {type(m).__name__ for m in _examples()} == set(ALL_MESSAGES)


def _errors(model, data) -> dict[str, str]:
    with pytest.raises(MessageValidationError) as info:
        parse(model, data)
    return dict(info.value.errors)


def _pad_dict() -> dict:
    return default_pad_info().model_dump(mode="json")


def test_negative_marker_size_is_reported_with_its_path():
    d = _pad_dict()
    d["markers"][2]["size_m"] = -0.04
    errs = _errors(PadInfo, d)
    assert "markers[2].size_m" in errs and "greater than 0" in errs["markers[2].size_m"]


def test_marker_off_the_pad_is_rejected():
    d = _pad_dict()
    d["markers"][1]["x_m"] = 0.49
    (reason,) = _errors(PadInfo, d).values()
    assert "markers[1]" in reason and "off the" in reason


def test_overlapping_markers_are_rejected():
    d = _pad_dict()
    d["markers"][2]["x_m"], d["markers"][2]["y_m"] = 0.43, -0.39
    (reason,) = _errors(PadInfo, d).values()
    assert "markers[2]" in reason and "overlaps markers[1]" in reason


def test_duplicate_marker_ids_are_rejected():
    d = _pad_dict()
    d["markers"][3]["marker_id"] = 1
    (reason,) = _errors(PadInfo, d).values()
    assert "markers[3].marker_id: duplicate id 1" in reason


def test_unknown_aruco_dictionary_is_rejected():
    d = _pad_dict()
    d["markers"][0]["aruco_dictionary"] = "DICT_3X3_9"
    errs = _errors(PadInfo, d)
    assert any(path.startswith("markers[0]") and "unknown ArUco dictionary" in r for path, r in errs.items())


def test_aruco_id_outside_dictionary_is_rejected():
    d = _pad_dict()
    d["markers"][0]["aruco_id"] = 50
    errs = _errors(PadInfo, d)
    assert any("not in DICT_4X4_50" in r for r in errs.values())


@pytest.mark.parametrize("lat", [90.5, -91.0, float("nan")])
def test_latitude_out_of_range_is_rejected(lat):
    d = _pad_dict()
    d["site"]["lat_deg"] = lat
    assert "site.lat_deg" in _errors(PadInfo, d)


def test_blob_with_aruco_fields_is_rejected():
    d = _pad_dict()
    d["markers"][1]["aruco_id"] = 3
    assert any("only aruco markers" in r for r in _errors(PadInfo, d).values())


def test_unknown_fields_and_schema_versions_are_rejected():
    d = _pad_dict()
    d["colour"] = "red"
    assert "colour" in _errors(PadInfo, d)
    d = _pad_dict()
    d["schema_version"] = 2
    assert "schema_version" in _errors(PadInfo, d)


def test_ready_flag_must_agree_with_state():
    d = _status().model_dump(mode="json")
    d["ready"] = True
    assert any("contradicts state WARMING" in r for r in _errors(PadStatus, d).values())


def test_ready_status_cannot_carry_reasons():
    d = _status(state=PadState.READY, ready=True, reasons=[], time_to_ready_s=None).model_dump(mode="json")
    d["reasons"] = ["marker 2 cold"]
    assert any("cannot carry" in r for r in _errors(PadStatus, d).values())


def test_bad_pad_id_in_message_is_rejected():
    d = _pad_dict()
    d["pad_id"] = "pad/../x"
    assert "forbidden" in _errors(PadInfo, d)["pad_id"]


def test_refusal_needs_a_reason_and_grant_needs_session():
    with pytest.raises(MessageValidationError):
        parse(SessionReply, dict(pad_id="p", vehicle_id="v", nonce="n", action="reserve", granted=False))
    with pytest.raises(MessageValidationError):
        parse(SessionReply, dict(pad_id="p", vehicle_id="v", nonce="n", action="reserve", granted=True))


def test_renew_without_session_id_is_rejected():
    errs = _errors(SessionRequest, dict(pad_id="p", vehicle_id="v", intent="landing", action="renew", nonce="abcdefgh", stamp_s=1.0))
    assert any("needs session_id" in r for r in errs.values())


def test_registry_query_from_params():
    q = RegistryQuery.from_params({"near": "48.1,11.6", "radius_m": "2500", "ready": "true", "limit": "5"})
    assert (q.near_lat_deg, q.near_lon_deg, q.radius_m, q.ready_only, q.limit) == (48.1, 11.6, 2500.0, True, 5)


@pytest.mark.parametrize(
    "params, field",
    [({"near": "48.1"}, "near"), ({"near": "91,0"}, "near_lat_deg"), ({"limit": "0"}, "limit"),
     ({"radius_m": "-3", "near": "1,2"}, "radius_m"), ({"ready": "maybe"}, "ready"), ({"colour": "red"}, "colour"),
     ({"radius_m": "10"}, "<root>")],
)
def test_registry_query_rejects_bad_params(params, field):
    with pytest.raises(MessageValidationError) as info:
        RegistryQuery.from_params(params)
    paths = [p or "<root>" for p, _ in info.value.errors]
    assert field in paths


def test_default_pad_geometry_is_unambiguous():
    """The property the association relies on (module docstring): distinct distances, no mirror."""
    pad = default_pad_info()
    (aruco,) = pad.aruco_markers()
    assert aruco.kind is MarkerKind.ARUCO and aruco.size_m == pytest.approx(0.10)
    blobs = pad.blob_markers()
    assert len(blobs) == 3 and all(b.size_m == pytest.approx(0.04) for b in blobs)
    d = sorted(math.hypot(b.x_m - aruco.x_m, b.y_m - aruco.y_m) for b in blobs)
    assert min(d[1] - d[0], d[2] - d[1]) > 0.05
    # No two blobs on one line through the plate (which a mirror about that line would need).
    for i, a in enumerate(blobs):
        for b in blobs[i + 1:]:
            cross = (a.x_m - aruco.x_m) * (b.y_m - aruco.y_m) - (a.y_m - aruco.y_m) * (b.x_m - aruco.x_m)
            assert abs(cross) > 0.05


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512))
def test_arbitrary_bytes_raise_only_validation_errors(data):
    for model in ALL_MESSAGES.values():
        try:
            parse(model, data)
        except MessageValidationError:
            pass


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=10), children, max_size=5),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None)
@given(json_values)
def test_arbitrary_json_documents_raise_only_validation_errors(doc):
    text = json.dumps(doc)
    for model in ALL_MESSAGES.values():
        try:
            parse(model, text)
        except MessageValidationError:
            pass


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(list(_pad_dict())), json_values, max_size=6))
def test_mutated_pad_info_raises_only_validation_errors(changes):
    d = _pad_dict()
    d.update(changes)
    try:
        parse(PadInfo, json.dumps(d))
    except MessageValidationError:
        pass
