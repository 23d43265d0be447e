"""KeepaliveWriter, driven step by step with its own clock and a fake port (no thread)."""

import math

import pytest

from dwellcam.analysis.hardware import keepalive_writer
from dwellcam.analysis.hardware.keepalive_writer import KeepaliveWriter, request_fifo


class FakePort:
    def __init__(self):
        self.writes: list[bytes] = []
        self.fail = False

    def write(self, data: bytes) -> int:
        if self.fail:
            raise OSError("the device went away")
        self.writes.append(bytes(data))
        return len(data)


def test_keepalives_fall_due_on_their_own_deadline_after_the_last_write():
    port = FakePort()
    writer = KeepaliveWriter(keepalive_period=0.003)
    assert writer.due() == math.inf and not writer.poll(1.0)  # no port, no frame
    writer.attach(port)
    assert not writer.poll(1.0) and port.writes == []  # never makes up a frame
    writer.write(b"a050505515151", now=1.0)
    assert writer.due() == pytest.approx(1.003)
    assert not writer.poll(1.0029)
    assert writer.poll(1.0031)  # late by 0.1 ms: the next deadline counts from this write
    assert writer.due() == pytest.approx(1.0061)
    writer.write(b"a060505515151", now=1.004)  # a change moves the deadline
    assert not writer.poll(1.0061)
    assert writer.poll(1.007)
    assert port.writes == [b"a050505515151"] * 2 + [b"a060505515151"] * 2
    counts = writer.counts()
    assert counts.keepalive_frames == 2 and counts.last_write_time == 1.007


def test_a_failed_keepalive_stops_the_stream_until_attached_again():
    port = FakePort()
    writer = KeepaliveWriter(keepalive_period=0.003)
    writer.attach(port)
    writer.write(b"h", now=0.0)
    port.fail = True
    assert not writer.poll(0.01)  # never raises
    assert "the device went away" in writer.counts().error
    assert writer.due() == math.inf and not writer.poll(0.02)
    port.fail = False
    writer.attach(port)  # reconnected
    assert writer.counts().error == "" and writer.poll(0.02)


def test_a_failed_write_of_the_callers_frame_raises_and_records_nothing():
    port = FakePort()
    writer = KeepaliveWriter(keepalive_period=0.003)
    writer.attach(port)
    writer.write(b"h", now=0.0)
    port.fail = True
    with pytest.raises(OSError):
        writer.write(b"a050505515151", now=0.001)
    assert writer.due() == pytest.approx(0.003)  # still the last frame that went
    writer.detach()
    with pytest.raises(RuntimeError, match="no port"):
        writer.write(b"h", now=0.002)


def test_keepalive_period_zero_means_none():
    port = FakePort()
    writer = KeepaliveWriter(keepalive_period=0.0)
    writer.attach(port)
    writer.write(b"h", now=0.0)
    assert writer.due() == math.inf and not writer.poll(100.0)
    with pytest.raises(ValueError, match="keepalive_period"):
        KeepaliveWriter(keepalive_period=-1.0)


def test_realtime_priority_is_asked_for_only_when_wanted(monkeypatch):
    calls = []
    monkeypatch.setattr(keepalive_writer.os, "sched_setscheduler", lambda *a: calls.append(a))
    assert request_fifo(0) == "" and calls == []
    assert request_fifo(40) == "" and calls[0][1] == keepalive_writer.os.SCHED_FIFO

    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(keepalive_writer.os, "sched_setscheduler", refuse)
    assert "refused" in request_fifo(40)
