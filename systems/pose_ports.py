"""Conversions between the offsets about home that analysis/ works in and the RigidTransform
poses on the systems' ports (helpers for the LeafSystems; no system of its own)."""

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

_IDENTITY = RotationMatrix()


def pose_of_offsets(offsets: np.ndarray, home_height: float) -> RigidTransform:
    """X_BP for offsets [x, y, z, roll, pitch, yaw] about home (m, rad); a pure translation
    (the usual 2D pan) skips the rotation's construction.

    Called on every control step: the (RotationMatrix, ndarray) constructor is the one
    pybind resolves fastest (~1 us against ~6 us for a list of numpy floats)."""
    x, y, z, roll, pitch, yaw = np.asarray(offsets, dtype=float).tolist()
    p = np.array([x, y, z + home_height])
    if roll == 0.0 and pitch == 0.0 and yaw == 0.0:
        return RigidTransform(_IDENTITY, p)
    return RigidTransform(RotationMatrix(RollPitchYaw(roll, pitch, yaw)), p)
