"""A model of the SPRK's position servos for simulation (Dynamixel XL-320 by default).

Each servo's horn angle follows its goal with a first-order response (time constant tau,
about 0.2 s for the SPRK's XL-320s), saturated at a maximum speed, discretised exactly for a
fixed step: the angle moves by (goal - angle) (1 - exp(-dt / tau)), clipped to
+-max_speed dt. Goals and readings are whole ticks: an XL-320 has 1024 ticks over 300 deg
with 512 at the horn's horizontal (DESIGN.md); a mirrored servo counts the other way, so it
rounds the other way too.
"""

import dataclasses
import math

import numpy as np


@dataclasses.dataclass
class ServoModelConfig:
    time_constant: float = 0.2
    """s, first-order position response."""
    max_speed: float = math.radians(684.0)
    """rad/s; the XL-320 no-load speed is 114 rpm = 684 deg/s."""
    ticks_per_revolution_span: int = 1024
    """Ticks over `span_deg` (XL-320: 1024 over 300 deg)."""
    span_deg: float = 300.0
    centre_tick: int = 512
    """The tick with the horn horizontal (angle 0)."""
    quantise: bool = True

    def validate(self) -> "ServoModelConfig":
        for field in ("time_constant", "max_speed", "span_deg"):
            value = getattr(self, field)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"servo field '{field}' must be > 0, got {value!r}")
        if self.ticks_per_revolution_span < 2:
            raise ValueError("servo field 'ticks_per_revolution_span' must be >= 2")
        return self

    @property
    def tick_size(self) -> float:
        """rad per tick."""
        return math.radians(self.span_deg) / self.ticks_per_revolution_span


def tick_signs(mirrored) -> np.ndarray:
    """(6,) +1 for a servo mounted normally, -1 for a mirrored one (ticks count backwards)."""
    return np.where(np.asarray(mirrored, dtype=bool), -1.0, 1.0)


def angles_to_ticks(config: ServoModelConfig, angles: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """(6,) rad -> (6,) int ticks, rounded to the nearest tick and clamped to the range;
    sign from `tick_signs`."""
    ticks = np.rint(config.centre_tick + sign * np.asarray(angles) / config.tick_size)
    return np.clip(ticks, 0, config.ticks_per_revolution_span - 1).astype(np.int64)


def ticks_to_angles(config: ServoModelConfig, ticks: np.ndarray, sign: np.ndarray) -> np.ndarray:
    return sign * (np.asarray(ticks, dtype=float) - config.centre_tick) * config.tick_size


def quantise_angles(config: ServoModelConfig, angles: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """Angles as a servo can hold them (whole ticks), or unchanged if quantise is off."""
    if not config.quantise:
        return np.asarray(angles, dtype=float)
    return ticks_to_angles(config, angles_to_ticks(config, angles, sign), sign)


def servo_step(
    config: ServoModelConfig, angles: np.ndarray, goals: np.ndarray, dt: float, sign: np.ndarray
) -> np.ndarray:
    """The true horn angles after dt s, moving toward the (tick-quantised) goals."""
    goals = quantise_angles(config, goals, sign)
    step = (goals - angles) * (1.0 - math.exp(-dt / config.time_constant))
    limit = config.max_speed * dt
    return angles + np.minimum(np.maximum(step, -limit), limit)
