"""The off-nominal lens of the calibration tests, and how far a fitted lens is from the true
one: what those tests assert on."""

import math

import numpy as np

from dwellcam.analysis.camera.lens import LensMounting, angle_between

OFFNOMINAL_MOUNTING = LensMounting(
    roll_deg=20.0,
    tilt_deg=[2.0, -1.5],
    offset=[0.0008, -0.0005, 0.0007],
    focal_scale=[1.03, 0.97],
    distortion=[-0.25, 0.1, 0.0, 0.0, 0.0],
)
"""A rolled, tilted, offset lens with focal lengths 3 % off and barrel distortion (the one in
models/scenarios/autocam_offnominal_sim.yaml)."""


def lens_errors(lens, X_true: np.ndarray, K_true: np.ndarray) -> tuple[float, float, float]:
    """(position error m, orientation error deg, largest focal-length error as a share) of a
    fitted lens (X_WC, fx, fy) against the true pose X_true (4, 4) and intrinsics K_true."""
    position = float(np.linalg.norm(lens.X_WC[:3, 3] - X_true[:3, 3]))
    angle = math.degrees(angle_between(lens.X_WC[:3, :3], X_true[:3, :3]))
    focal = max(abs(lens.fx / K_true[0, 0] - 1), abs(lens.fy / K_true[1, 1] - 1))
    return position, angle, focal
