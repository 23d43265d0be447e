"""Conversions between the offsets about home that analysis/ works in and the RigidTransform
poses on the systems' ports (helpers for the LeafSystems; no system of its own)."""

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw


def pose_of_offsets(offsets: np.ndarray, home_height: float) -> RigidTransform:
    """X_BP for offsets [x, y, z, roll, pitch, yaw] about home (m, rad); a pure translation
    (the usual 2D pan) skips the rotation's construction."""
    p = [offsets[0], offsets[1], offsets[2] + home_height]
    if offsets[3] == 0.0 and offsets[4] == 0.0 and offsets[5] == 0.0:
        return RigidTransform(p)
    return RigidTransform(RollPitchYaw(offsets[3], offsets[4], offsets[5]), p)
