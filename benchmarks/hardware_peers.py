"""Helper processes for benchmarks/hardware.py (no Drake import: they start fast).

`sender_main` plays the dVRK (UDP datagrams at a fixed rate); `peer_main` plays the SPRK's
serial port (a pty whose master side is time-stamped). Both report through queues.
"""

import os
import select
import socket
import time
import tty

import numpy as np

from dwellcam.analysis.dvrk_stream import make_button_datagram, make_pose_datagram


def sender_main(address, rate_hz, duration, step_period, step_m, ramp_speed, out):
    """Streams datagrams; reports the send time of each step's first datagram. With
    ``ramp_speed`` (m/s) > 0 the x translation is a triangle wave of that speed and
    amplitude ``step_m`` instead of steps."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    R = np.eye(3)
    base = np.array([-0.5 * step_m, 0.0, 0.0])
    t0 = time.monotonic()
    # A few poses, then the pedal press, then the stepping stream.
    for k in range(20):
        sock.sendto(make_pose_datagram(R, base, 1000.0 + k / rate_hz), address)
        time.sleep(1.0 / rate_hz)
    sock.sendto(make_button_datagram("PRESSED", 1000.5), address)
    time.sleep(0.05)
    period = 1.0 / rate_hz
    start = time.monotonic()
    steps = []
    k = 0
    last_level = -1
    while True:
        target = start + k * period
        now = time.monotonic()
        if target - now > 0:
            time.sleep(target - now)
        now = time.monotonic()
        if now - start >= duration:
            break
        if ramp_speed > 0:
            phase = ((now - start) * ramp_speed / step_m) % 2.0
            level = 0
            p = base + np.array([step_m * (phase if phase < 1 else 2 - phase), 0.0, 0.0])
        else:
            level = int((now - start) // step_period) % 2
            p = base + np.array([level * step_m, 0.0, 0.0])
        sock.sendto(make_pose_datagram(R, p, 1001.0 + k * period), address)
        if level != last_level:
            steps.append(time.monotonic())
            last_level = level
        k += 1
    out.put({"steps": steps, "datagrams": k, "t0": t0, "start": start, "end": time.monotonic()})
    sock.close()


def peer_main(path_out, stop, out):
    """Opens a pty, publishes the slave path, time-stamps every read until told to stop."""
    master, slave = os.openpty()
    tty.setraw(slave)
    path_out.put(os.ttyname(slave))
    chunks = []
    while not stop.is_set():
        ready, _, _ = select.select([master], [], [], 0.01)
        if ready:
            try:
                data = os.read(master, 4096)
            except OSError:
                time.sleep(0.001)
                continue
            chunks.append((time.monotonic(), data))
    out.put(chunks)
    os.close(master)
    os.close(slave)
