"""`dwellcam bench hardware`: dVRK datagram in -> SPRK firmware frame out, through the real
teleoperation Diagram, on this machine (loopback UDP and a pseudo-terminal).

The Diagram is exactly what `dwellcam teleop --scenario models/scenarios/hardware_firmware.yaml`
runs (`run_teleop`, real-time rate 1.0, no Meshcat), with the scenario's UDP addresses moved
to 127.0.0.1 and its serial port to a pty, without the camera (not on this path) and with a
longer watchdog (`WATCHDOG`, off the measured path):

    DvrkSocketMtm -> CameraClutch -> WorkspaceGuard -> SprkFirmwareSerial -> pty

A sender process plays `dwellcam dvrk-bridge` (its datagrams, analysis/hardware/mtm_datagram.py:
one per pose at the input rate, each with the camera pedal's level, released and then
pressed); a peer process reads the pty's master side and time-stamps every read
(CLOCK_MONOTONIC, shared by the processes).

Latency (the figure with the < 2 ms goal). The master rests, then steps, every
``step_period``, between two poses whose platform targets lie just past a 0.01 in
quantisation boundary on either side (0.02 mm beyond it, with the clutch's scale and
180 deg turn applied), so the WorkspaceGuard's first speed-limited step already changes the
frame: the frame can reflect the step as soon as the datagram is polled. Between steps the
platform comes to rest, so the driver's rate limiter (``max_rate_hz``, 300 Hz in the
scenario) has a slot free when a step comes (keep-alives do not take slots). Each step's
datagram leaves at a random phase (uniform over 1 ms) of the Diagram's 1 ms poll grid, as
streams of different sessions would. The latency of
a step is

    (time the driver's write() of the first frame that differs from the frame before it
     returned, in the Diagram's process)
  - (time the sender called sendto for the step's first datagram),

i.e. from the arrival of the newest datagram the frame reflects (loopback delivers within
tens of microseconds) to the frame handed to the serial port; it includes waking for the
socket poll (`run_teleop` paces with diagrams/pacing.py's WakeOnDataPacer, which releases
the next control tick when a datagram arrives instead of sleeping until it is due), Drake's
Simulator, the clutch, guard and driver and the write. ``wire_latency_*`` measures to when
the peer process read the frame from the pty instead (adds the pty and the peer's own
wake-up). On the real link the 13 bytes then take
13 x 10 bits / 57600 baud = 2.26 ms to cross the wire, which no software figure includes.
A step whose change is not written before the next step is counted in
``latency_missed_steps``.

Missed frames (goal 0). The scenario's driver streams the frame continuously: changes at
most ``max_rate_hz`` = 300 per second, and the last frame again ``keepalive_period`` = 3 ms
after any write (the driver's keep-alive thread), so a frame is due in every slot of
P = 1 / 300 s = 3.33 ms. For ``sustained_duration`` (60 s by default) at 1 kHz input the
platform target runs round a circle about home (radius 8 mm, 0.049 m/s: just below the
guard's speed limit; a new 0.01 in code on some axis about every 5 ms), so the stream mixes
changes and keep-alives. ``missed_frames_sustained_1khz`` counts the slots without a frame:
over the pose frames written (the driver's write() returned) between 0.5 s after the
stimulus starts and its end, every gap between consecutive frames counts round(gap / P) - 1,
i.e. a gap of 1.5 P = 5.0 ms or more counts 1, of 2.5 P = 8.3 ms or more 2, and so on. Any
slot counts, a late keep-alive as much as a late change (the firmware would hold its last
pose through it, but the goal is 0). ``sustained_frame_interval_*`` are the gaps' p50 / min
/ max. ``sustained_gc_*`` are the Python garbage collector's passes in the Diagram's process
during the stimulus (all generations; the full ones; the longest pause), to tell its stalls
from the machine's. When this process may use SCHED_FIFO, the run is repeated with the
driver's ``realtime_priority`` 50 (``*_fifo``: informative, the shipped scenario keeps 0).

The machine's own scheduling noise is measured in the same run
(``machine_sleep_1ms_overshoot_p99_ms``: how late a 1 ms sleep wakes, p99) with the load
average: on shared cores the tails of every figure are the machine's.

The direct Dynamixel path (hardware_dynamixel.yaml: our IK and six XL-320s, the servos a
`ProcessServoPeer` in its own process, standing at home) is measured the same way:
``dynamixel_latency_*`` from the step's sendto to the first sync write of changed goals as
the peer received it (so it includes the driver's bus thread, whose cycle is the scenario's
10 ms ``period``, and the pty), ``dynamixel_missed_cycles_sustained`` the bus cycles without
a sync write over the circle (`missed_slots` with the bus period: a gap of 15 ms or more
counts 1), and
``dynamixel_goals_outside_box`` the goals whose FK lies outside the guard's box (+ 0.3 mm of
tick quantisation).

Baseline in the same run: the same processes with a plain Python loop instead of the
Diagram (poll the socket every 1 ms, the same stream filter, packed clutch, guard logic,
quantisation and frame scheduler from analysis/, write); the ratios diagram / direct isolate
what Drake's Simulator, the systems and the real-time pacing cost (below 1 when waking on
data saves more than the Diagram costs: the plain loop waits for its next 1 ms poll).
"""

import gc
import math
import multiprocessing
import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import serial

from dwellcam.analysis.control.clutch import PackedClutch
from dwellcam.analysis.control.guard import WorkspaceGuardLogic
from dwellcam.analysis.hardware.dvrk_socket import MtmStreamFilter
from dwellcam.analysis.hardware.sprk_firmware import (
    HOME_FRAME,
    TRANSLATION_STEP_IN,
    FrameScheduler,
    decode_frame,
    quantise_offsets,
    split_frames,
)
from dwellcam.analysis.platform.kinematics import INCH, StewartGeometry
from dwellcam.benchmarks import hardware_peers

GOALS = {
    "latency_p99_ms_100hz": "< 2",
    "latency_p99_ms_1khz": "< 2",
    "missed_frames_sustained_1khz": "0 (over 60 s)",
    "sustained_frames_outside_box": "0",
    "dynamixel_goals_outside_box": "0",
}

SCENARIO = "scenarios/hardware_firmware.yaml"
DYNAMIXEL_SCENARIO = "scenarios/hardware_dynamixel.yaml"
_MP = multiprocessing.get_context("spawn")
_CODE_M = TRANSLATION_STEP_IN * INCH
"""m per translation code (0.01 in)."""


WATCHDOG = 1.0
"""s: the bench's dVRK watchdog and pedal timeout (the scenario ships 50 ms). The sender is a
Python process on a shared machine: a stall of it longer than these (hundreds of ms at a load
average of 10 on 2 cores) would trip the watchdog and end the run's motion (no operator
re-presses the pedal). Neither is on the measured path."""


def loopback_scenario(pty_path: str, scenario_file: Path | None = None):
    """The shipped hardware scenario with its ports on 127.0.0.1 (ephemeral) and the pty,
    no camera and no Meshcat, and a longer watchdog (`WATCHDOG`)."""
    from dwellcam.diagrams.scenario import load_scenario
    from dwellcam.models import model_path

    scenario = load_scenario(scenario_file or model_path(SCENARIO))
    scenario.mtm.watchdog_timeout = scenario.mtm.pedal_timeout = WATCHDOG
    scenario.mtm.pose_address = "127.0.0.1:0"
    scenario.mtm.sender_hosts = ["127.0.0.1"]
    scenario.platform.port = pty_path
    if hasattr(scenario.platform, "write_timeout"):
        # A pty has no baud rate to drain it: when the peer process is starved (a loaded
        # machine) its 4 KB fill in about a second of the 300 Hz stream and a write times out
        # part-written, which would end the run. A real adapter drains 5760 bytes/s.
        scenario.platform.write_timeout = 5.0
    scenario.camera = None
    scenario.visualization.enable_meshcat_creation = False
    return scenario


def stimulus_params(scenario, kind: str, *, step_period: float = 0.06) -> dict:
    """The sender's parameters (see hardware_peers.master_path) for the scenario's clutch."""
    clutch = scenario.clutch
    params = {
        "p0": [0.1, -0.05, 0.02],
        "R_MwSw": clutch.R_SwMw.T.tolist(),
        "scale": clutch.scale,
    }
    if kind == "steps":
        # Just past the boundaries between codes 50|51 and 54|55 (x), on opposite sides.
        params["low"] = [0.5 * _CODE_M - 2e-5, 0.0, 0.0]
        params["high"] = [4.5 * _CODE_M + 2e-5, 0.0, 0.0]
        params["step_period"] = step_period
    else:
        params["radius"] = 0.008
        params["speed"] = 0.049
    return params


# ---------------------------------------------------------------- helper processes


def _start_peer():
    path_queue, chunk_queue, stop = _MP.Queue(), _MP.Queue(), _MP.Event()
    peer = _MP.Process(
        target=hardware_peers.peer_main, args=(path_queue, stop, chunk_queue), daemon=True
    )
    peer.start()
    return peer, path_queue.get(timeout=30), chunk_queue, stop


def _stop_peer(peer, chunk_queue, stop):
    time.sleep(0.05)
    stop.set()
    chunks = chunk_queue.get(timeout=30)
    peer.join(timeout=10)
    return chunks


def _sender_entry(address_queue, rate_hz, kind, params, duration, out):
    pose_address = address_queue.get(timeout=60)
    hardware_peers.sender_main(pose_address, rate_hz, kind, params, duration, out)


def _start_sender(rate_hz, kind, params, duration):
    """Starts the sender process at once (its imports take a while); it begins streaming
    when the address is put into the returned queue."""
    address_queue, out = _MP.Queue(), _MP.Queue()
    process = _MP.Process(
        target=_sender_entry,
        args=(address_queue, rate_hz, kind, params, duration, out),
        daemon=True,
    )
    process.start()
    return process, address_queue, out


def _frames(chunks) -> list[tuple[float, bytes]]:
    """(read time, frame) for every whole frame on the wire."""
    frames, tail = [], b""
    for t, data in chunks:
        complete, tail = split_frames(tail + data)
        frames.extend((t, frame) for frame in complete)
    return frames


class _WriteRecorder:
    """Records every serial write of this process: (time.monotonic() when write() returned,
    bytes), by wrapping pyserial's serial_for_url for the duration of a run."""

    def __init__(self):
        self.writes: list[tuple[float, bytes]] = []
        self._original = None

    def __enter__(self) -> "_WriteRecorder":
        self._original = serial.serial_for_url
        original, writes = self._original, self.writes

        def recording(*args, **kwargs):
            port = original(*args, **kwargs)
            write = port.write

            def timed_write(data):
                written = write(data)
                writes.append((time.monotonic(), bytes(data)))
                return written

            port.write = timed_write
            return port

        serial.serial_for_url = recording
        return self

    def __exit__(self, *exc) -> None:
        serial.serial_for_url = self._original


def _stream_time(rate_hz: float, duration: float) -> float:
    """s the sender streams: 20 poses at rest, a press, 50 ms of rest, the stimulus."""
    return 20.0 / rate_hz + 0.05 + duration


# ------------------------------------------------------------------------ the runs


class _GcPauses:
    """The garbage collector's passes while active: (start, seconds, generation)."""

    def __init__(self):
        self.passes: list[tuple[float, float, int]] = []
        self._start = 0.0

    def _callback(self, phase, info) -> None:
        now = time.monotonic()
        if phase == "start":
            self._start = now
        else:
            self.passes.append((self._start, now - self._start, info["generation"]))

    def __enter__(self) -> "_GcPauses":
        gc.callbacks.append(self._callback)
        return self

    def __exit__(self, *exc) -> None:
        gc.callbacks.remove(self._callback)


def _diagram_run(rate_hz, kind, duration, *, step_period=0.06, realtime_priority=0) -> dict:
    """One run of `run_teleop` against the sender and the pty peer."""
    from dwellcam.diagrams.station_run import run_teleop

    peer, path, chunk_queue, stop = _start_peer()
    scenario = loopback_scenario(path)
    scenario.platform.realtime_priority = realtime_priority
    params = stimulus_params(scenario, kind, step_period=step_period)
    sender, address_queue, sent_queue = _start_sender(rate_hz, kind, params, duration)

    def go(station, _diagram):
        mtm = station.diagram.GetSubsystemByName("mtm")
        address_queue.put(mtm.pose_address)

    cpu = time.process_time()
    with _WriteRecorder() as recorder, _GcPauses() as gc_pauses:
        result = run_teleop(
            scenario,
            meshcat=None,
            duration=_stream_time(rate_hz, duration) + 2.0,  # the sender's start-up, slack
            on_station=go,
        )
    cpu = time.process_time() - cpu
    sent = sent_queue.get(timeout=30)
    sender.join(timeout=10)
    chunks = _stop_peer(peer, chunk_queue, stop)
    wire = _frames(chunks)
    read, written = [f for _, f in wire], [f for _, f in recorder.writes]
    if read != written:
        pairs = enumerate(zip(read, written, strict=False))
        first = next((i for i, (a, b) in pairs if a != b), None)
        raise RuntimeError(
            f"hardware bench: the pty peer read {len(read)} frames, the driver wrote "
            f"{len(written)}; first difference at frame {first}"
        )
    return {
        "sent": sent,
        "frames": recorder.writes,
        "wire": wire,
        "realtime_rate": result.simulated_time / result.wall_time,
        "cpu_fraction": cpu / result.wall_time,
        "scenario": scenario,
        "gc": gc_pauses.passes,
    }


def _dynamixel_run(rate_hz, kind, duration, *, step_period=0.06) -> dict:
    """One run of `run_teleop` on hardware_dynamixel.yaml against the sender and six
    XL-320s in their own process (standing at home)."""
    from dwellcam.analysis.hardware.dynamixel import XL320
    from dwellcam.analysis.platform.kinematics import inverse_kinematics
    from dwellcam.analysis.platform.servo_ticks import angles_to_ticks
    from dwellcam.analysis.testing.dynamixel_peer import ProcessServoPeer
    from dwellcam.diagrams.station_run import run_teleop
    from dwellcam.models import model_path

    geometry = StewartGeometry.sprk()
    home = inverse_kinematics(geometry, *geometry.home_pose).angles
    ticks = angles_to_ticks(XL320.ticks, home, geometry.mirrored).tolist()
    with ProcessServoPeer(XL320, time_constant=0.05, initial_ticks=ticks) as peer:
        scenario = loopback_scenario(peer.device_path, model_path(DYNAMIXEL_SCENARIO))
        params = stimulus_params(scenario, kind, step_period=step_period)
        sender, address_queue, sent_queue = _start_sender(rate_hz, kind, params, duration)

        def go(station, _diagram):
            address_queue.put(station.diagram.GetSubsystemByName("mtm").pose_address)

        result = run_teleop(
            scenario, meshcat=None, duration=_stream_time(rate_hz, duration) + 2.0,
            on_station=go,
        )  # fmt: skip
        sent = sent_queue.get(timeout=30)
        sender.join(timeout=10)
        goals = peer.call("timed_goals")
    return {
        "sent": sent,
        "goals": goals,
        "realtime_rate": result.simulated_time / result.wall_time,
        "scenario": scenario,
        "geometry": geometry,
    }


def goal_changes(goals) -> list[tuple[float, bytes]]:
    """The goal writes as (time, a token that changes when the goals do), for
    `step_latencies`."""
    return [(t, bytes(str(g), "ascii")) for t, g in goals]


def goals_outside_box(goals, half_range, geometry) -> int:
    """Goal writes whose FK (XL-320 ticks) lies outside the guard's box (+ 0.3 mm)."""
    from dwellcam.analysis.hardware.dynamixel import XL320
    from dwellcam.analysis.platform.kinematics import forward_kinematics
    from dwellcam.analysis.platform.servo_ticks import ticks_to_angles

    high = np.asarray(half_range[:3]) + 3e-4
    p_home = geometry.home_pose[1]
    X = np.eye(4)
    X[:3, 3] = p_home
    bad = 0
    for ticks in {g for _, g in goals}:
        angles = ticks_to_angles(XL320.ticks, ticks, geometry.mirrored)
        offset = forward_kinematics(geometry, angles, X).p_BP - p_home
        bad += int(np.any(np.abs(offset) > high))
    return bad


def _direct_run(rate_hz, kind, duration, *, step_period=0.06) -> dict:
    """The same chain without Drake: a 1 ms loop around the same analysis/ code."""
    peer, path, chunk_queue, stop = _start_peer()
    scenario = loopback_scenario(path)
    params = stimulus_params(scenario, kind, step_period=step_period)
    sender, address_queue, sent_queue = _start_sender(rate_hz, kind, params, duration)
    geometry = StewartGeometry.sprk()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    port = serial.serial_for_url(path, baudrate=57600, timeout=0, write_timeout=0.05)
    port.write(HOME_FRAME)
    stream_filter = MtmStreamFilter(scenario.mtm.stream_config())
    clutch = PackedClutch(scenario.clutch)
    clutch_state = clutch.initial_vector()
    guard = WorkspaceGuardLogic(geometry=geometry, config=scenario.guard)
    guard_state = np.zeros(6)
    scheduler = FrameScheduler(max_rate_hz=scenario.platform.max_rate_hz, keepalive_period=0.0)
    scheduler = scheduler.sent(time.monotonic(), HOME_FRAME)
    address_queue.put(sock.getsockname()[:2])
    end = time.monotonic() + _stream_time(rate_hz, duration) + 2.0
    dt = scenario.control_period
    writes: list[tuple[float, bytes]] = []
    tick = time.monotonic()
    while time.monotonic() < end:
        while True:
            try:
                data, (host, _) = sock.recvfrom(65537)
            except BlockingIOError:
                break
            stream_filter.feed(time.monotonic(), data, sender=host)
        now = time.monotonic()
        stream_filter.advance(now)
        out = stream_filter.output
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = out.R_MwM, out.p_MwM
        clutch_state = clutch.step(
            clutch_state, T, pedal_pressed=out.pedal_pressed, valid=out.valid
        )
        guard_state, _ = guard.step(clutch.offsets(clutch_state), guard_state, dt)
        frame = quantise_offsets(guard_state).command.frame()
        if kind := scheduler.decide(now, frame):
            port.write(frame)
            writes.append((time.monotonic(), frame))
            scheduler = scheduler.sent(now, frame, kind)
        tick += dt
        pause = tick - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    port.write(HOME_FRAME)
    port.close()
    sock.close()
    sent = sent_queue.get(timeout=30)
    sender.join(timeout=10)
    chunks = _stop_peer(peer, chunk_queue, stop)
    return {"sent": sent, "frames": writes, "wire": _frames(chunks), "scenario": scenario}


# ---------------------------------------------------------------------- the figures


def step_latencies(steps: list[float], frames, step_period: float) -> tuple[np.ndarray, int]:
    """Per step after the first (the stimulus's start): time to the first pose frame that
    differs from the pose frame before it; and the steps without one within a period."""
    pose = [(t, f) for t, f in frames if f != HOME_FRAME]
    changes = [t for (t, f), (_, g) in zip(pose[1:], pose[:-1], strict=False) if f != g]
    latencies, missed, j = [], 0, 0
    for step_time in steps[1:]:
        while j < len(changes) and changes[j] < step_time:
            j += 1
        if j < len(changes) and changes[j] - step_time < step_period:
            latencies.append(changes[j] - step_time)
            j += 1
        else:
            missed += 1
    return np.array(latencies), missed


def missed_slots(times: np.ndarray, period: float) -> int:
    """Slots of a stream of one frame per `period` without a frame: the sum over the gaps
    between consecutive `times` of round(gap / period) - 1, halves rounded up (a gap of
    1.5 periods or more counts 1, of 2.5 or more 2, ...)."""
    if len(times) < 2:
        return 0
    gaps = np.diff(times)
    return int(np.maximum(np.floor(gaps / period + 0.5) - 1, 0).sum())


def outside_box(frames, half_range) -> int:
    """Pose frames whose decoded offset is outside the guard's box (+ half a code)."""
    high = np.asarray(half_range[:3]) + 0.5 * _CODE_M
    bad = 0
    for _, frame in frames:
        if frame == HOME_FRAME:
            continue
        offset = decode_frame(frame).translation_m
        bad += int(np.any(np.abs(offset) > high + 1e-12))
    return bad


def sleep_overshoot_p99_ms(duration: float = 2.0) -> float:
    """How late this machine wakes a thread from a 1 ms sleep (p99, ms): the scheduling
    noise every figure above includes (shared cores, other load)."""
    late = []
    end = time.monotonic() + duration
    while time.monotonic() < end:
        before = time.monotonic()
        time.sleep(0.001)
        late.append(time.monotonic() - before - 0.001)
    return float(np.percentile(late, 99) * 1e3)


def sustained_figures(run_) -> dict:
    """The stream's figures of a sustained run (see the module docstring)."""
    period = 1.0 / run_["scenario"].platform.max_rate_hz
    sent = run_["sent"]
    start, end = sent["start"] + 0.5, sent["end"]
    times = np.array([t for t, f in run_["frames"] if f != HOME_FRAME and start <= t <= end])
    figures = {
        "sustained_duration_s": float(sent["end"] - sent["start"]),
        "sustained_datagrams": sent["datagrams"],
        "sustained_frames_per_s": len(times) / max(end - start, 1e-9),
        "missed_frames_sustained_1khz": missed_slots(times, period),
    }
    if len(times) > 2:
        gaps = np.diff(times) * 1e3
        figures["sustained_frame_interval_p50_ms"] = float(np.percentile(gaps, 50))
        figures["sustained_frame_interval_min_ms"] = float(gaps.min())
        figures["sustained_frame_interval_max_ms"] = float(gaps.max())
    passes = [(s, d, g) for s, d, g in run_["gc"] if sent["start"] <= s <= end]
    figures["sustained_gc_collections"] = len(passes)
    figures["sustained_gc_full_collections"] = sum(1 for _, _, g in passes if g == 2)
    figures["sustained_gc_pause_max_ms"] = max((d for _, d, _ in passes), default=0.0) * 1e3
    return figures


def fifo_permitted() -> bool:
    """Whether a thread of this process may switch itself to SCHED_FIFO (tried in a
    throwaway thread)."""
    from dwellcam.analysis.hardware.keepalive_writer import request_fifo

    refusal = []
    probe = threading.Thread(target=lambda: refusal.append(request_fifo(1)))
    probe.start()
    probe.join()
    return refusal == [""]


def _percentiles(latencies: np.ndarray, prefix: str, suffix: str) -> dict:
    if latencies.size == 0:
        values = (math.nan, math.nan, math.nan)
    else:
        ms = latencies * 1e3
        values = (float(np.percentile(ms, 50)), float(np.percentile(ms, 99)), float(ms.max()))
    return {
        f"{prefix}{name}_ms_{suffix}": v
        for name, v in zip(("p50", "p99", "max"), values, strict=True)
    }


def run(
    *,
    rates_hz: tuple[float, ...] = (100.0, 1000.0),
    latency_duration: float = 20.0,
    sustained_duration: float = 60.0,
    step_period: float = 0.06,
    baseline: bool = True,
    dynamixel: bool = True,
    fifo: bool = True,
    quick: bool = False,
) -> dict:
    """The figures (see the module docstring). ``quick`` shortens every run to a few seconds
    (for a smoke test; the sustained figure is then not over 60 s)."""
    if quick:
        latency_duration, sustained_duration = min(latency_duration, 3.0), 5.0
    figures: dict = {"load_average_1min_start": os.getloadavg()[0]}
    figures["machine_sleep_1ms_overshoot_p99_ms"] = sleep_overshoot_p99_ms()
    for rate in rates_hz:
        suffix = "1khz" if rate == 1000 else f"{int(rate)}hz"
        run_ = _diagram_run(rate, "steps", latency_duration, step_period=step_period)
        latencies, missed = step_latencies(run_["sent"]["steps"], run_["frames"], step_period)
        figures[f"latency_steps_{suffix}"] = len(run_["sent"]["steps"]) - 1
        figures.update(_percentiles(latencies, "latency_", suffix))
        figures[f"latency_missed_steps_{suffix}"] = missed
        wire, _ = step_latencies(run_["sent"]["steps"], run_["wire"], step_period)
        figures.update(_percentiles(wire, "wire_latency_", suffix))
        figures[f"realtime_rate_{suffix}"] = run_["realtime_rate"]
        figures[f"cpu_fraction_{suffix}"] = run_["cpu_fraction"]
        if baseline:
            direct = _direct_run(rate, "steps", latency_duration, step_period=step_period)
            direct_latencies, _ = step_latencies(
                direct["sent"]["steps"], direct["frames"], step_period
            )
            summary = _percentiles(direct_latencies, "direct_latency_", suffix)
            figures.update(summary)
            for p in ("p50", "p99"):
                figures[f"ratio_{p}_diagram_vs_direct_{suffix}"] = (
                    figures[f"latency_{p}_ms_{suffix}"] / summary[f"direct_latency_{p}_ms_{suffix}"]
                )
    run_ = _diagram_run(1000.0, "circle", sustained_duration)
    figures.update(sustained_figures(run_))
    figures["sustained_frames_outside_box"] = outside_box(
        run_["frames"], run_["scenario"].guard.half_range
    )
    figures["sustained_realtime_rate"] = run_["realtime_rate"]
    figures["sustained_cpu_fraction"] = run_["cpu_fraction"]
    if fifo and fifo_permitted():
        run_ = _diagram_run(1000.0, "circle", sustained_duration, realtime_priority=50)
        stream = sustained_figures(run_)
        for name in ("missed_frames_sustained_1khz", "sustained_frame_interval_max_ms"):
            figures[f"{name}_fifo"] = stream[name]
    if dynamixel:
        figures.update(_dynamixel_figures(latency_duration, sustained_duration, step_period))
    figures["load_average_1min_end"] = os.getloadavg()[0]
    return figures


def _dynamixel_figures(latency_duration, sustained_duration, step_period) -> dict:
    figures = {}
    run_ = _dynamixel_run(1000.0, "steps", latency_duration, step_period=step_period)
    changes = goal_changes(run_["goals"])
    latencies, missed = step_latencies(run_["sent"]["steps"], changes, step_period)
    figures["dynamixel_latency_steps_1khz"] = len(run_["sent"]["steps"]) - 1
    figures.update(_percentiles(latencies, "dynamixel_latency_", "1khz"))
    figures["dynamixel_latency_missed_steps_1khz"] = missed
    figures["dynamixel_realtime_rate_1khz"] = run_["realtime_rate"]
    run_ = _dynamixel_run(1000.0, "circle", sustained_duration)
    sent = run_["sent"]
    times = np.array([t for t, _ in run_["goals"] if sent["start"] + 0.5 <= t <= sent["end"]])
    period = run_["scenario"].platform.period
    figures["dynamixel_sustained_writes_per_s"] = len(times) / max(
        sent["end"] - sent["start"] - 0.5, 1e-9
    )
    figures["dynamixel_missed_cycles_sustained"] = missed_slots(times, period)
    figures["dynamixel_goals_outside_box"] = goals_outside_box(
        run_["goals"], run_["scenario"].guard.half_range, run_["geometry"]
    )
    figures["dynamixel_sustained_realtime_rate"] = run_["realtime_rate"]
    return figures


if __name__ == "__main__":  # pragma: no cover - manual use
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
