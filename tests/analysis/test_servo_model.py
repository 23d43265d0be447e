import math

import numpy as np
import pytest

from dwellcam.analysis.servo_model import (
    ServoModelConfig,
    angles_to_ticks,
    quantise_angles,
    servo_step,
    tick_signs,
    ticks_to_angles,
)

SIGN = tick_signs([False, True, False, True, False, True])


def test_first_order_response():
    config = ServoModelConfig(quantise=False)
    angles, goal, dt = np.zeros(6), np.full(6, 0.1), 0.001
    for _ in range(round(config.time_constant / dt)):
        angles = servo_step(config, angles, goal, dt, SIGN)
    np.testing.assert_allclose(angles, 0.1 * (1 - math.exp(-1)), rtol=1e-9)


def test_speed_limit():
    config = ServoModelConfig(quantise=False, max_speed=1.0)
    angles = servo_step(config, np.zeros(6), np.full(6, 2.0), 0.01, SIGN)
    np.testing.assert_allclose(angles, 0.01)


def test_ticks_xl320():
    config = ServoModelConfig()
    assert config.tick_size == pytest.approx(math.radians(300 / 1024))
    np.testing.assert_array_equal(angles_to_ticks(config, np.zeros(6), SIGN), [512] * 6)
    up = np.full(6, math.radians(30))
    ticks = angles_to_ticks(config, up, SIGN)
    np.testing.assert_array_equal(ticks, [614, 410, 614, 410, 614, 410])  # mirrored count down
    np.testing.assert_allclose(ticks_to_angles(config, ticks, SIGN), up, atol=config.tick_size / 2)
    np.testing.assert_array_equal(angles_to_ticks(config, np.full(6, 10.0), SIGN), [1023, 0] * 3)


def test_quantisation_holds_whole_ticks():
    config = ServoModelConfig()
    angles = np.linspace(-1, 1, 6)
    q = quantise_angles(config, angles, SIGN)
    assert np.all(np.abs(q - angles) <= config.tick_size / 2 + 1e-15)
    ticks = (q * SIGN) / config.tick_size
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)
    np.testing.assert_array_equal(
        quantise_angles(ServoModelConfig(quantise=False), angles, SIGN), angles
    )
