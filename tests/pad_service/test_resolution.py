"""Numbers leave the pad's API at their resolution (issue 17: the API showed 27.990000000000002)."""

from __future__ import annotations

import json

from pad_service.resolution import decimals_for, rounded


def test_physical_numbers_are_rounded_by_their_unit_suffix():
    out = rounded({"face_temp_c": 27.990000000000002, "contrast_k": 0.009999999999990905, "power_w": 0.1 + 0.2,
                   "x_m": 0.12345, "stamp_s": 1765939400.1234567, "lat_deg": 48.080300000001, "heading_deg": 12.3456,
                   "yaw_rad": 0.123456, "poll_rate_hz": 9.87654})
    assert out == {"face_temp_c": 27.99, "contrast_k": 0.01, "power_w": 0.3, "x_m": 0.123, "stamp_s": 1765939400.123,
                   "lat_deg": 48.0803, "heading_deg": 12.35, "yaw_rad": 0.1235, "poll_rate_hz": 9.88}
    assert json.dumps(out["face_temp_c"]) == "27.99"


def test_nested_values_lists_and_other_numbers():
    out = rounded({"markers": [{"marker_id": 1, "face_c": 20.004999, "duty_permille": 512, "at_contrast": True}],
                   "face_temp_c": {"0": 1.23456}, "reasons": ["x"], "seq": 7, "count": 0.1 + 0.2,
                   "sizes_m": [0.1 + 0.2, None], "tiny_k": -0.0001, "none_c": None, "nan_k": float("nan")})
    assert out["markers"] == [{"marker_id": 1, "face_c": 20.0, "duty_permille": 512, "at_contrast": True}]
    assert out["face_temp_c"] == {"0": 1.23456}  # a dict's keys name markers, not units
    assert out["count"] == 0.1 + 0.2  # not a physical quantity: untouched
    assert out["sizes_m"] == [0.3, None] and out["seq"] == 7 and out["none_c"] is None
    assert str(out["tiny_k"]) == "0.0"  # no "-0.0"
    assert out["nan_k"] != out["nan_k"]


def test_the_specific_suffix_wins():
    assert decimals_for("lat_deg") == 7 and decimals_for("heading_deg") == 2
    assert decimals_for("marker_id") is None and decimals_for("state") is None
