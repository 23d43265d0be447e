"""WakeOnDataPacer: real-time pacing that releases a tick early when a datagram arrives."""

import socket
import threading
import time

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus, LeafSystem

from dwellcam.diagrams.pacing import WakeOnDataPacer

PERIOD = 0.2  # s: long, so that the assertions hold with a wide margin on a loaded machine


class _Poller(LeafSystem):
    """Drains a non-blocking UDP socket 10 % of a period before each tick, like the
    hardware scenarios' DvrkSocketMtm, and records (wall time, sim time) of each read."""

    def __init__(self, sock):
        super().__init__()
        self.sock, self.reads, self.ticks = sock, [], []
        self.DeclarePeriodicUnrestrictedUpdateEvent(PERIOD, 0.9 * PERIOD, self._poll)
        self.DeclarePeriodicUnrestrictedUpdateEvent(PERIOD, 0.0, self._tick)

    def _poll(self, context, state):
        try:
            self.sock.recv(64)
        except BlockingIOError:
            return EventStatus.DidNothing()
        self.reads.append((time.perf_counter(), context.get_time()))
        return EventStatus.DidNothing()

    def _tick(self, context, state):
        self.ticks.append((time.perf_counter(), context.get_time()))
        return EventStatus.DidNothing()


@pytest.fixture
def receiver():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    yield sock
    sock.close()


def _paced(receiver):
    poller = _Poller(receiver)
    simulator = Simulator(poller)
    simulator.Initialize()
    return poller, WakeOnDataPacer(simulator, sockets=[receiver], period=PERIOD)


def test_without_data_ticks_keep_the_wall_clock(receiver):
    poller, pacer = _paced(receiver)
    start = time.perf_counter()
    pacer.advance_to(5 * PERIOD)
    assert time.perf_counter() - start >= 4 * PERIOD  # never more than a period ahead
    assert pacer.early_ticks == 0
    for wall, sim in poller.ticks[1:]:
        # Each control tick runs no earlier than its due time (start + t + 5 % of a period).
        assert wall - start >= sim + 0.05 * PERIOD - 0.01


def test_a_datagram_releases_its_tick_at_once(receiver):
    poller, pacer = _paced(receiver)
    start = time.perf_counter()
    pacer.advance_to(1.05 * PERIOD)  # just after the tick at 1 period
    send_at = start + 1.3 * PERIOD  # 0.3 period into the window of the tick at 2 periods
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send():
        time.sleep(max(0.0, send_at - time.perf_counter()))
        sender.sendto(b"x", receiver.getsockname())

    thread = threading.Thread(target=send)
    thread.start()
    pacer.advance_to(3.05 * PERIOD)
    thread.join()
    sender.close()
    assert pacer.early_ticks == 1
    ((wall, sim),) = poller.reads
    assert sim == pytest.approx(1.9 * PERIOD)  # the poll before the tick at 2 periods
    # Read right away, not at the tick's due time (start + 2.05 periods).
    assert wall < start + 1.3 * PERIOD + 0.5 * PERIOD
    tick_wall = dict((round(s / PERIOD), w) for w, s in poller.ticks)[2]
    assert tick_wall < start + 2.0 * PERIOD  # the control tick ran early with it
