import math

import numpy as np
import pytest

from cortexdev.pathway.attention import (
    PinholeCamera,
    attention_windows,
    cut_window,
    effective_returns,
    radar_to_vehicle,
    window_box,
)

# f = 400 px, principal point (160, 120), camera 1.2 m above the radar's ground point.
CAMERA = PinholeCamera(focal_length=(400.0, 400.0), principal_point=(160.0, 120.0))


def test_projection_matches_hand_computation():
    # (x, y, z) = (2, 0, 40): camera coordinates (2, 1.2, 40);
    # u = 400 * 2 / 40 + 160 = 180, v = 400 * 1.2 / 40 + 120 = 132.
    # (-4, 3, 20): camera (-4, -1.8, 20); u = -80 + 160 = 80, v = -36 + 120 = 84.
    np.testing.assert_allclose(CAMERA.project([[2.0, 0.0, 40.0], [-4.0, 3.0, 20.0]]), [[180.0, 132.0], [80.0, 84.0]])


def test_projection_with_pitch_and_offset_principal_point():
    # Tilted down 10 degrees: a point on the optical axis at depth d maps to the principal point.
    camera = PinholeCamera.from_field_of_view(fov_deg=45.0, height=1.2, pitch_deg=10.0)
    d = 30.0
    a = math.radians(10.0)
    # On the axis: from the camera (0, 1.2, 0) going forward-down at angle a.
    point = [0.0, 1.2 - d * math.sin(a), d * math.cos(a)]
    np.testing.assert_allclose(camera.project([point]), [[160.0, 120.0]], atol=1e-9)
    f = 160.0 / math.tan(math.radians(22.5))
    np.testing.assert_allclose(camera.focal_length, (f, f))


def test_window_size_is_object_size_over_depth():
    # Fig. 4.3: 3.8 m x 3.0 m at Z_c = 40 m -> 38 x 30 px with f = 400.
    top, bottom, left, right = window_box(CAMERA, [2.0, 0.5, 40.0])
    assert (top, bottom, left, right) == pytest.approx((120 + 400 * (1.2 - 3.0) / 40, 132.0, 161.0, 199.0))
    assert bottom - top == pytest.approx(400 * 3.0 / 40) and right - left == pytest.approx(400 * 3.8 / 40)


def test_radar_return_behind_camera_is_an_error():
    with pytest.raises(ValueError, match="behind the camera"):
        CAMERA.project([[0.0, 0.0, -5.0]])
    with pytest.raises(ValueError, match="behind the camera"):
        attention_windows(np.zeros((240, 320)), [[0.0, 0.5, -3.0]], CAMERA)


def test_bad_points_are_rejected():
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        CAMERA.project([[1.0, 2.0]])
    with pytest.raises(ValueError, match="NaN"):
        effective_returns([[np.nan, 0.0, 10.0]])
    with pytest.raises(TypeError, match="numeric"):
        CAMERA.project([["a", "b", "c"]])


def test_effective_returns_gate_80m_ahead_8m_aside():
    points = [[0, 0, 79.9], [0, 0, 80.1], [7.9, 0, 30], [-8.1, 0, 30], [8.0, 0, 80.0]]
    np.testing.assert_array_equal(effective_returns(points), [True, False, True, False, True])


def test_radar_polar_to_vehicle():
    np.testing.assert_allclose(radar_to_vehicle([10.0, 20.0], [0.0, 30.0], 0.5), [[0, 0.5, 10], [10.0, 0.5, 20 * math.cos(math.radians(30))]], atol=1e-12)


def test_small_window_goes_upper_left_unstretched_rest_grey():
    image = np.zeros((240, 320))
    image[100:120, 50:80] = np.linspace(0.2, 0.6, 30)[None, :]
    window = cut_window(image, (100, 120, 50, 80))
    assert window.shape == (56, 56)
    np.testing.assert_allclose(window[:20, :30], np.tile(np.linspace(0, 1, 30), (20, 1)))  # min-max to [0, 1]
    assert np.all(window[20:, :] == 0.5) and np.all(window[:, 30:] == 0.5)


def test_large_window_is_shrunk_keeping_aspect():
    image = np.random.default_rng(0).random((240, 320))
    window = cut_window(image, (10, 110, 20, 220))  # 100 x 200 -> 28 x 56
    assert np.all(window[28:] == 0.5)
    assert window[:28].std() > 0.01
    assert window.min() >= 0 and window.max() <= 1


def test_window_outside_image_is_an_error():
    with pytest.raises(ValueError, match="outside"):
        cut_window(np.zeros((240, 320)), (300, 340, 10, 20))


def test_attention_windows_discard_clutter():
    image = np.random.default_rng(1).random((240, 320))
    points = [[1.0, 0.5, 30.0], [0.0, 0.5, 120.0], [12.0, 0.5, 20.0], [-2.0, 0.5, 60.0]]
    windows, kept = attention_windows(image, points, CAMERA)
    np.testing.assert_array_equal(kept, [0, 3])
    assert windows.shape == (2, 56, 56)
    box = window_box(CAMERA, points[3])
    np.testing.assert_allclose(windows[1], cut_window(image, box))
