"""The thermal renderer: determinism, radiometry, noise, geometry, polarity, clutter."""

import math

import numpy as np
import pytest

from onboard.camera import boson640
from onboard.estimate.projection import project_pad_points
from protocol.messages import default_pad_info
from sim.render import ClutterShape, ClutterSpot, RenderConfig, ThermalRenderer, VehiclePose

BG_C = 15.0
SEED = 7


@pytest.fixture(scope="module")
def camera():
    return boson640()


@pytest.fixture(scope="module")
def pad():
    return default_pad_info()


def hot(pad, dk=8.0):
    return {m.marker_id: BG_C + dk for m in pad.markers}


POSE = VehiclePose(x_m=0.1, y_m=-0.05, z_m=-6.0, roll_rad=0.02, pitch_rad=-0.01, yaw_rad=0.7)


def test_same_seed_same_frames_other_seed_other_noise(camera, pad):
    a = ThermalRenderer(camera, pad, seed=SEED)
    b = ThermalRenderer(camera, pad, seed=SEED)
    c = ThermalRenderer(camera, pad, seed=SEED + 1)
    fa = [a.render(POSE, hot(pad), BG_C) for _ in range(2)]
    fb = [b.render(POSE, hot(pad), BG_C) for _ in range(2)]
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb))
    assert not np.array_equal(fa[0], fa[1])  # temporal noise
    assert not np.array_equal(fa[0], c.render(POSE, hot(pad), BG_C))


def test_counts_are_t_linear_kelvin_times_100_and_noise_is_the_netd(camera, pad):
    cfg = RenderConfig(netd_k=0.05, fpn_sigma_k=0.0, fpn_column_sigma_k=0.0, vignetting_k=0.0)
    r = ThermalRenderer(camera, pad, cfg, seed=SEED)
    f1 = r.render(POSE, {}, BG_C).astype(np.float64)
    f2 = r.render(POSE, {}, BG_C).astype(np.float64)
    assert f1.dtype == np.float64 and np.mean(f1) == pytest.approx((BG_C + 273.15) * 100, abs=0.5)
    # temporal noise: the difference of two frames has sqrt(2) NETD
    assert np.std(f1 - f2) / math.sqrt(2) == pytest.approx(0.05 * 100, rel=0.05)


def test_fixed_pattern_and_vignetting_are_constant_across_frames(camera, pad):
    cfg = RenderConfig(netd_k=0.0, vignetting_k=0.5)
    r = ThermalRenderer(camera, pad, cfg, seed=SEED)
    f1, f2 = r.render(POSE, {}, BG_C), r.render(POSE, {}, BG_C)
    assert np.array_equal(f1, f2)
    centre = f1[246:266, 310:330].mean()
    corner = f1[:20, :20].mean()
    assert centre - corner == pytest.approx(0.5 * 100 * 0.95, rel=0.15)


def test_blob_excess_sits_at_the_projection_of_its_marker(camera, pad):
    cfg = RenderConfig(netd_k=0.0, fpn_sigma_k=0.0, fpn_column_sigma_k=0.0, vignetting_k=0.0)
    r = ThermalRenderer(camera, pad, cfg, seed=SEED)
    f = r.render(POSE, hot(pad), BG_C).astype(np.float64) - (BG_C + 273.15) * 100
    for m in pad.blob_markers():
        uv, _ = project_pad_points(camera, np.array([[m.x_m, m.y_m, 0.0]]), POSE.position_m, POSE.roll_rad,
                                   POSE.pitch_rad, POSE.yaw_rad)
        u, v = uv[0]
        x0, y0 = int(u) - 6, int(v) - 6
        patch = np.clip(f[y0:y0 + 13, x0:x0 + 13], 0, None)
        ys, xs = np.mgrid[y0:y0 + 13, x0:x0 + 13]
        cu, cv = (patch * xs).sum() / patch.sum(), (patch * ys).sum() / patch.sum()
        assert math.hypot(cu - u, cv - v) < 0.05
        # total excess = area in pixels x contrast (energy is conserved by supersampling and blur)
        area_px = (m.size_m * camera.focal_px / 6.0) ** 2
        assert patch.sum() == pytest.approx(area_px * 800, rel=0.1)


def test_cold_markers_read_below_the_background(camera, pad):
    r = ThermalRenderer(camera, pad, RenderConfig(netd_k=0.0), seed=SEED)
    f = r.render(POSE, {m.marker_id: BG_C - 8.0 for m in pad.markers}, BG_C)
    assert f.min() < (BG_C + 273.15 - 4.0) * 100
    assert f.max() < (BG_C + 273.15 + 1.0) * 100


def test_aruco_plate_shows_its_mask_pattern_up_close(camera, pad):
    r = ThermalRenderer(camera, pad, RenderConfig(netd_k=0.0), seed=SEED)
    p = VehiclePose(x_m=0.0, y_m=0.0, z_m=-0.5)
    f = r.render(p, hot(pad), BG_C).astype(np.float64)
    hotpx = f > (BG_C + 273.15 + 4.0) * 100
    # open cells + margin: a minority of the plate area, several separate hot regions
    assert 2000 < hotpx.sum() < 30000
    plate_side_px = 0.12 * camera.focal_px / 0.5
    assert hotpx.sum() < 0.7 * plate_side_px ** 2


def test_clutter_hot_spots_are_rendered_on_the_ground(camera, pad):
    spot = ClutterSpot(x_m=1.0, y_m=0.5, size_m=0.4, temp_c=35.0, shape=ClutterShape.DISC)
    r = ThermalRenderer(camera, pad, RenderConfig(netd_k=0.0, clutter=(spot,)), seed=SEED)
    p = VehiclePose(x_m=0.0, y_m=0.0, z_m=-8.0)
    f = r.render(p, {}, BG_C).astype(np.float64)
    uv, _ = project_pad_points(camera, np.array([[1.0, 0.5, 0.0]]), p.position_m, 0.0, 0.0, 0.0)
    u, v = np.round(uv[0]).astype(int)
    assert f[v, u] == pytest.approx((35.0 + 273.15) * 100, abs=30)
    disc_px = math.pi * (0.2 * camera.focal_px / 8.0) ** 2
    assert np.sum(f > (BG_C + 273.15 + 10) * 100) == pytest.approx(disc_px, rel=0.1)


def test_agc_view_is_8_bit_and_keeps_the_markers_bright(camera, pad):
    r = ThermalRenderer(camera, pad, seed=SEED)
    f = r.render(POSE, hot(pad), BG_C)
    u8 = r.to_8bit(f)
    assert u8.dtype == np.uint8 and u8.shape == f.shape
    assert u8.max() == 255 and np.median(u8) < 128


def test_render_config_rejects_nonsense():
    with pytest.raises(ValueError, match="netd_k"):
        RenderConfig(netd_k=-1.0)
    with pytest.raises(ValueError, match="size_m"):
        ClutterSpot(x_m=0, y_m=0, size_m=0.0, temp_c=20.0)


def test_ground_texture_is_fixed_to_the_ground(camera, pad):
    cfg = RenderConfig(netd_k=0.0, fpn_sigma_k=0.0, fpn_column_sigma_k=0.0, vignetting_k=0.0, ground_texture_k=1.0)
    r = ThermalRenderer(camera, pad, cfg, seed=SEED)
    a = r.render(VehiclePose(x_m=0.0, y_m=0.0, z_m=-10.0), {}, BG_C).astype(np.float64)
    b = r.render(VehiclePose(x_m=1.0, y_m=0.0, z_m=-10.0), {}, BG_C).astype(np.float64)
    assert np.std(a) / 100 == pytest.approx(1.0, rel=0.5)
    # moving 1 m forward at 10 m shifts the ground 72.5 px down in the image (image top = forward)
    shift = int(round(1.0 * camera.focal_px / 10.0))
    assert np.abs(a[100:300, 200:400] - b[100 + shift:300 + shift, 200:400]).mean() < 0.1 * np.abs(a[100:300, 200:400] - b[100:300, 200:400]).mean()
