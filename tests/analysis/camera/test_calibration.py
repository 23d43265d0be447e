"""The calibration fit on synthetic corner observations (exact projection of a rotated,
tilted, offset, distorted stereo camera, plus 0.05 px noise): it recovers the lens poses and
intrinsics, and refuses poor data saying why."""

import math

import numpy as np
import pytest

from dwellcam.analysis.camera.calibration import (
    BoardView,
    CalibrationRefusedError,
    CameraCalibration,
    fit_calibration,
    pose_pattern,
    read_opencv_intrinsics,
    write_opencv_intrinsics,
)
from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.camera.charuco import CharucoBoardSpec
from dwellcam.analysis.camera.lens import (
    distort_pixels,
    pose,
    rotation_rpy,
    undistort_pixels,
)
from tests.lens_errors import OFFNOMINAL_MOUNTING, lens_errors

HOME = 0.0635
PLANE_P = 0.008
HALF_RANGE = [0.006, 0.006, 0.002, math.radians(3), math.radians(3), math.radians(4)]
MOUNTING = OFFNOMINAL_MOUNTING


def platform_pose(offset) -> np.ndarray:
    return pose(rotation_rpy(offset[3:]), [offset[0], offset[1], HOME + offset[2]])


def truth(camera: EndoscopeCamera):
    X_left = MOUNTING.X_WC(camera.X_WC(HOME + PLANE_P))
    X_right = X_left.copy()
    X_right[:3, 3] += camera.baseline * X_left[:3, 0]
    K = MOUNTING.K(camera.intrinsics)
    return {"left": X_left, "right": X_right}, K


def observe(spec, camera, X_PD, offsets, rng, noise=0.05):
    X_WC, K = truth(camera)
    corners_D = spec.corners_D()
    views = []
    for offset in offsets:
        X_WP = platform_pose(offset)
        corners = {}
        for eye, X in X_WC.items():
            X_WD = X_WP @ X_PD
            p_C = (corners_D @ X_WD[:3, :3].T + X_WD[:3, 3] - X[:3, 3]) @ X[:3, :3]
            ideal = np.column_stack(
                [
                    K[0, 0] * p_C[:, 0] / p_C[:, 2] + K[0, 2],
                    K[1, 1] * p_C[:, 1] / p_C[:, 2] + K[1, 2],
                ]
            )
            px = distort_pixels(ideal, K=K, distortion=MOUNTING.distortion)
            inside = (px[:, 0] > 5) & (px[:, 0] < camera.width_px - 5)
            inside &= (px[:, 1] > 5) & (px[:, 1] < camera.height_px - 5)
            ids = np.nonzero(inside)[0]
            corners[eye] = (ids, px[ids] + noise * rng.standard_normal((len(ids), 2)))
        views.append(BoardView(X_WP=X_WP, corners=corners))
    return views


def fit(views, spec, camera, **kwargs):
    nominal_X = {"left": camera.X_WC(HOME + PLANE_P)}
    nominal_X["right"] = nominal_X["left"].copy()
    nominal_X["right"][0, 3] += camera.baseline
    return fit_calibration(
        views,
        corners_D=spec.corners_D(),
        X_PD_nominal=spec.X_PD(PLANE_P),
        K_nominal={"left": camera.intrinsics, "right": camera.intrinsics},
        X_WC_nominal=nominal_X,
        size_px=(camera.width_px, camera.height_px),
        thickness=spec.thickness,
        home_X_WP=platform_pose(np.zeros(6)),
        **kwargs,
    )


@pytest.fixture(scope="module")
def setup():
    spec = CharucoBoardSpec(squares=[24, 18], position=[0.0007, -0.0004], yaw=0.02)
    camera = EndoscopeCamera()
    placed = spec.X_PD(PLANE_P)  # the board lies 0.7 mm / 0.4 mm / 1 deg from where we say
    nominal = CharucoBoardSpec(squares=[24, 18])
    return spec, nominal, camera, placed


def test_recovers_lens_poses_and_intrinsics(setup, tmp_path):
    spec, nominal, camera, placed = setup
    views = observe(spec, camera, placed, pose_pattern(HALF_RANGE), np.random.default_rng(1))
    result = fit(views, nominal, camera)
    X_true, K_true = truth(camera)
    for eye in ("left", "right"):
        lens = result.calibration.lens(eye)
        position_error, angle_error, focal_error = lens_errors(lens, X_true[eye], K_true)
        print(
            f"{eye}: position {1e3 * position_error:.4f} mm, rotation {angle_error:.4f} deg, "
            f"focal {100 * focal_error:.4f} %, rms {result.residual_rms_px[eye]:.3f} px"
        )
        assert position_error < 1e-4 and angle_error < 0.1 and focal_error < 0.005
    assert result.calibration.plane_height_W == pytest.approx(HOME + PLANE_P, abs=1e-4)
    path = tmp_path / "calibration.yaml"
    result.calibration.save(path)
    assert CameraCalibration.load(path) == result.calibration


def test_refuses_too_little_motion_and_too_few_features(setup):
    spec, nominal, camera, placed = setup
    rng = np.random.default_rng(2)
    pans_only = [o for o in pose_pattern(HALF_RANGE) if not o[3:].any()]
    with pytest.raises(CalibrationRefusedError, match=r"motion too small: roll spans 0\.00 deg"):
        fit(observe(spec, camera, placed, pans_only, rng), nominal, camera)
    few = pose_pattern(HALF_RANGE)[:5]
    with pytest.raises(CalibrationRefusedError, match="too few features: the left eye"):
        fit(observe(spec, camera, placed, few, rng), nominal, camera)
    away = CharucoBoardSpec(squares=[24, 18], position=[0.05, 0.0])
    with pytest.raises(CalibrationRefusedError, match="plane not visible"):
        fit(observe(away, camera, away.X_PD(PLANE_P), few, rng), nominal, camera)


def test_distortion_round_trip_and_opencv_intrinsics_file(tmp_path):
    camera = EndoscopeCamera()
    K = MOUNTING.K(camera.intrinsics)
    uv = np.array([[0.5, 0.5], [1919.5, 1079.5], [960.0, 540.0], [100.0, 900.0]])
    back = undistort_pixels(
        distort_pixels(uv, K=K, distortion=MOUNTING.distortion), K=K, distortion=MOUNTING.distortion
    )
    assert np.abs(back - uv).max() < 1e-6
    path = tmp_path / "opencv.yaml"
    write_opencv_intrinsics(path, K, MOUNTING.distortion, (1920, 1080))
    K_read, d, size = read_opencv_intrinsics(path)
    assert np.allclose(K_read, K) and np.allclose(d, MOUNTING.distortion) and size == (1920, 1080)
