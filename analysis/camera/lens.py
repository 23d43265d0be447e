"""A real lens beside the nominal camera: its mounting error, OpenCV's distortion model, and
poses as (translation, roll-pitch-yaw).

The nominal endoscope (camera_model.py) looks straight down with its image axes along the
platform's; a real one is rolled about its axis, tilted, offset, and its focal lengths and
distortion differ. `LensMounting` says by how much (the twin renders such a camera to test
the calibration); `distort_pixels` / `undistort_pixels` are OpenCV's radial-tangential model
(k1, k2, p1, p2, k3) on continuous pixel coordinates.

Pixel convention: Drake's (pixel centres at integer + 0.5), as everywhere in this project;
the model is the same in OpenCV's convention (centres at integers) with cx, cy shifted by
0.5, so these functions take K and pixels in one convention and return that convention.
"""

import dataclasses
import math

import numpy as np

from dwellcam.analysis.common.config import Config, setting


def rotation_rpy(rpy: np.ndarray) -> np.ndarray:
    """(3, 3) R = Rz(yaw) Ry(pitch) Rx(roll) for rpy (rad), as Drake's RollPitchYaw."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def rpy_of(R: np.ndarray) -> np.ndarray:
    """(3,) roll, pitch, yaw (rad) of a rotation matrix (inverse of `rotation_rpy`)."""
    R = np.asarray(R, dtype=float)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """(3,) axis * angle (rad) of a rotation matrix."""
    R = np.asarray(R, dtype=float)
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if math.pi - angle < 1e-6:  # near a half turn: the axis from the symmetric part
        _, v = np.linalg.eigh((R + np.eye(3)) / 2)
        return v[:, -1] * angle
    return axis / (2 * math.sin(angle)) * angle


def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of axis * angle w (Rodrigues)."""
    w = np.asarray(w, dtype=float)
    angle = float(np.linalg.norm(w))
    if angle < 1e-15:
        return np.eye(3)
    k = w / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def angle_between(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """rad, the angle of the rotation taking R_a to R_b."""
    return float(np.linalg.norm(rotation_vector(np.asarray(R_a).T @ np.asarray(R_b))))


@dataclasses.dataclass
class LensMounting(Config):
    """How a (simulated) real endoscope differs from the nominal one: each eye's optical frame
    is the nominal one turned by `tilt_deg` about its own x then y axes and `roll_deg` about
    its optical axis, then moved by `offset` (in W); its focal lengths are the nominal ones
    times `focal_scale`; `distortion` is OpenCV's (k1, k2, p1, p2, k3). All zero / one: the
    nominal camera exactly."""

    roll_deg: float = setting(0.0, low=-180.0, high=180.0, unit="deg")
    tilt_deg: list[float] = setting([0.0, 0.0], length=2, low=-20.0, high=20.0, unit="deg")
    offset: list[float] = setting([0.0, 0.0, 0.0], length=3, low=-0.01, high=0.01, unit="m")
    focal_scale: list[float] = setting([1.0, 1.0], length=2, low=0.5, high=2.0)
    distortion: list[float] = setting([0.0] * 5, length=5, low=-2.0, high=2.0)

    @property
    def is_nominal(self) -> bool:
        return (
            self.roll_deg == 0
            and not any(self.tilt_deg)
            and not any(self.offset)
            and self.focal_scale == [1.0, 1.0]
            and not any(self.distortion)
        )

    def X_WC(self, X_WC_nominal: np.ndarray) -> np.ndarray:
        """(4, 4) the mounted lens's optical frame for its nominal pose."""
        X = np.asarray(X_WC_nominal, dtype=float)
        tilt_x, tilt_y = (math.radians(v) for v in self.tilt_deg)
        turn = (
            rotation_rpy([tilt_x, 0, 0])
            @ rotation_rpy([0, tilt_y, 0])
            @ rotation_rpy([0, 0, math.radians(self.roll_deg)])
        )
        return pose(X[:3, :3] @ turn, X[:3, 3] + np.asarray(self.offset, dtype=float))

    def K(self, K_nominal: np.ndarray) -> np.ndarray:
        K = np.array(K_nominal, dtype=float)
        K[0, 0] *= self.focal_scale[0]
        K[1, 1] *= self.focal_scale[1]
        return K


def _coefficients(distortion) -> np.ndarray:
    d = np.zeros(5)
    values = np.asarray(distortion, dtype=float).ravel()
    d[: len(values)] = values[:5]
    return d


def distort_normalised(xy: np.ndarray, distortion) -> np.ndarray:
    """(..., 2) ideal normalised image coordinates (x/z, y/z) -> distorted (OpenCV model)."""
    k1, k2, p1, p2, k3 = _coefficients(distortion)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def distort_pixels(uv: np.ndarray, *, K: np.ndarray, distortion) -> np.ndarray:
    """(..., 2) ideal (pinhole) pixels -> the pixels where the distorting lens images them."""
    uv = np.asarray(uv, dtype=float)
    xy = np.stack([(uv[..., 0] - K[0, 2]) / K[0, 0], (uv[..., 1] - K[1, 2]) / K[1, 1]], -1)
    d = distort_normalised(xy, distortion)
    return np.stack([d[..., 0] * K[0, 0] + K[0, 2], d[..., 1] * K[1, 1] + K[1, 2]], -1)


def undistort_pixels(
    uv: np.ndarray, *, K: np.ndarray, distortion, iterations: int = 30
) -> np.ndarray:
    """(..., 2) pixels of the distorting lens -> ideal pinhole pixels (the inverse of
    `distort_pixels`, by fixed-point iteration; exact to ~1e-6 px for moderate distortion)."""
    uv = np.asarray(uv, dtype=float)
    coefficients = _coefficients(distortion)
    if not coefficients.any():
        return uv.copy()
    target = np.stack([(uv[..., 0] - K[0, 2]) / K[0, 0], (uv[..., 1] - K[1, 2]) / K[1, 1]], -1)
    xy = target.copy()
    for _ in range(iterations):
        xy = xy + (target - distort_normalised(xy, coefficients))
    return np.stack([xy[..., 0] * K[0, 0] + K[0, 2], xy[..., 1] * K[1, 1] + K[1, 2]], -1)


def render_margin(
    width_px: int, height_px: int, *, K: np.ndarray, distortion
) -> tuple[int, int, int, int]:
    """(left, top, right, bottom) px the pinhole render must extend beyond the image so
    that every pixel of the distorted image shows rendered scene: a barrel lens (k1 < 0)
    sees further out than the pinhole of the same K, and a render of only the image's size
    would leave black corners no real lens delivers. Found from the ideal pixels of the
    distorted image's border pixel centres (where the extremes are, for a moderate
    distortion), so that the bilinear reads stay within the render; 0 where the lens sees
    less."""
    u = np.arange(width_px) + 0.5
    v = np.arange(height_px) + 0.5
    border = np.concatenate(
        [
            np.stack([u, np.full_like(u, 0.5)], -1),
            np.stack([u, np.full_like(u, height_px - 0.5)], -1),
            np.stack([np.full_like(v, 0.5), v], -1),
            np.stack([np.full_like(v, width_px - 0.5), v], -1),
        ]
    )
    ideal = undistort_pixels(border, K=K, distortion=distortion) - 0.5  # OpenCV's pixels
    low, high = ideal.min(axis=0), ideal.max(axis=0) - [width_px - 1, height_px - 1]
    left, top = (math.ceil(max(0.0, -value)) for value in low)
    right, bottom = (math.ceil(max(0.0, value)) for value in high)
    return left, top, right, bottom


def distortion_maps(
    width_px: int, height_px: int, *, K: np.ndarray, distortion, margin: tuple[int, int] = (0, 0)
) -> tuple[np.ndarray, np.ndarray]:
    """(map_x, map_y) float32 (H, W) for cv2.remap: the pinhole image's pixel (OpenCV
    coordinates) that each pixel of the distorted image shows; K in Drake's convention (the
    distorted image's). `margin`: (left, top) px by which the pinhole render extends beyond
    the image (`render_margin`; its principal point is K's plus this)."""
    u, v = np.meshgrid(np.arange(width_px) + 0.5, np.arange(height_px) + 0.5)
    ideal = undistort_pixels(np.stack([u, v], -1), K=K, distortion=distortion) - 0.5
    ideal = ideal + np.asarray(margin, dtype=float)
    return ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)
