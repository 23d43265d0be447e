"""KeepaliveWriter: a serial frame stream that keeps its own deadlines.

The SPRK driver streams its frame continuously (`FrameScheduler`'s keep-alive below one
rate-limit period). When the keep-alives are written by the Diagram's periodic poll, a
keep-alive goes on the first poll at least ``keepalive_period`` after the last write: 3 to
4 ms apart on a 1 ms poll grid, and later by however long the Diagram's thread is held up
(a slow tick, a catch-up after a stall, a descheduled process). `KeepaliveWriter` takes the
keep-alives off the Diagram's thread: it owns the port's writes, writes the caller's frames
at once (`write`, from the Diagram's update, which still decides every frame's content), and
from its own thread writes the latest of them again whenever ``keepalive_period`` s pass
without a write, on a deadline measured from the last write, not on a poll grid. It never
makes up a frame: it only repeats the last one it was given.

`poll(now)` is one step of that thread (write the keep-alive if due); the thread loops on it
and sleeps until `due()`. Tests drive `poll` with their own clock and port.

Real-time priority (``realtime_priority`` > 0): the thread asks Linux for SCHED_FIFO at that
priority for itself only (`request_fifo`), so a loaded machine's other processes no longer
delay its wake-ups; without the permission (CAP_SYS_NICE, or an rtprio limit) it warns once
and runs at normal priority. Off by default.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
from collections.abc import Callable

from dwellcam.analysis.hardware.reconnect import PORT_ERRORS


def request_fifo(priority: int) -> str:
    """Asks for SCHED_FIFO at `priority` for the calling thread (Linux: scheduling is per
    thread). Returns "" when granted, else what refused it (the caller warns)."""
    if priority <= 0:
        return ""
    if not hasattr(os, "sched_setscheduler"):
        return "real-time scheduling is not available on this platform"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, ValueError) as error:
        return f"SCHED_FIFO priority {priority} refused ({error}); running at normal priority"
    return ""


@dataclasses.dataclass(frozen=True)
class KeepaliveCounts:
    """What the writer did (a snapshot)."""

    keepalive_frames: int = 0
    """Keep-alives written by `poll` (by the thread, or the caller's polls)."""
    last_write_time: float = -math.inf
    """s (the writer's clock) of the last write, any kind."""
    error: str = ""
    """The keep-alive write that failed since the last `attach` ("" if none): the writer then
    stops writing until attached again (the caller reconnects)."""
    notice: str = ""
    """Why real-time priority was not granted ("" if granted or not asked for)."""


class KeepaliveWriter:
    """Writes frames to a serial port, keeping the latest one alive (see the module doc).

    Thread-safe: `write`, `attach`, `detach` and `counts` from the caller's thread, `poll`
    from the writer's thread; every write holds one lock, so frames never interleave.
    """

    def __init__(
        self,
        *,
        keepalive_period: float,
        clock: Callable[[], float] = time.monotonic,
        realtime_priority: int = 0,
        name: str = "keepalive-writer",
    ):
        if not keepalive_period >= 0:
            raise ValueError(f"keepalive_period must be >= 0 (0: none), got {keepalive_period}")
        self._period = float(keepalive_period) if keepalive_period > 0 else math.inf
        self._clock = clock
        self._priority = int(realtime_priority)
        self._name = name
        self._lock = threading.Lock()
        self._port = None
        self._frame: bytes | None = None
        self._counts = KeepaliveCounts()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------- the caller's side
    def attach(self, port) -> None:
        """Writes go to `port` (an open pyserial port) from now on; clears a past error."""
        with self._lock:
            self._port = port
            self._counts = dataclasses.replace(self._counts, error="")

    def detach(self) -> None:
        """No more writes (the port failed or is closing); the latest frame is kept."""
        with self._lock:
            self._port = None

    def write(self, frame: bytes, now: float) -> int:
        """Writes `frame` at once (one write), makes it the frame kept alive, and returns the
        bytes written; a port error propagates (nothing is recorded then)."""
        with self._lock:
            if self._port is None:
                raise RuntimeError("KeepaliveWriter.write: no port attached")
            written = self._port.write(frame)
            self._frame = frame
            self._counts = dataclasses.replace(self._counts, last_write_time=now)
            return written

    def counts(self) -> KeepaliveCounts:
        with self._lock:
            return self._counts

    def due(self) -> float:
        """s (the writer's clock) when the next keep-alive falls due; inf when there is no
        frame, no port, a failed write or no keep-alive (``keepalive_period`` 0)."""
        with self._lock:
            if self._frame is None or self._port is None or self._counts.error:
                return math.inf
            return self._counts.last_write_time + self._period

    # ------------------------------------------------------------- the writer's side
    def poll(self, now: float) -> bool:
        """Writes the latest frame again if ``keepalive_period`` s passed since the last
        write (True if it did). A failed write is recorded in `counts` and stops the
        keep-alives until the next `attach`; it never raises."""
        with self._lock:
            if self._frame is None or self._port is None or self._counts.error:
                return False
            if now < self._counts.last_write_time + self._period:
                return False
            try:
                written = self._port.write(self._frame)
                if written != len(self._frame):
                    raise OSError(f"wrote {written} of {len(self._frame)} bytes")
            except PORT_ERRORS as error:  # reported to the caller, never raised
                self._counts = dataclasses.replace(self._counts, error=f"keep-alive: {error}")
                return False
            self._counts = dataclasses.replace(
                self._counts,
                keepalive_frames=self._counts.keepalive_frames + 1,
                last_write_time=now,
            )
            return True

    def start(self) -> None:
        """Starts the writer's thread (once); it uses the writer's clock for deadlines and
        sleeps in wall-clock seconds, so the clock must be a wall clock."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stops and joins the thread (idempotent); the port is left to the caller."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def _run(self) -> None:
        notice = request_fifo(self._priority)
        if notice:
            with self._lock:
                self._counts = dataclasses.replace(self._counts, notice=notice)
        while not self._stop.is_set():
            self.poll(self._clock())
            delay = self.due() - self._clock()
            if delay > 0 and self._stop.wait(min(delay, 0.05)):
                return
