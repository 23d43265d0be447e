"""Shared test settings: hypothesis profiles (CI runs the default; `-p dev` is not needed),
and fixtures used across folders."""

import time

import pytest
import serial
from hypothesis import HealthCheck, settings

settings.register_profile(
    "default", max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("default")


@pytest.fixture
def discrete_step():
    """Applies a system's unique periodic discrete update to its context, in place."""

    def step(system, context):
        context.get_mutable_discrete_state().SetFrom(
            system.EvalUniquePeriodicDiscreteUpdate(context)
        )

    return step


@pytest.fixture
def write_log(monkeypatch):
    """Every write() a platform driver makes through pyserial: (clock(), bytes), the clock
    time.monotonic unless a test sets `write_log.clock`."""

    class WriteLog(list):
        clock = staticmethod(time.monotonic)

    log = WriteLog()
    original = serial.serial_for_url

    def recording(*args, **kwargs):
        port = original(*args, **kwargs)
        real_write = port.write

        def write(data):
            log.append((log.clock(), bytes(data)))
            return real_write(data)

        port.write = write
        return port

    monkeypatch.setattr(serial, "serial_for_url", recording)
    return log
