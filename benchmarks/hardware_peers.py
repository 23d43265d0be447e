"""Helper processes for benchmarks/hardware.py (no Drake import: they start fast).

`sender_main` plays `dwellcam dvrk-bridge` on the dVRK computer (its datagrams at a fixed
rate, each with the camera pedal's level: released, then pressed); `peer_main` plays the
SPRK's serial port (a pty whose master side is read and time-stamped as soon as bytes
arrive). Both report through queues. Times are time.monotonic() (CLOCK_MONOTONIC, shared by
the processes of one machine).
"""

import math
import socket
import time

import numpy as np

from dwellcam.analysis.testing.dvrk_socket_datagrams import make_bridge_datagram
from dwellcam.analysis.testing.pty_device import PtyDevice

QUIET = 0.2
"""s without a read before the peer stops reading."""


def master_path(kind: str, params: dict, t: float) -> tuple[np.ndarray, int]:
    """The master translation (m, in Mw) at t s after the stimulus starts, and a level that
    changes exactly when the stimulus steps ("steps": 0/1; "circle": always 0).

    params: "p0" (3,) master position at the press; "R_MwSw" (3, 3) the inverse of the
    clutch's platform-from-master rotation; "scale"; and for "steps": "low", "high" (3,)
    platform offsets (m) and "step_period" (s); for "circle": "radius" (m) and "speed"
    (m/s) of the platform's circle about home.
    """
    p0, R_MwSw, scale = (np.asarray(params[k], dtype=float) for k in ("p0", "R_MwSw", "scale"))
    if kind == "steps":
        level = int(t // params["step_period"]) % 2
        offset = np.asarray(params["high" if level else "low"], dtype=float)
    elif kind == "circle":
        level = 0
        w = params["speed"] / params["radius"]
        offset = params["radius"] * np.array([math.cos(w * t), math.sin(w * t), 0.0])
    else:
        raise ValueError(f"unknown stimulus {kind!r}")
    return p0 + R_MwSw @ offset / scale, level


def sender_main(pose_address, rate_hz, kind, params, duration, out):
    """Streams bridge datagrams at rate_hz: 20 at rest with the pedal released, the press (a
    pedal-only datagram, as the bridge sends at a pedal change), 50 ms of rest pressed, then
    `kind`'s motion for `duration` s. Reports the send time (before sendto) of the first
    datagram of every level change, the number of datagrams, and the stimulus's start and
    end."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    R = np.eye(3)
    period = 1.0 / rate_hz
    p0 = np.asarray(params["p0"], dtype=float)
    seq, stamp = 0, 1000.0

    def send(p, pedal: bool) -> float:
        """Sends the next datagram (p None: pedal-only); the time just before sendto."""
        nonlocal seq
        data = make_bridge_datagram(
            None if p is None else R, p0 if p is None else p, seq=seq, sent=stamp, pedal=pedal
        )
        seq += 1
        sent = time.monotonic()
        sock.sendto(data, pose_address)
        return sent

    for _ in range(20):
        stamp += period
        send(p0, False)
        time.sleep(period)
    send(None, True)
    rest_end = time.monotonic() + 0.05
    while time.monotonic() < rest_end:
        stamp += period
        send(p0, True)
        time.sleep(period)
    start = time.monotonic()
    steps: list[float] = []
    last_level = None
    k = 0
    rng = np.random.default_rng(params.get("seed", 0))
    while True:
        target = start + k * period
        now = time.monotonic()
        if target > now:
            time.sleep(target - now)
        now = time.monotonic()
        if now - start >= duration:
            break
        p, level = master_path(kind, params, now - start)
        if level != last_level and last_level is not None:
            # A step goes out at a random phase of the receiver's 1 ms poll grid (a stream
            # of fixed phase would give every step the same wait for the next poll).
            time.sleep(rng.uniform(0.0, 0.001))
        stamp += period
        sent = send(p, True)
        if level != last_level:
            steps.append(sent)
            last_level = level
        k += 1
    out.put({"steps": steps, "datagrams": k, "start": start, "end": time.monotonic()})
    sock.close()


def peer_main(path_out, stop, out):
    """Opens a pty, publishes the slave's path, time-stamps every read until told to stop;
    reports [(time, bytes), ...]."""
    chunks = []
    device = PtyDevice(lambda now, data: chunks.append((now, data)), name="bench-peer")
    path_out.put(device.start().device_path)
    stop.wait()
    # Until the pty has been quiet for QUIET s: on a loaded machine the last writes (the home
    # frame on exit) can still be on their way to this process's reader.
    while time.monotonic() - (chunks[-1][0] if chunks else -math.inf) < QUIET:
        time.sleep(QUIET / 4)
    device.close()
    out.put(chunks)
