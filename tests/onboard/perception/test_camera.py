import json
import math

import numpy as np
import pytest

from onboard.camera import BOSON640_LENSES, CameraConfigError, CameraModel, boson640


def test_boson640_default_is_the_50_deg_lens_with_12um_pixels():
    cam = boson640()
    assert (cam.width_px, cam.height_px) == (640, 512)
    assert cam.fx_px == pytest.approx(8.7e-3 / 12e-6)
    assert 46.0 < cam.hfov_deg < 52.0


def test_every_lens_preset_has_a_field_of_view_near_its_datasheet_value():
    for name, (_f, hfov_deg, _k1) in BOSON640_LENSES.items():
        cam = boson640(name)
        # barrel distortion assumed for the wide lenses; narrow ones are pinhole
        assert cam.hfov_deg == pytest.approx(hfov_deg, rel=0.2), name


def test_json_round_trip_keeps_every_parameter(tmp_path):
    cam = boson640("14mm", r_b_c_m=(0.1, -0.02, 0.05))
    path = tmp_path / "camera.json"
    cam.to_json(path)
    back = CameraModel.from_json(path)
    assert np.allclose(back.K, cam.K) and np.allclose(back.dist, cam.dist)
    assert np.allclose(back.C_b_c, cam.C_b_c) and np.allclose(back.r_b_c_m, cam.r_b_c_m)
    assert back.name == cam.name


def test_from_json_names_the_file_and_the_field(tmp_path):
    d = json.loads(boson640().to_json())
    d["fx_px"] = -3.0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(CameraConfigError, match=r"bad\.json.*fx_px"):
        CameraModel.from_json(path)
    d = json.loads(boson640().to_json())
    d["C_b_c"] = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
    path.write_text(json.dumps(d))
    with pytest.raises(CameraConfigError, match="rotation"):
        CameraModel.from_json(path)


def test_nadir_mounting_puts_forward_at_the_top_of_the_image():
    cam = boson640(distortion=False)
    # a point ahead of the camera (body x) and below it (body z) in body FRD
    p_b = np.array([1.0, 0.0, 5.0])
    p_c = cam.C_b_c.T @ p_b
    uv = cam.project_c(p_c[None, :])[0]
    assert uv[1] < cam.cy_px - 50  # up in the image
    assert abs(uv[0] - cam.cx_px) < 1e-6
    p_right = cam.C_b_c.T @ np.array([0.0, 1.0, 5.0])
    assert cam.project_c(p_right[None, :])[0][0] > cam.cx_px + 50


def test_undistort_inverts_projection_across_the_frame():
    cam = boson640("6.3mm")
    uv = np.array([[0.0, 0.0], [639.0, 511.0], [320.0, 10.0], [5.0, 256.0]])
    n = cam.undistort_px(uv)
    back = cam.project_c(np.column_stack([n, np.ones(len(n))]))
    assert np.max(np.abs(back - uv)) < 1e-3
    assert math.isfinite(cam.hfov_deg)
