"""End-to-end latency of the hardware path: dVRK datagram in, SPRK firmware frame out.

Setup (all on this machine): a sender process streams sawSocketStreamer ``measured_cp``
datagrams over UDP 127.0.0.1 at the input rate (100 Hz, the streamer's default, and 1 kHz,
dVRK teleoperation's rate), after one pedal PRESSED event. The MTM pose alternates between
two positions ``step_m`` apart every ``step_period``; in between the same pose keeps
streaming with fresh timestamps. The Diagram is

    DvrkSocketMtm -> chain -> SprkFirmwareSerial -> pseudo-terminal

run by a real-time Simulator; a peer process reads the pty master and time-stamps every
frame (CLOCK_MONOTONIC, shared by the processes). The latency of a step is the time from
sending its first datagram (loopback delivery is immediate) to the first frame on the wire
that differs from the frame before it. A step whose change never reaches the wire before
the next step is a missed frame.

``chain(builder, mtm) -> OutputPort`` builds whatever sits between the MTM source and the
platform driver and returns the port carrying ``X_BP_commanded``; the default
`passthrough_chain` maps the MTM translation one to one onto the platform's offset from
home. The lead's real chain (CameraClutch -> WorkspaceGuard) plugs in here; with a scaled
clutch choose ``step_m`` so that a step still changes the 0.01 in frame.

Baseline in the same run: the same sender and peer with a plain Python loop instead of the
Diagram (poll the socket every 1 ms, parse, quantise, rate-limit, write). The ratio
``diagram / direct`` isolates what Drake's Simulator and the systems cost.
"""

import math
import multiprocessing
import socket
import time
from collections.abc import Callable

import numpy as np
import serial
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from dwellcam.analysis.dvrk_stream import MtmStreamFilter
from dwellcam.analysis.kinematics import StewartGeometry
from dwellcam.analysis.sprk_firmware import FrameScheduler, quantise_offsets
from dwellcam.benchmarks import hardware_peers
from dwellcam.systems.dvrk_socket_mtm import DvrkSocketMtm, DvrkSocketMtmConfig
from dwellcam.systems.sprk_firmware_serial import SprkFirmwareSerial, SprkFirmwareSerialConfig

_MP = multiprocessing.get_context("spawn")


# ------------------------------------------------------------------------- the chain


class _PassThrough(LeafSystem):
    """X_BP_commanded = home + the MTM translation (a stand-in for clutch and guard)."""

    def __init__(self, home_height: float):
        super().__init__()
        self._home = np.array([0.0, 0.0, home_height])
        self._input = self.DeclareAbstractInputPort("X_MwM", AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort(
            "X_BP_commanded", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context, output):
        X_MwM = self._input.Eval(context)
        output.set_value(RigidTransform(self._home + X_MwM.translation()))


def passthrough_chain(builder: DiagramBuilder, mtm: DvrkSocketMtm) -> OutputPort:
    """The default chain: MTM translation -> platform offset, one to one."""
    passthrough = builder.AddSystem(_PassThrough(StewartGeometry.sprk().home_height))
    builder.Connect(mtm.GetOutputPort("X_MwM"), passthrough.get_input_port())
    return passthrough.get_output_port()


# ---------------------------------------------------------------- helper processes


def _frames(chunks) -> list[tuple[float, bytes]]:
    frames, tail = [], b""
    for t, data in chunks:
        stream = tail + data
        i = 0
        while i < len(stream):
            if stream[i : i + 1] == b"h":
                frames.append((t, b"h"))
                i += 1
            elif stream[i : i + 1] == b"a" and len(stream) - i >= 13:
                frames.append((t, stream[i : i + 13]))
                i += 13
            else:
                break
        tail = stream[i:]
    return frames


def _step_latencies(steps, frames, step_period):
    """Per step: time to the first frame that differs from its predecessor."""
    pose_frames = [(t, f) for t, f in frames if f != b"h"]
    changes = [
        t for (t, f), (_, g) in zip(pose_frames[1:], pose_frames[:-1], strict=False) if f != g
    ]
    latencies, missed = [], 0
    j = 0
    for step_time in steps[1:]:  # the first "step" is the stream's start
        while j < len(changes) and changes[j] < step_time:
            j += 1
        if j < len(changes) and changes[j] - step_time < step_period:
            latencies.append(changes[j] - step_time)
            j += 1
        else:
            missed += 1
    return np.array(latencies), missed


# ------------------------------------------------------------------------- the runs


def _start_helpers():
    path_queue, chunk_queue, stop = _MP.Queue(), _MP.Queue(), _MP.Event()
    peer = _MP.Process(
        target=hardware_peers.peer_main, args=(path_queue, stop, chunk_queue), daemon=True
    )
    peer.start()
    return peer, path_queue.get(timeout=20), chunk_queue, stop


def _run_sender(address, rate_hz, duration, step_period, step_m, ramp_speed=0.0):
    out = _MP.Queue()
    sender = _MP.Process(
        target=hardware_peers.sender_main,
        args=(address, rate_hz, duration, step_period, step_m, ramp_speed, out),
        daemon=True,
    )
    sender.start()
    return sender, out


def _diagram_run(chain, rate_hz, duration, step_period, step_m, ramp_speed=0.0):
    peer, path, chunks_out, stop = _start_helpers()
    builder = DiagramBuilder()
    mtm = builder.AddSystem(DvrkSocketMtm(config=DvrkSocketMtmConfig(pose_address="127.0.0.1:0")))
    command = chain(builder, mtm)
    driver = builder.AddSystem(
        SprkFirmwareSerial(config=SprkFirmwareSerialConfig(port=path, keepalive_period=0.0))
    )
    builder.Connect(command, driver.GetInputPort("X_BP_commanded"))
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    simulator.Initialize()
    sender, sent_out = _run_sender(
        mtm.pose_address, rate_hz, duration, step_period, step_m, ramp_speed
    )
    wall = time.monotonic()
    while sender.is_alive() or sent_out.empty():
        simulator.AdvanceTo(simulator.get_context().get_time() + 0.05)
        if time.monotonic() - wall > duration + 10:
            break
    simulator.AdvanceTo(simulator.get_context().get_time() + 0.1)
    sent = sent_out.get(timeout=10)
    sender.join(timeout=5)
    context = driver.GetMyContextFromRoot(simulator.get_context())
    status = driver.GetOutputPort("status").Eval(context)
    mtm_status = mtm.GetOutputPort("status").Eval(mtm.GetMyContextFromRoot(simulator.get_context()))
    driver.close()
    mtm.close()
    time.sleep(0.05)
    stop.set()
    chunks = chunks_out.get(timeout=10)
    peer.join(timeout=5)
    realtime = simulator.get_actual_realtime_rate()
    return sent, _frames(chunks), status, mtm_status, realtime


def _direct_run(rate_hz, duration, step_period, step_m):
    """The same path without Drake: a 1 ms polling loop around the same analysis code."""
    peer, path, chunks_out, stop = _start_helpers()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    port = serial.serial_for_url(path, baudrate=57600, timeout=0, write_timeout=0.05)
    port.write(b"h")
    stream_filter = MtmStreamFilter()
    scheduler = FrameScheduler(max_rate_hz=100.0, keepalive_period=0.0)
    scheduler.sent(time.monotonic(), b"h")
    sender, sent_out = _run_sender(sock.getsockname(), rate_hz, duration, step_period, step_m)
    while sender.is_alive() or sent_out.empty():
        while True:
            try:
                data = sock.recv(65537)
            except BlockingIOError:
                break
            stream_filter.feed(time.monotonic(), data)
        now = time.monotonic()
        stream_filter.advance(now)
        p = stream_filter.output.p_MwM
        frame = quantise_offsets([p[0], p[1], p[2], 0.0, 0.0, 0.0]).command.frame()
        if scheduler.decide(now, frame):
            port.write(frame)
            scheduler.sent(now, frame)
        time.sleep(0.001)
    sent = sent_out.get(timeout=10)
    sender.join(timeout=5)
    port.close()
    sock.close()
    time.sleep(0.05)
    stop.set()
    chunks = chunks_out.get(timeout=10)
    peer.join(timeout=5)
    return sent, _frames(chunks)


def _summary(latencies: np.ndarray) -> dict:
    if latencies.size == 0:
        return {"p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    return {
        "p50_ms": float(np.percentile(latencies, 50) * 1e3),
        "p99_ms": float(np.percentile(latencies, 99) * 1e3),
        "max_ms": float(latencies.max() * 1e3),
    }


def run(
    *,
    rates_hz: tuple[float, ...] = (100.0, 1000.0),
    duration: float = 3.0,
    step_period: float = 0.05,
    step_m: float = 0.005,
    ramp_speed: float = 0.05,
    chain: Callable[[DiagramBuilder, DvrkSocketMtm], OutputPort] = passthrough_chain,
    baseline: bool = True,
) -> dict:
    """Latency figures per input rate (see the module docstring for the method).

    Returns a dict keyed by input rate (Hz) with, for the Diagram: datagrams sent, steps,
    frames on the wire, latency p50/p99/max (ms), missed steps, realtime rate reached,
    rejected datagrams; and, when ``baseline``, the direct loop's latencies and the ratios
    diagram/direct of p50 and p99. A second run per rate streams a triangle wave at
    ``ramp_speed`` (m/s, amplitude ``step_m``; with the pass-through chain 0.05 m/s moves
    the frame by 0.02 in per 10 ms) and reports the sustained frame rate against the
    100 Hz cap and the 10 ms slots without a frame (``ramp_missed_slots``); 0 disables it.
    """
    results: dict = {"duration_s": duration, "step_period_s": step_period, "step_m": step_m}
    for rate in rates_hz:
        sent, frames, status, mtm_status, realtime = _diagram_run(
            chain, rate, duration, step_period, step_m
        )
        latencies, missed = _step_latencies(sent["steps"], frames, step_period)
        figures = {
            "datagrams_sent": sent["datagrams"],
            "poses_accepted": mtm_status.poses_accepted,
            "datagrams_rejected": mtm_status.total_rejected,
            "steps": len(sent["steps"]) - 1,
            "frames_on_wire": len(frames),
            "frames_written": status.frames_written,
            "missed_frames": missed,
            "realtime_rate": realtime,
            **{f"latency_{k}": v for k, v in _summary(latencies).items()},
        }
        if baseline:
            sent_direct, frames_direct = _direct_run(rate, duration, step_period, step_m)
            direct, direct_missed = _step_latencies(
                sent_direct["steps"], frames_direct, step_period
            )
            summary = _summary(direct)
            figures.update({f"direct_latency_{k}": v for k, v in summary.items()})
            figures["direct_missed_frames"] = direct_missed
            figures["ratio_p50_diagram_vs_direct"] = figures["latency_p50_ms"] / summary["p50_ms"]
            figures["ratio_p99_diagram_vs_direct"] = figures["latency_p99_ms"] / summary["p99_ms"]
        if ramp_speed > 0:
            sent, frames, _, _, _ = _diagram_run(
                chain, rate, duration, step_period, step_m, ramp_speed
            )
            window = [t for t, f in frames if f != b"h" and sent["start"] <= t <= sent["end"]]
            span = sent["end"] - sent["start"]
            figures["ramp_frames_per_s"] = len(window) / span
            figures["ramp_missed_slots"] = max(0, int(span * 100.0) - len(window))
            if len(window) > 2:
                gaps = np.diff(window) * 1e3
                figures["ramp_frame_interval_p50_ms"] = float(np.percentile(gaps, 50))
                figures["ramp_frame_interval_p99_ms"] = float(np.percentile(gaps, 99))
        results[int(rate)] = figures
    return results


if __name__ == "__main__":  # pragma: no cover - manual use
    import json

    print(json.dumps(run(), indent=2))
