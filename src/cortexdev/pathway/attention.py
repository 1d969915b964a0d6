"""Hard-coded attention: radar returns to 56×56 window images (§4.4, Figs. 4.2-4.3).

A radar return is a point ahead of the vehicle. Returns more than 80 m ahead
or more than 8 m to either side of the vehicle path are discarded (Fig. 4.2).
Each remaining point is projected into the camera image with a pinhole model
(intrinsic matrix K, extrinsic rotation R and translation t): a point p in
vehicle coordinates goes to camera coordinates ``p_c = R p + t`` and to pixel

    u = f_x X_c / Z_c + c_x   (column),     v = f_y Y_c / Z_c + c_y   (row).

The attention window is the image of the expected maximum object, a
3.8 m wide, 3.0 m high rectangle standing on the ground at the return's
distance and centred on its lateral position; without pitch its size is
``f_x 3.8 / Z_c`` by ``f_y 3.0 / Z_c`` pixels (Fig. 4.3). The attended pixels
are cut out, intensity-normalised to [0, 1] and size-normalised to 56×56: a
window that fits goes into the upper-left corner unstretched and the other
pixels are uniform grey; a larger one is shrunk, keeping its aspect ratio,
until its longer side is 56, and placed the same way.

Coordinates: vehicle frame x to the right, y up, z ahead, origin on the ground
under the radar; camera frame x to the right, y down, z along the optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cortexdev._checks import check_numeric, is_int

__all__ = [
    "MAX_AHEAD",
    "MAX_LATERAL",
    "OBJECT_HEIGHT",
    "OBJECT_WIDTH",
    "WINDOW_SIZE",
    "PinholeCamera",
    "attention_windows",
    "cut_window",
    "effective_returns",
    "radar_to_vehicle",
    "window_box",
]

MAX_AHEAD = 80.0
"""Returns farther ahead than this (m) are discarded (§4.4)."""
MAX_LATERAL = 8.0
"""Returns farther than this (m) to the left or right of the vehicle path are discarded."""
OBJECT_HEIGHT = 3.0
"""Expected maximum object height (m)."""
OBJECT_WIDTH = 3.8
"""Expected maximum object width (m)."""
WINDOW_SIZE = 56
"""Side of the size-normalised window image (pixels)."""
GREY = 0.5
"""Value of the pixels a small window does not cover."""


def _points(points, name: str = "points") -> np.ndarray:
    array = np.atleast_2d(check_numeric(name, points).astype(np.float64, copy=False))
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3) (x right, y up, z ahead, metres), got {np.shape(points)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contain NaN or infinity")
    return array


@dataclass(frozen=True)
class PinholeCamera:
    """A calibrated pinhole camera: intrinsics K and extrinsics (R, t).

    Parameters
    ----------
    focal_length : (f_x, f_y)
        Focal lengths in pixels.
    principal_point : (c_x, c_y)
        Principal point (column, row) in pixels.
    image_shape : (rows, cols)
        Image size; 240×320 in the dissertation (Table 4.2).
    rotation : 3×3 nested tuple
        R of ``p_c = R p + t``, vehicle to camera axes. The default turns
        "y up" into "y down" for a camera looking straight ahead.
    translation : 3-tuple
        t of ``p_c = R p + t`` in metres; the default is a camera 1.2 m above
        the radar's ground point.

    Examples
    --------
    >>> camera = PinholeCamera(focal_length=(400.0, 400.0), principal_point=(160.0, 120.0))
    >>> camera.project([[2.0, 0.0, 40.0]]).round(3).tolist()
    [[180.0, 132.0]]
    """

    focal_length: tuple[float, float] = (386.3, 386.3)
    principal_point: tuple[float, float] = (160.0, 120.0)
    image_shape: tuple[int, int] = (240, 320)
    rotation: tuple = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0))
    translation: tuple[float, float, float] = (0.0, 1.2, 0.0)

    def __post_init__(self) -> None:
        if len(self.focal_length) != 2 or not all(f > 0 for f in self.focal_length):
            raise ValueError(f"focal_length must be two positive numbers, got {self.focal_length!r}")
        if len(self.image_shape) != 2 or not all(is_int(s) and s > 0 for s in self.image_shape):
            raise ValueError(f"image_shape must be two positive integers (rows, cols), got {self.image_shape!r}")
        R = np.asarray(self.rotation, dtype=np.float64)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
            raise ValueError(f"rotation must be an orthonormal 3×3 matrix, got {self.rotation!r}")
        if np.shape(self.translation) != (3,):
            raise ValueError(f"translation must have 3 components, got {self.translation!r}")

    @classmethod
    def from_field_of_view(
        cls, fov_deg: float = 45.0, image_shape=(240, 320), height: float = 1.2, pitch_deg: float = 0.0
    ) -> "PinholeCamera":
        """A camera with square pixels and the given horizontal field of view (Table 4.2: 45°).

        ``pitch_deg`` tilts the optical axis down (positive) about the camera x axis.
        """
        if not 0 < fov_deg < 180:
            raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg!r}")
        rows, cols = image_shape
        f = (cols / 2) / math.tan(math.radians(fov_deg) / 2)
        a = math.radians(pitch_deg)
        tilt = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
        rotation = tilt @ np.diag([1.0, -1.0, 1.0])
        translation = tilt @ np.array([0.0, height, 0.0])
        return cls(
            (f, f), (cols / 2, rows / 2), tuple(image_shape),
            tuple(map(tuple, rotation.tolist())), tuple(translation.tolist()),
        )  # fmt: skip

    @property
    def intrinsic(self) -> np.ndarray:
        """K = [[f_x, 0, c_x], [0, f_y, c_y], [0, 0, 1]]."""
        (fx, fy), (cx, cy) = self.focal_length, self.principal_point
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def to_camera(self, points) -> np.ndarray:
        """Camera coordinates ``R p + t`` of vehicle points (n, 3)."""
        P = _points(points)
        return P @ np.asarray(self.rotation).T + np.asarray(self.translation)

    def project(self, points) -> np.ndarray:
        """Pixel coordinates (u = column, v = row) of vehicle points, shape (n, 2).

        Raises ValueError for a point on or behind the camera plane (Z_c <= 0).
        """
        C = self.to_camera(points)
        behind = C[:, 2] <= 0
        if np.any(behind):
            raise ValueError(
                f"point(s) {np.flatnonzero(behind)[:5].tolist()} lie on or behind the camera "
                f"(depth Z_c = {C[behind][0, 2]:.3g} m); a radar return must be in front of the camera"
            )
        uvw = C @ self.intrinsic.T
        return uvw[:, :2] / uvw[:, 2:]


def radar_to_vehicle(distance, angle_deg, height: float = 0.0) -> np.ndarray:
    """Vehicle coordinates (n, 3) of radar returns given as distance (m) and angle (deg, positive right)."""
    d = np.atleast_1d(np.asarray(distance, dtype=np.float64))
    a = np.radians(np.atleast_1d(np.asarray(angle_deg, dtype=np.float64)))
    if d.shape != a.shape or d.ndim != 1:
        raise ValueError(f"distance and angle must be 1-D of equal length, got {d.shape} and {a.shape}")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(a))):
        raise ValueError("distance or angle contains NaN or infinity")
    return np.stack([d * np.sin(a), np.full_like(d, height), d * np.cos(a)], axis=1)


def effective_returns(points, max_ahead: float = MAX_AHEAD, max_lateral: float = MAX_LATERAL) -> np.ndarray:
    """Boolean mask of the returns kept: at most ``max_ahead`` ahead and ``max_lateral`` to either side."""
    P = _points(points)
    return (P[:, 2] <= max_ahead) & (np.abs(P[:, 0]) <= max_lateral)


def window_box(camera: PinholeCamera, point, height: float = OBJECT_HEIGHT, width: float = OBJECT_WIDTH) -> np.ndarray:
    """Image box (top, bottom, left, right) of the expected object at a radar point (Fig. 4.3).

    The box bounds the projection of the four corners of a ``width`` × ``height``
    rectangle standing on the ground (y from 0 to ``height``) at the point's
    distance z, centred on its lateral position x. Values are fractional
    pixels and may fall outside the image.
    """
    x, _, z = _single(point)
    corners = np.array([[x - width / 2, 0.0, z], [x + width / 2, 0.0, z], [x - width / 2, height, z], [x + width / 2, height, z]])
    uv = camera.project(corners)
    return np.array([uv[:, 1].min(), uv[:, 1].max(), uv[:, 0].min(), uv[:, 0].max()])


def _single(point) -> np.ndarray:
    P = _points(point, "point")
    if len(P) != 1:
        raise ValueError(f"window_box takes one point, got {len(P)}")
    return P[0]


def cut_window(image, box, size: int = WINDOW_SIZE) -> np.ndarray:
    """Cut ``box`` (top, bottom, left, right) out of a grey image and normalise it to size × size.

    The box is rounded to whole pixels and clipped to the image. The cut is
    rescaled to [0, 1] (min to max; a uniform cut becomes grey), then placed
    in the upper-left corner of a grey (0.5) square: as it is when it fits,
    shrunk with anti-aliasing so that its longer side is ``size`` when not.
    """
    from skimage.transform import resize

    image = np.asarray(image)
    if image.ndim != 2 or not np.issubdtype(image.dtype, np.number):
        raise ValueError(f"image must be a 2-D numeric (grey) array, got shape {image.shape} and dtype {image.dtype}")
    top, bottom, left, right = (int(round(float(b))) for b in box)
    rows, cols = image.shape
    top, left, bottom, right = max(top, 0), max(left, 0), min(bottom, rows), min(right, cols)
    if bottom <= top or right <= left:
        raise ValueError(f"window box {tuple(np.round(box, 1))} lies outside the {rows}×{cols} image")
    cut = np.asarray(image[top:bottom, left:right], dtype=np.float64)
    if not np.all(np.isfinite(cut)):
        raise ValueError("the image contains NaN or infinity inside the window")
    low, span = cut.min(), np.ptp(cut)
    cut = (cut - low) / span if span > 0 else np.full_like(cut, GREY)
    h, w = cut.shape
    if max(h, w) > size:
        scale = size / max(h, w)
        h, w = max(1, round(h * scale)), max(1, round(w * scale))
        cut = np.clip(resize(cut, (h, w), anti_aliasing=True), 0.0, 1.0)
    window = np.full((size, size), GREY)
    window[:h, :w] = cut
    return window


def attention_windows(image, points, camera: PinholeCamera, size: int = WINDOW_SIZE):
    """Windows for every effective radar return of one frame.

    Returns ``(windows, kept)``: windows (m, size, size) for the returns
    ``kept`` (indices into ``points``) that pass :func:`effective_returns`
    and whose window overlaps the image. A kept return behind the camera
    raises ValueError.
    """
    P = _points(points)
    kept = np.flatnonzero(effective_returns(P))
    windows, visible = [], []
    for i in kept:
        box = window_box(camera, P[i])
        if box[1] <= 0 or box[0] >= camera.image_shape[0] or box[3] <= 0 or box[2] >= camera.image_shape[1]:
            continue
        windows.append(cut_window(image, box, size))
        visible.append(i)
    return np.array(windows).reshape(-1, size, size), np.asarray(visible, dtype=np.int64)
