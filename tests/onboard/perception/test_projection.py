import math

import numpy as np
import pytest

from onboard.camera import boson640
from onboard.estimate.projection import (
    C_n_b,
    C_s_b,
    euler_from_C_n_b,
    ground_jacobian_px,
    project_pad_points,
    project_to_plane,
    wrap_pi,
)

H_M = 5.0


def test_principal_point_of_a_level_nadir_camera_lands_under_the_camera():
    cam = boson640(distortion=False)
    p, ok = project_to_plane(cam, np.array([[cam.cx_px, cam.cy_px]]), H_M, 0.0, 0.0)
    assert ok.all()
    assert np.allclose(p[0], [cam.r_b_c_m[0], cam.r_b_c_m[1], H_M], atol=1e-9)


def test_pixel_offsets_scale_with_height_over_focal_length():
    cam = boson640(distortion=False)
    du, dv = 40.0, -25.0
    p, _ = project_to_plane(cam, np.array([[cam.cx_px + du, cam.cy_px + dv]]), H_M, 0.0, 0.0)
    # camera x = body right, camera y = body backward
    assert p[0, 1] == pytest.approx(du * H_M / cam.fx_px)
    assert p[0, 0] == pytest.approx(cam.r_b_c_m[0] - dv * H_M / cam.fy_px)


def test_roll_moves_the_ground_point_of_the_image_centre_sideways():
    cam = boson640(distortion=False).with_mounting(r_b_c_m=np.zeros(3))
    roll = math.radians(5.0)
    p, _ = project_to_plane(cam, np.array([[cam.cx_px, cam.cy_px]]), H_M, roll, 0.0)
    # rolling right (positive, right side down) swings the belly, and the camera axis, to the left
    assert p[0, 1] == pytest.approx(-H_M * math.tan(roll))
    assert p[0, 0] == pytest.approx(0.0, abs=1e-12)


def test_projection_inverts_pad_to_image_for_tilted_poses():
    cam = boson640()
    rng = np.random.default_rng(3)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-math.pi, math.pi)
        pos = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), -rng.uniform(0.5, 20)])
        pts = np.column_stack([rng.uniform(-0.5, 0.5, 6), rng.uniform(-0.5, 0.5, 6), np.zeros(6)])
        uv, front = project_pad_points(cam, pts, pos, roll, pitch, yaw)
        p_s, ok = project_to_plane(cam, uv, -pos[2], roll, pitch)
        assert ok.all() and front.all()
        # p_s is relative to the body origin in S: rotate by yaw into P and add the position
        back = (np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]) @ p_s[:, :2].T).T + pos[:2]
        assert np.max(np.abs(back - pts[:, :2])) < 1e-6


def test_rays_above_the_horizon_are_invalid():
    cam = boson640()
    _, ok = project_to_plane(cam, np.array([[320.0, 0.0]]), H_M, 0.0, math.radians(80.0))
    assert not ok[0]


def test_ground_jacobian_matches_metres_per_pixel():
    cam = boson640(distortion=False)
    J = ground_jacobian_px(cam, np.array([[cam.cx_px, cam.cy_px]]), H_M, 0.0, 0.0)[0]
    g = H_M / cam.fx_px
    assert np.allclose(J, [[0.0, -g], [g, 0.0]], atol=1e-9)


def test_euler_round_trip_and_stabilized_rotation():
    for roll, pitch, yaw in [(0.1, -0.2, 3.0), (-0.3, 0.25, -2.9), (0.0, 0.0, math.pi)]:
        r, p, y = euler_from_C_n_b(C_n_b(roll, pitch, yaw))
        assert (r, p) == pytest.approx((roll, pitch))
        assert wrap_pi(y - yaw) == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(C_n_b(0.1, 0.2, 0.0), C_s_b(0.1, 0.2))


def test_wrap_pi_is_in_half_open_interval():
    assert wrap_pi(math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
