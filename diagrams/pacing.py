"""Real-time pacing that wakes for a datagram instead of sleeping through it.

Drake's Simulator paces real time by sleeping until each event's wall-clock time, so a dVRK
datagram that arrives just after a socket poll waits a whole poll period (1 ms) before the
Diagram sees it: on average half a period, and the 99th percentile of the
datagram-to-serial-frame latency is a full period plus the machine's wake-up jitter.

`WakeOnDataPacer` advances the Simulator (its own real-time rate set to 0) one control tick
at a time, to b_k = (k + 0.05) period: Simulator.AdvanceTo(t) leaves the update events due
at exactly t for the next call, so the boundary lies just after the control tick k period,
and each AdvanceTo(b_k) runs the socket poll just before the tick (the hardware scenarios
poll 0.1 ms early) and the control tick that sends its result to the driver. Tick k is due
at wall time start + b_k; the pacer
lets it run up to one period early, as soon as one of the given sockets becomes readable
(select), and otherwise at its due time. So a datagram is polled, and its command written,
within the Diagram's computing time of its arrival, and the simulated clock is never more
than one period ahead of the wall clock (nor behind it, unless the machine cannot keep up,
when ticks run back to back as under Drake's pacing). The speed limits are per simulated
second, so running a tick early changes no command: it only makes it sooner.
"""

import math
import select
import time

from pydrake.systems.analysis import Simulator


class WakeOnDataPacer:
    """Advances `simulator` in real time on the tick grid (k + 0.05) period (s), each tick
    released early (by up to one period) when any of `sockets` has data."""

    def __init__(self, simulator: Simulator, *, sockets: list, period: float):
        if not period > 0:
            raise ValueError(f"pacing period must be > 0, got {period}")
        self._simulator = simulator
        self._sockets = list(sockets)
        self._period = period
        simulator.set_target_realtime_rate(0.0)  # the pacer keeps the wall clock
        self._wall_start = time.perf_counter() - simulator.get_context().get_time()
        self.early_ticks = 0
        """Ticks released early by a datagram (for tests and logs)."""

    def advance_to(self, target: float) -> None:
        """Simulator.AdvanceTo(target), paced on the wall clock as described above."""
        context = self._simulator.get_context()
        period = self._period
        while context.get_time() < target:
            k = math.floor(context.get_time() / period - 0.05 + 1e-9) + 1
            tick = min((k + 0.05) * period, target)
            due = self._wall_start + tick
            earliest = due - period
            now = time.perf_counter()
            if now < earliest:
                time.sleep(earliest - now)
            remaining = due - time.perf_counter()
            if remaining > 0 and self._sockets:
                readable, _, _ = select.select(self._sockets, [], [], remaining)
                if readable:
                    self.early_ticks += 1
            elif remaining > 0:
                time.sleep(remaining)
            self._simulator.AdvanceTo(tick)
