"""Dynamixel servo models: position ticks <-> servo angles, and their control tables.

Servo angle convention (DESIGN.md): alpha is the horn angle from the horizontal, positive
up, in radians. A servo reports its position in ticks; the horn is horizontal at the
model's centre tick. Servos mounted mirrored (``StewartGeometry.mirrored``, legs 1, 3, 5 on
the SPRK) turn the other way, so their ticks run opposite to alpha:

    ticks = center + s * alpha * ticks_per_rad,   s = -1 if mirrored else +1.

Models (Protocol 2.0 control tables, ROBOTIS e-Manual):

* XL-320: 0..1023 over 300 deg (1023 ticks span 300 deg, as in the SPRK firmware's
  ``servo_mult = 1023 / (300 deg)``), 512 = horizontal; 2-byte positions.
* XM430 (W210/W350): 0..4095 over 360 deg (4096 ticks per turn), 2048 = horizontal;
  4-byte positions.

`angles_to_ticks` rounds to the nearest tick and clamps to the model's range (and, when
given, to the servo angle limits); `ticks_to_angles` is exact.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class ServoModel:
    """Tick model and the Protocol 2.0 control-table addresses a driver needs."""

    name: str
    model_number: int
    max_ticks: int
    center_ticks: int
    ticks_per_rad: float
    position_bytes: int
    addr_torque_enable: int
    addr_goal_position: int
    addr_present_position: int
    addr_hardware_error_status: int
    addr_moving: int
    control_table_size: int
    hardware_error_bits: tuple[tuple[int, str], ...]
    """(bit, name) of the Hardware Error Status register."""

    @property
    def tick_rad(self) -> float:
        """rad per tick (the quantisation step)."""
        return 1.0 / self.ticks_per_rad

    def describe_hardware_error(self, value: int) -> str:
        """Names of the set bits, e.g. 'overheating, overload' ('' when 0)."""
        names = [name for bit, name in self.hardware_error_bits if value & (1 << bit)]
        unknown = value & ~sum(1 << bit for bit, _ in self.hardware_error_bits)
        if unknown:
            names.append(f"unknown bits 0x{unknown:02x}")
        return ", ".join(names)


XL320 = ServoModel(
    name="XL320",
    model_number=350,
    max_ticks=1023,
    center_ticks=512,
    ticks_per_rad=1023 / math.radians(300.0),
    position_bytes=2,
    addr_torque_enable=24,
    addr_goal_position=30,
    addr_present_position=37,
    addr_hardware_error_status=50,
    addr_moving=49,
    control_table_size=53,
    hardware_error_bits=((0, "overload"), (1, "overheating"), (2, "input voltage")),
)

XM430 = ServoModel(
    name="XM430",
    model_number=1020,  # XM430-W350; the W210 is 1030 and has the same table
    max_ticks=4095,
    center_ticks=2048,
    ticks_per_rad=4096 / (2 * math.pi),
    position_bytes=4,
    addr_torque_enable=64,
    addr_goal_position=116,
    addr_present_position=132,
    addr_hardware_error_status=70,
    addr_moving=122,
    control_table_size=147,
    hardware_error_bits=(
        (0, "input voltage"),
        (2, "overheating"),
        (3, "motor encoder"),
        (4, "electrical shock"),
        (5, "overload"),
    ),
)

SERVO_MODELS = {model.name: model for model in (XL320, XM430)}


@functools.lru_cache(maxsize=16)
def servo_model(name: str) -> ServoModel:
    """'XL320' or 'XM430' (case and dashes ignored)."""
    key = name.upper().replace("-", "").replace("_", "")
    if key not in SERVO_MODELS:
        raise ValueError(f"unknown servo model {name!r}; expected one of {sorted(SERVO_MODELS)}")
    return SERVO_MODELS[key]


def _signs(mirrored) -> np.ndarray:
    if not isinstance(mirrored, tuple):
        mirrored = tuple(bool(m) for m in mirrored)
    return _signs_of(mirrored)


@functools.lru_cache(maxsize=64)
def _signs_of(mirrored: tuple[bool, ...]) -> np.ndarray:
    signs = np.where(np.asarray(mirrored, dtype=bool), -1.0, 1.0)
    signs.setflags(write=False)
    return signs


def angles_to_ticks(
    model: ServoModel,
    angles,
    mirrored,
    *,
    limits: tuple[float, float] | None = None,
) -> np.ndarray:
    """Servo angles (rad) -> goal ticks (int64), nearest tick, clamped.

    Args:
      model: the servo model.
      angles: (..., n) rad, DESIGN.md's convention.
      mirrored: (n,) bool per servo.
      limits: optional (low, high) rad, applied to the angle before conversion.

    Raises:
      ValueError: non-finite angles (a driver must not send them).
    """
    angles = np.asarray(angles, dtype=float)
    if not np.isfinite(angles).all():
        raise ValueError(f"servo angles must be finite, got {angles.tolist()}")
    if limits is not None:
        angles = np.minimum(np.maximum(angles, limits[0]), limits[1])
    ticks = np.rint(model.center_ticks + _signs(mirrored) * angles * model.ticks_per_rad)
    return np.minimum(np.maximum(ticks, 0), model.max_ticks).astype(np.int64)


def ticks_to_angles(model: ServoModel, ticks, mirrored) -> np.ndarray:
    """Ticks (..., n) -> servo angles (rad)."""
    ticks = np.asarray(ticks, dtype=float)
    return _signs(mirrored) * (ticks - model.center_ticks) / model.ticks_per_rad
