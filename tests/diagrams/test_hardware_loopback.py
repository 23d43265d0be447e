"""The whole teleoperation Diagram against the hardware protocols, on loopback only.

The shipped hardware scenarios (models/scenarios/hardware_*.yaml) are built with their UDP
addresses moved to 127.0.0.1 (ephemeral ports) and their serial ports to pseudo-terminals,
and run in real time (target real-time rate 1.0, as on the rig). The tests assert what the
rig does (what reached the wire, held, homed, closed), never how fast: a loaded machine
only makes them slower (waits are safety nets of a minute; `dwellcam bench hardware`
measures the timing). The test plays the dVRK
(the shared sawSocketStreamer fixture byte for byte, then the bridge's datagrams: a pose and
the pedal's level each, analysis/hardware/mtm_datagram.py) and
the platform's side of the serial line: the SPRK stock firmware's protocol
(analysis/testing/sprk_firmware_peer.py, which decodes every frame) or six Dynamixel Protocol 2.0
servos (analysis/testing/dynamixel_peer.py, our own packet implementation answering the driver's
dynamixel-sdk, in a process of its own: the sdk polls for replies without sleeping, so a
peer thread sharing its interpreter answers late on a loaded machine). Nothing outside the
guard's box may ever reach the wire.
"""

import _thread
import contextlib
import math
import os
import signal
import socket
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from dwellcam.analysis.hardware.dvrk_socket import MtmStreamConfig, Reason, parse_datagram
from dwellcam.analysis.hardware.dynamixel import XL320
from dwellcam.analysis.hardware.sprk_firmware import HOME_FRAME
from dwellcam.analysis.platform.kinematics import (
    INCH,
    StewartGeometry,
    forward_kinematics,
    inverse_kinematics,
)
from dwellcam.analysis.testing.dvrk_socket_datagrams import make_bridge_datagram
from dwellcam.analysis.testing.dynamixel_peer import ProcessServoPeer
from dwellcam.analysis.testing.sprk_firmware_peer import PtyFirmwarePeer
from dwellcam.diagrams import station_run
from dwellcam.diagrams.scenario import load_scenario
from dwellcam.diagrams.station_run import run_teleop
from dwellcam.diagrams.teleop import build_teleop
from dwellcam.systems.hardware.dynamixel_driver import ServoConfigurationError
from tests.paths import DVRK_SAMPLE, SCENARIOS

FIXTURE = DVRK_SAMPLE
ARM = "MTML"
"""The fixture is a sample of MTML's stream, so the loopback dVRK is MTML (set in place of the
scenarios' MTMR, with the addresses and the sender allow-list)."""

CODE_M = 0.01 * INCH
"""m per firmware translation code (0.01 in)."""


def fixture_pose():
    """The fixture datagram's bytes and its measured_cp (R, p, timestamp)."""
    data = FIXTURE.read_bytes()
    (pose,) = parse_datagram(data, MtmStreamConfig(moving_frame=ARM)).poses
    return data, pose.R_MwM, pose.p_MwM, pose.timestamp


def write_video(path: Path, frames: int = 6) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (32, 16))
    for k in range(frames):
        writer.write(np.full((16, 32, 3), (40 * k) % 256, np.uint8))
    writer.release()
    return path


WATCHDOG = 0.5
"""s: the tests' dVRK watchdog and pedal timeout (the scenarios ship 50 ms). The test's own
thread plays the dVRK; on a loaded machine (load average 10 on 2 cores) it can be
descheduled for over 100 ms, a real silence of the stream. The watchdog is tested with
silences longer than this."""


def loopback_scenario(name: str, port: str, *, video: Path | None = None, meshcat=False):
    """A shipped hardware scenario on 127.0.0.1 and a pty (camera: a small file, or none)."""
    scenario = load_scenario(SCENARIOS / name)
    assert scenario.mtm.watchdog_timeout == scenario.mtm.pedal_timeout == 0.05
    assert scenario.mtm.moving_frame == "MTMR" and not scenario.mtm.allow_any_sender
    scenario.mtm.watchdog_timeout = scenario.mtm.pedal_timeout = WATCHDOG
    scenario.mtm.pose_address = "127.0.0.1:0"
    scenario.mtm.sender_hosts = ["127.0.0.1"]
    scenario.mtm.moving_frame = ARM
    scenario.platform.port = port
    if hasattr(scenario.platform, "write_timeout"):
        # The firmware's 300 Hz keep-alive stream runs on the wall clock; the pty's reader
        # (a thread of this process; a real adapter drains 5760 bytes/s at 57600 baud) can
        # fall seconds behind on a loaded machine, and a full pty is not the fault tested.
        # A vanished device still fails at once (EIO).
        scenario.platform.write_timeout = 5.0
    if video is None:
        scenario.camera = None
    else:
        scenario.camera.source = str(video)
    scenario.visualization.enable_meshcat_creation = meshcat
    return scenario


class Dvrk:
    """Plays the dVRK towards a built station's DvrkSocketMtm over loopback: the stock
    streamer's fixture byte for byte, then the bridge (`dwellcam dvrk-bridge`): a datagram per
    pose with the pedal's level, and a pedal-only one at each pedal change."""

    def __init__(self, mtm):
        self.pose_address = mtm.pose_address
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.fixture, self.R, self.p0, self.stamp = fixture_pose()
        self.seq = 0
        self.level = False
        """The pedal's level (the bridge's)."""
        self.sent: list[tuple[float, np.ndarray]] = []
        """(send time, master translation) of every pose datagram sent."""

    def raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.pose_address)

    def send_fixture(self) -> None:
        self.raw(self.fixture)  # byte for byte, as the dVRK sent it
        self.sent.append((time.monotonic(), self.p0.copy()))

    def datagram(self, p=None) -> bytes:
        """The bridge's next datagram: the master at p (m, in Mw), or pedal-only (None)."""
        data = make_bridge_datagram(
            None if p is None else self.R,
            (0.0, 0.0, 0.0) if p is None else p,
            seq=self.seq,
            sent=self.stamp,
            pedal=self.level,
            arm=ARM,
        )
        self.seq += 1
        return data

    def pose(self, displacement=(0.0, 0.0, 0.0), *, stamp_step: float = 0.001) -> bytes:
        """Sends the master at p0 + displacement (m, in Mw) with a fresh timestamp."""
        self.stamp += stamp_step
        p = self.p0 + np.asarray(displacement, dtype=float)
        data = self.datagram(p)
        self.raw(data)
        self.sent.append((time.monotonic(), p))
        return data

    def button(self, kind: str) -> None:
        """A pedal change: the bridge sends the new level at once."""
        self.level = kind == "PRESSED"
        self.raw(self.datagram())

    def close(self) -> None:
        self.sock.close()


class Rig:
    """A station built from a scenario and stepped in real time by the test's thread."""

    def __init__(self, scenario, meshcat=None):
        self.scenario = scenario
        self.station = build_teleop(scenario, meshcat=meshcat)
        self.diagram = self.station.diagram
        self.simulator = Simulator(self.diagram)
        self.simulator.set_target_realtime_rate(1.0)
        self.simulator.Initialize()
        self.dvrk = Dvrk(self.diagram.GetSubsystemByName("mtm"))

    @property
    def time(self) -> float:
        return self.simulator.get_context().get_time()

    def advance(self, dt: float) -> None:
        self.simulator.AdvanceTo(self.time + dt)

    def stream(self, duration: float, path=lambda t: (0.0, 0.0, 0.0), *, each=None) -> None:
        """Sends one pose per millisecond (1 kHz, dVRK teleop's rate) for duration s, the
        master at p0 + path(t) (t from 0), stepping the Diagram in between."""
        for k in range(round(duration / 0.001)):
            if each is None or each(k):
                self.dvrk.pose(path(k * 0.001))
            self.advance(0.001)

    def advance_until(self, condition, step: float = 0.01) -> None:
        """Steps until condition() holds (a safety net of `SAFETY_NET` s of simulated time,
        which the real-time pacing makes at least as long on the wall clock)."""
        end = self.time + SAFETY_NET
        while not condition():
            assert self.time < end, "the rig never got there"
            self.advance(step)

    def silence(self, wall_seconds: float) -> None:
        """Steps without sending for wall_seconds of real time (the watchdog's clock; the
        simulated time may first catch up on a late loop)."""
        end = time.monotonic() + wall_seconds
        while time.monotonic() < end:
            self.advance(0.001)

    def output(self, name: str):
        return self.diagram.GetOutputPort(name).Eval(self.simulator.get_context())

    def translation(self, name: str) -> np.ndarray:
        """A copy (the port's value is a view into a cache that later steps overwrite)."""
        return np.array(self.output(name).translation())

    def status(self, system_name: str):
        system = self.diagram.GetSubsystemByName(system_name)
        return system.GetOutputPort("status").Eval(
            system.GetMyContextFromRoot(self.simulator.get_context())
        )

    def close(self) -> None:
        self.station.close()
        self.dvrk.close()


def expected_offset(scenario, displacement) -> np.ndarray:
    """The paper's mapping for a pure translation of the master (wrist held): the platform
    moves scale x the 180 deg-turned motion, x and y only (DESIGN.md, "Clutch")."""
    turned = scenario.clutch.R_SwMw @ np.asarray(displacement, dtype=float)
    return scenario.clutch.scale * np.array([turned[0], turned[1], 0.0])


def pose_frames(frames):
    return [f for f in frames if f.frame != HOME_FRAME]


def assert_inside_box(frames, scenario) -> None:
    """Every pose frame decodes inside the guard's box (x, y within the half-ranges; the
    locked axes at home). For the +-12 mm box the nearest 0.01 in code is 0.47 in = 11.94 mm,
    so quantisation cannot leave the box."""
    half = np.asarray(scenario.guard.half_range)
    assert half[0] <= 0.0125 and half[1] <= 0.0125  # (what the comment above relies on)
    for received in pose_frames(frames):
        command = received.command
        assert command.in_protocol_range, received.frame
        x, y, z = command.translation_m
        assert abs(x) <= half[0] + 1e-12 and abs(y) <= half[1] + 1e-12, received.frame
        assert z == 0.0 and command.angles_deg.tolist() == [0.0, 0.0, 0.0], received.frame


SAFETY_NET = 300.0
"""s a test waits for what must happen before it gives up (never reached unless broken)."""


def wait_for(predicate, timeout=SAFETY_NET) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


def ramp(total, duration):
    """A displacement growing linearly to `total` (m) over `duration` s, then held."""
    total = np.asarray(total, dtype=float)
    return lambda t: total * min(t / duration, 1.0)


# ----------------------------------------------------------------------------- builds


@pytest.mark.parametrize("name", ["hardware_firmware.yaml", "hardware_dynamixel.yaml"])
def test_hardware_scenarios_build_against_loopback_peers(name, tmp_path):
    video = write_video(tmp_path / "endoscope.avi")
    peer = PtyFirmwarePeer() if "firmware" in name else servo_peer(time_constant=0.05)
    with peer:
        scenario = loopback_scenario(name, peer.device_path, video=video)
        assert scenario.uses_hardware and scenario.simulator.target_realtime_rate == 1.0
        assert math.isinf(scenario.duration) and scenario.control_period == 0.001
        rig = Rig(scenario)
        try:
            driver = "platform_driver" if "firmware" in name else "servos"
            rig.advance(0.2)
            rig.advance_until(lambda: rig.status(driver).connected)  # (the bus thread's)
            rig.advance_until(lambda: rig.status("video_capture").frames >= 5)
            names = {
                rig.diagram.get_output_port(i).get_name()
                for i in range(rig.diagram.num_output_ports())
            }
            assert {"X_BP_commanded", "X_BP_measured", "color_image_left"} <= names
            assert rig.output("valid")[0] == 0.0  # no dVRK yet: invalid, released
        finally:
            rig.close()


# ------------------------------------------------------------- firmware, end to end


def test_fixture_and_generated_datagrams_drive_firmware_frames(write_log):
    meshcat = Meshcat(port=0)
    with PtyFirmwarePeer() as peer:
        scenario = loopback_scenario("hardware_firmware.yaml", peer.device_path, meshcat=True)
        rig = Rig(scenario, meshcat=meshcat)
        dvrk = rig.dvrk
        try:
            dvrk.send_fixture()
            rig.advance(0.002)
            assert rig.output("valid")[0] == 1.0  # the real datagram was accepted
            np.testing.assert_allclose(rig.translation("X_MwM"), dvrk.p0, atol=1e-15)
            rig.stream(0.05)  # the master at rest, released: nothing moves
            dvrk.button("PRESSED")
            rig.stream(0.02)
            assert rig.output("engaged")[0] == 1.0
            total = np.array([0.012, -0.006, 0.003])  # m of master motion (z is not enabled)
            rig.stream(0.6, ramp(total, 0.45))
            rig.stream(0.15, lambda t: total)  # hold
            commanded = rig.translation("X_BP_commanded")
            measured = rig.translation("X_BP_measured")
            drawn = meshcat_translation(meshcat, "/drake/illustration/sprk/top_plate")
            status = rig.status("platform_driver")
            assert rig.status("mtm").watchdog_trips == 0
        finally:
            rig.close()
        # Every write reached the peer (the keep-alive thread may have written after `status`).
        assert len(write_log) >= status.frames_written + 1
        assert wait_for(lambda: len(peer.snapshot()[0]) == len(write_log))
        frames, _, violations = peer.snapshot()
    assert violations == [] and peer.split_frames == 0
    # Home on start and on exit; one write per frame, and the wire is exactly the writes.
    assert frames[0].frame == HOME_FRAME and frames[-1].frame == HOME_FRAME
    assert [f.frame for f in frames] == [data for _, data in write_log]
    assert all(len(data) in (1, 13) for _, data in write_log)
    # (The rate limit is the scheduler's, on the driver's clock: tests/analysis/hardware and
    # tests/systems/hardware test it; the wall-clock intervals here are not a test's.)
    assert status.keepalive_frames > 0  # the shipped stream: a held frame is resent
    # The final frame: -scale x the master motion, turned 180 deg about z, to 0.01 in.
    final = expected_offset(scenario, total)
    np.testing.assert_allclose(final[:2], [-0.0024, 0.0012], atol=1e-12)
    last = pose_frames(frames)[-1].command
    np.testing.assert_allclose(
        last.translation_in[:2], np.round(final[:2] / INCH, 2), atol=1e-12
    )  # -0.09 in, +0.05 in
    np.testing.assert_allclose(commanded[:2], final[:2], atol=1e-9)  # guard passed it
    # The platform as the firmware was last told (no feedback), drawn so in Meshcat.
    np.testing.assert_allclose(measured[:2], last.translation_m[:2], atol=1e-6)
    np.testing.assert_allclose(drawn, measured, atol=1e-9)
    # Every frame is the mapping of the newest datagram sent before it was written (to the
    # quantisation, plus the <= 2 ms the poll and the 1 kHz tick may lag).
    sent_times = np.array([t for t, _ in dvrk.sent])
    moving = pose_frames(frames)[1:]
    # One frame per change of code: x 50 -> 41 and y 50 -> 55, monotone like the master.
    codes = np.array([f.command.codes[:2] for f in moving])
    assert len(moving) >= 10 and tuple(codes[-1]) == (41, 55)
    assert np.all(np.diff(codes[:, 0]) <= 0) and np.all(np.diff(codes[:, 1]) >= 0)
    for (t_write, data), received in zip(
        [(t, d) for t, d in write_log if d != HOME_FRAME][1:], moving, strict=True
    ):
        assert received.frame == data
        newest = np.searchsorted(sent_times, t_write) - 1
        displacement = dvrk.sent[newest][1] - dvrk.p0
        target = expected_offset(scenario, displacement)
        offset = received.command.translation_m
        lag = 0.002 * np.abs(expected_offset(scenario, total / 0.45))  # 2 ms of motion
        assert np.all(np.abs(offset[:2] - target[:2]) <= 0.5 * CODE_M + lag[:2] + 1e-9)
    assert_inside_box(frames, scenario)


# ------------------------------------------------------------- Dynamixel, end to end


def ticks_of(angles, geometry) -> list[int]:
    """DESIGN.md's XL-320 mapping written out: 512 +- angle x 1023/300deg, mirrored legs
    reversed."""
    per_rad = 1023 / math.radians(300)
    signs = [-1 if m else 1 for m in geometry.mirrored]
    return [512 + round(s * a * per_rad) for s, a in zip(signs, angles, strict=True)]


def fk_offsets(ticks, geometry) -> np.ndarray:
    """The platform offsets [x, y, z m] that goal ticks put the plate at (our FK)."""
    per_rad = 1023 / math.radians(300)
    signs = np.array([-1 if m else 1 for m in geometry.mirrored])
    angles = signs * (np.asarray(ticks, dtype=float) - 512) / per_rad
    fk = forward_kinematics(geometry, angles)
    return fk.p_BP - [0.0, 0.0, geometry.home_height], fk.R_BP


def servo_peer(*, time_constant: float) -> ProcessServoPeer:
    """Six XL-320s in their own process, standing at the home pose (as the last run left
    them: the driver's start ramp from elsewhere is tested in tests/systems/hardware)."""
    geometry = StewartGeometry.sprk()
    home = inverse_kinematics(geometry, *geometry.home_pose)
    return ProcessServoPeer(
        XL320, time_constant=time_constant, initial_ticks=ticks_of(home.angles, geometry)
    )


def test_dvrk_drives_dynamixel_goals_through_our_ik():
    with servo_peer(time_constant=0.05) as peer:
        scenario = loopback_scenario("hardware_dynamixel.yaml", peer.device_path)
        rig = Rig(scenario)
        geometry = rig.station.geometry
        dvrk = rig.dvrk
        total = np.array([0.012, -0.006, 0.0])
        final = expected_offset(scenario, total)
        R_home, p_home = geometry.home_pose
        target = inverse_kinematics(geometry, R_home, p_home + final)
        home = inverse_kinematics(geometry, R_home, p_home)
        try:
            dvrk.send_fixture()
            rig.stream(0.03)
            dvrk.button("PRESSED")
            rig.stream(0.02)
            rig.stream(0.55, ramp(total, 0.45))
            rig.stream(0.35, lambda t: total)  # hold while the servos settle
            # The bus thread writes the newest goals each cycle: the target's, at rest.
            assert wait_for(lambda: list(peer.call("goals")[-1]) == ticks_of(target.angles,
                                                                             geometry))  # fmt: skip
            rig.advance_until(
                lambda: np.linalg.norm(rig.translation("X_BP_measured") - (p_home + final)) < 3e-4
            )
            status = rig.status("servos")
            assert all(peer.call("torque_states"))
            run_goals = peer.call("goals")
        finally:
            rig.close()
        goals = peer.call("goals")
        present = peer.call("present_ticks")
        torque = peer.call("torque_states")
    assert status.connected and status.verified and not status.faulted
    assert status.sync_writes >= 10
    # On exit the goals ramp back to the home pose's ticks, reached before torque went off.
    assert list(goals[-1]) == ticks_of(home.angles, geometry)
    assert np.abs(np.array(present) - ticks_of(home.angles, geometry)).max() <= 7  # 2 deg
    assert not any(torque)
    # Every goal ever sent puts the plate inside the guard's box (to the tick quantisation,
    # 0.29 deg of horn: well under 0.2 mm here), and x only ever moves towards the target.
    xs = []
    half = np.asarray(scenario.guard.half_range)
    for ticks in goals:
        offset, R = fk_offsets(ticks, geometry)
        assert np.all(np.abs(offset[:2]) <= half[:2] + 2e-4) and abs(offset[2]) <= 2e-4
        assert np.degrees(np.abs(R - np.eye(3)).max()) < 0.5
        xs.append(offset[0])
    run = xs[: len(run_goals)]
    assert np.all(np.diff(run) <= 2e-4)  # monotone towards -2.4 mm (until home)
    assert run[-1] == pytest.approx(final[0], abs=2e-4)


def test_a_servo_set_up_otherwise_stops_the_run_before_anything_moves():
    """Servo id 4 in wheel mode: the station's run ends with the driver's refusal (naming the
    servo and register), no servo was powered and no goal sent."""
    with servo_peer(time_constant=0.05) as peer:
        peer.call("set_register", 4, 11, 1, 1)
        rig = Rig(loopback_scenario("hardware_dynamixel.yaml", peer.device_path))
        try:
            with pytest.raises(ServoConfigurationError, match="servo id 4: Control Mode 1"):
                rig.advance_until(lambda: False)
        finally:
            rig.close()
        assert not any(peer.call("torque_states")) and peer.call("goals") == []


# --------------------------------------------------------------- faults, end to end


def test_faults_through_the_whole_diagram_never_leave_the_box(tmp_path, write_log):
    link = tmp_path / "ttySPRK"
    first = PtyFirmwarePeer().__enter__()
    os.symlink(first.device_path, link)
    second = None
    scenario = loopback_scenario("hardware_firmware.yaml", str(link))
    # The paper's clutch exactly (the shipped file re-anchors at a press, tested in
    # tests/analysis/test_clutch.py): the fling below stays in the clutch's target.
    scenario.clutch.reanchor_at_press = False
    rig = Rig(scenario)
    dvrk = rig.dvrk
    rng = np.random.default_rng(11)
    injected = {"duplicate": 0, "garbage": 0, "nan": 0}
    try:
        dvrk.send_fixture()
        rig.stream(0.02)
        # Pedal bounce on press: press, release, press at once (well within the 5 ms
        # debounce even when this thread is descheduled between steps) -> one press.
        dvrk.button("PRESSED")
        dvrk.button("RELEASED")
        dvrk.button("PRESSED")
        rig.stream(0.02)
        assert rig.output("engaged")[0] == 1.0 and rig.status("mtm").presses == 1

        # 1. Loss (1 in 4), UDP duplicates, garbage, NaN, a burst, a wild master jump.
        x = {"value": 0.0}
        for k in range(400):
            x["value"] += 0.00004 if k < 250 else 0.0  # 0.04 m/s of master, then still
            p = (x["value"], 0.0, 0.0)
            if k == 120:  # the master flung 0.3 m away: the guard stops at the box edge
                x["value"] += 0.3
            if k % 4 != 1:
                data = dvrk.pose(p)
                if rng.random() < 0.1:
                    dvrk.raw(data)
                    injected["duplicate"] += 1
            if k % 17 == 3:
                dvrk.raw(rng.bytes(int(rng.integers(1, 60))) + b"}")
                injected["garbage"] += 1
            if k % 23 == 5:
                bad = dvrk.datagram(dvrk.p0 + [math.nan, 0, 0])
                dvrk.raw(bad)  # the NaN goes out as null
                injected["nan"] += 1
            if k == 60:  # a burst of 100 datagrams in one poll: the newest wins
                for j in range(100):
                    dvrk.pose((x["value"] + 1e-7 * j, 0.0, 0.0), stamp_step=1e-6)
            rig.advance(0.001)
        at_edge = rig.translation("X_BP_commanded")
        status = rig.status("mtm")
        assert status.count(Reason.DUPLICATE) == injected["duplicate"]
        assert status.count(Reason.NON_FINITE) == injected["nan"]
        garbage = sum(
            status.count(r)
            for r in (Reason.MALFORMED_JSON, Reason.NOT_AN_OBJECT, Reason.WRONG_TYPE)
        )
        assert garbage == injected["garbage"] and status.watchdog_trips == 0
        # -0.3 m x 0.2 turned: far past -12 mm; 0.28 s at <= 0.05 m/s reaches the edge.
        assert at_edge[0] == pytest.approx(-scenario.guard.half_range[0], abs=1e-9)
        assert rig.output("limited")[0] == 1.0

        # 2. Silence longer than the watchdog: invalid, released; the platform holds.
        rig.silence(WATCHDOG + 0.03)
        assert rig.output("valid")[0] == 0.0 and rig.output("camera_pedal")[0] == 0.0
        held = rig.translation("X_BP_commanded")
        np.testing.assert_allclose(held, at_edge, atol=1e-12)
        # The stream comes back, the master moves, the pedal is still down: nothing moves
        # until a fresh press.
        rig.stream(0.1, lambda t: (x["value"] - 0.2 * t, 0.0, 0.0))
        assert rig.output("valid")[0] == 1.0 and rig.output("engaged")[0] == 0.0
        np.testing.assert_allclose(rig.translation("X_BP_commanded"), held, atol=1e-12)
        base = x["value"] - 0.02
        dvrk.button("RELEASED")
        rig.stream(0.01, lambda t: (base, 0.0, 0.0))
        dvrk.button("PRESSED")
        rig.stream(0.01, lambda t: (base, 0.0, 0.0))  # debounced press: no jump
        assert rig.output("engaged")[0] == 1.0
        np.testing.assert_allclose(rig.translation("X_BP_commanded"), held, atol=1e-12)
        # The clutch's target is still 60 mm out (the fling): bring the master back 0.3 m
        # (fast), and the platform returns into the box at the guard's speed.
        back = base - 0.3
        rig.stream(0.15, lambda t: (base - 0.3 * min(t / 0.02, 1.0), 0.0, 0.0))
        resumed = rig.translation("X_BP_commanded")
        assert resumed[0] > held[0] + 0.002

        # 3. The serial port vanishes mid-run (the pty master closed, the device gone).
        frames_before = rig.status("platform_driver").frames_written
        first.close_master()
        os.unlink(link)
        rig.stream(0.25, lambda t: (back - 0.01 * t, 0.0, 0.0))
        driver = rig.status("platform_driver")
        assert not driver.connected and driver.write_errors == 1
        assert "failed" in driver.last_error or "cannot open" in driver.last_error
        measured = rig.translation("X_BP_measured")  # held: what it was last told
        assert measured[0] < rig.translation("X_BP_commanded")[0] - 0.001
        # Plugged back in: reconnects (back-off), sends the latest command at once.
        second = PtyFirmwarePeer().__enter__()
        os.symlink(second.device_path, link)
        final_x = back - 0.0025
        for _ in range(40):
            rig.stream(0.05, lambda t: (final_x, 0.0, 0.0))
            if rig.status("platform_driver").connected:
                break
        rig.stream(0.03, lambda t: (final_x, 0.0, 0.0))
        driver = rig.status("platform_driver")
        assert driver.connected and driver.reconnects == 1
        assert driver.frames_written > frames_before
        commanded = rig.translation("X_BP_commanded")
    finally:
        rig.close()
    assert wait_for(lambda: second.snapshot()[0] and second.snapshot()[0][-1].frame == HOME_FRAME)
    for peer in (first, second):
        frames, _, violations = peer.snapshot()
        assert violations == [] and peer.split_frames == 0
        assert_inside_box(frames, scenario)
    frames = second.snapshot()[0]
    assert frames[0].frame != HOME_FRAME  # not re-homed: the held command is resent
    last_pose = pose_frames(frames)[-1].command.translation_m
    assert last_pose[0] == pytest.approx(commanded[0], abs=0.5 * CODE_M + 1e-9)
    second.close_master()
    assert all(len(data) in (1, 13) for _, data in write_log)


@pytest.mark.parametrize("kernel_timestamps", [True, False])
def test_a_stalled_diagram_is_not_a_silent_dvrk(kernel_timestamps):
    """Datagrams keep coming (a thread) while the Diagram stalls for 1.5 x the watchdog:
    with kernel arrival stamps the stream is judged by its arrivals, not by when the stalled
    loop read them, so the pedal stays engaged and the motion continues. (Timed at the poll
    instead, the stall trips the watchdog and the operator must press again.)"""
    with PtyFirmwarePeer() as peer:
        scenario = loopback_scenario("hardware_firmware.yaml", peer.device_path)
        scenario.mtm.kernel_timestamps = kernel_timestamps
        rig = Rig(scenario)
        dvrk = rig.dvrk
        stop = threading.Event()
        lock = threading.Lock()

        def stream():
            k = 0
            while not stop.is_set():
                with lock:
                    dvrk.pose((0.00002 * k, 0.0, 0.0))
                k += 1
                time.sleep(0.001)

        sender = threading.Thread(target=stream, daemon=True)
        try:
            with lock:
                dvrk.send_fixture()
            sender.start()
            rig.advance(0.03)
            with lock:
                dvrk.button("PRESSED")
            rig.advance(0.1)
            assert rig.output("engaged")[0] == 1.0
            before = rig.translation("X_BP_commanded")[0]
            time.sleep(1.5 * WATCHDOG)  # the stall
            rig.advance(0.1)
            status = rig.status("mtm")
            engaged = rig.output("engaged")[0]
            after = rig.translation("X_BP_commanded")[0]
        finally:
            stop.set()
            sender.join()
            rig.close()
    if kernel_timestamps:
        assert status.watchdog_trips == 0 and engaged == 1.0
        assert after < before - 0.0003  # still following the master (x -> -x)
    else:
        assert status.watchdog_trips == 1 and engaged == 0.0


# --------------------------------------------------------- run_teleop: stop and close


def streaming_thread(
    pose_address, stop: threading.Event, *, ready, then=None, after: float = 0.5,
    motion_end: float = 0.5, hold: threading.Event | None = None,
):  # fmt: skip
    """A dVRK stand-in in a thread: once `ready()` (the run's driver has opened its port, so
    the Diagram is running and reads what is sent), the fixture, then bridge datagrams,
    released and then (from the 8th) pressed, a slow master motion (20 mm/s from 0.1 s to
    `motion_end` s) at 250 Hz (the GIL is shared with the Diagram); after `after` s starts
    `then()` in a thread of its own (once), and keeps streaming until `stop`; from when
    `hold` is set, the master stays where it is."""
    fixture, R, p0, stamp = fixture_pose()

    def run():
        while not ready() and not stop.is_set():
            time.sleep(0.002)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.sendto(fixture, pose_address)
        start = time.monotonic()
        k, done = 0, False
        while not stop.is_set():
            t = time.monotonic() - start
            k += 1
            if hold is None or not hold.is_set():
                p = p0 + [min(max(t - 0.1, 0.0), motion_end - 0.1) * 0.02, 0.0, 0.0]
            data = make_bridge_datagram(R, p, seq=k, sent=stamp + 0.004 * k, pedal=k >= 8, arm=ARM)
            sock.sendto(data, pose_address)
            if then is not None and not done and t >= after:
                done = True
                threading.Thread(target=then, daemon=True).start()  # streaming goes on
            time.sleep(0.004)
        sock.close()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_run_teleop_real_time_ctrl_c_holds_homes_and_closes():
    with PtyFirmwarePeer() as peer:
        scenario = loopback_scenario("hardware_firmware.yaml", peer.device_path)
        stop = threading.Event()
        threads, addresses = [], []

        def start(station, _diagram):
            mtm = station.diagram.GetSubsystemByName("mtm")
            addresses.append(mtm.pose_address)

            # Ctrl-C: SIGINT's KeyboardInterrupt in the main thread, mid-run.
            def interrupt_once_followed():
                # Ctrl-C comes once the firmware has been told -1.6 mm (8 mm of master): on
                # a loaded machine the Diagram may lag the thread's clock, and the master
                # keeps moving until then.
                try:
                    wait_for(lambda: any(
                        f.command.translation_m[0] < -0.0016 + 0.5 * CODE_M
                        for f in pose_frames(peer.snapshot()[0])
                    ))  # fmt: skip
                finally:  # whatever happens here, the run must end (the asserts say why)
                    _thread.interrupt_main()

            threads.append(streaming_thread(
                mtm.pose_address, stop, ready=lambda: peer.snapshot()[0],
                then=interrupt_once_followed, after=0.3, motion_end=SAFETY_NET,
            ))  # fmt: skip

        handler = signal.getsignal(signal.SIGINT)
        try:
            result = run_teleop(scenario, meshcat=None, on_station=start)
        finally:
            stop.set()
            for thread in threads:
                thread.join()
        assert signal.getsignal(signal.SIGINT) is handler  # the run's Ctrl-C flag is gone
        assert wait_for(lambda: peer.snapshot()[0][-1].frame == HOME_FRAME)
        frames, _, violations = peer.snapshot()
    assert result.stopped_by == "ctrl-c" and result.simulated_time > 0.0
    assert violations == [] and frames[0].frame == HOME_FRAME
    # Followed the master while running, then held, then homed last.
    poses = pose_frames(frames)  # 8 mm of master or more -> -1.6 mm: codes 50 down to <= 44
    assert len(poses) >= 6
    assert -0.012 <= poses[-1].command.translation_m[0] < -0.0016 + 0.5 * CODE_M
    assert frames[-1].frame == HOME_FRAME and frames[-2].frame != HOME_FRAME
    # The UDP ports were released.
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_DGRAM)) as again:
        again.bind(addresses[0])


def stop_button_message() -> bytes:
    """Meshcat's browser message for a click on the "Stop" button (msgpack by hand)."""

    def fixstr(text: str) -> bytes:
        return bytes([0xA0 | len(text)]) + text.encode()

    return bytes([0x82]) + fixstr("type") + fixstr("button") + fixstr("name") + fixstr("Stop")


def meshcat_translation(meshcat: Meshcat, path: str) -> np.ndarray:
    """The translation Meshcat holds for path (its set_transform message: a msgpack array
    of 16 float64, column-major)."""
    packed = meshcat._GetPackedTransform(path)
    start = packed.index(b"matrix\xdc\x00\x10") + len(b"matrix\xdc\x00\x10")
    values = []
    for i in range(16):
        chunk = packed[start + 9 * i : start + 9 * (i + 1)]
        assert chunk[0] == 0xCB  # float64
        values.append(np.frombuffer(chunk[1:], ">f8")[0])
    return np.array(values).reshape(4, 4).T[:3, 3]


def test_run_teleop_stop_button_homes_dynamixel_and_meshcat_shows_it(monkeypatch):
    meshcat = Meshcat(port=0)
    stop, hold = threading.Event(), threading.Event()
    threads, seen = [], {}

    class ClickingSimulator(Simulator):
        """The browser's Stop click arrives between steps once the platform has followed
        the master (after 1 s) and come to rest (the master is then held; a minute is only a
        safety net), from this thread
        (Meshcat's calls must come from the thread that made it). The real-time pacer
        advances tick by tick, so the platform is looked at every 50 ms only."""

        next_look = 0.0

        def AdvanceTo(self, t):
            status = super().AdvanceTo(t)
            if t < self.next_look:
                return status
            self.next_look = t + 0.05
            station = seen["station"]
            context = station.diagram.GetMyContextFromRoot(self.get_context())
            X_BP = station.diagram.GetOutputPort("X_BP_measured").Eval(context)
            if X_BP.translation()[0] < -0.0016:  # followed: hold the master
                hold.set()
            at_rest = hold.is_set() and np.array_equal(X_BP.translation(), seen.get("last"))
            seen["last"] = X_BP.translation().copy()
            if t >= 1.0 and (at_rest or t >= SAFETY_NET) and "X_BP" not in seen:
                seen["X_BP"] = X_BP
                seen["drawn"] = meshcat_translation(meshcat, "/drake/illustration/sprk/top_plate")
                meshcat._InjectWebsocketMessage(message=stop_button_message())
            return status

    monkeypatch.setattr(station_run, "Simulator", ClickingSimulator)
    with servo_peer(time_constant=0.03) as peer:
        scenario = loopback_scenario("hardware_dynamixel.yaml", peer.device_path, meshcat=True)

        def start(station, _diagram):
            seen["station"] = station
            mtm = station.diagram.GetSubsystemByName("mtm")
            threads.append(streaming_thread(
                mtm.pose_address, stop, ready=lambda: peer.call("goals"), motion_end=SAFETY_NET,
                hold=hold,
            ))  # fmt: skip

        try:
            result = run_teleop(scenario, meshcat=meshcat, on_station=start, step=0.05)
        finally:
            stop.set()
            for thread in threads:
                thread.join()
        goals = peer.call("goals")
        torque = peer.call("torque_states")
        geometry = seen["station"].geometry
    assert result.stopped_by == "stop button" and result.simulated_time >= 1.0
    # Meshcat drew the measured platform (FK of the servos), which had followed the master:
    # 8 mm of master or more -> -1.6 mm of platform or more, inside the box.
    measured = seen["X_BP"].translation()
    assert -0.012 - 3e-4 <= measured[0] < -0.0016
    np.testing.assert_allclose(seen["drawn"], measured, atol=1e-9)
    # Stopped: homed, then torque off.
    R_home, p_home = geometry.home_pose
    home = inverse_kinematics(geometry, R_home, p_home)
    assert list(goals[-1]) == ticks_of(home.angles, geometry)
    assert not any(torque)
    assert "Stop" not in meshcat.GetButtonNames()


def test_a_hardware_run_is_recorded_in_the_dataset_format(tmp_path):
    """A real-time run over loopback (dVRK datagrams, firmware on a pty, a video file as the
    endoscope) saved as a demonstration that the learning code reads like a simulated one."""
    from dwellcam.analysis.demonstrations.dataset import open_dataset
    from dwellcam.analysis.learning.experiments import extract_candidates
    from dwellcam.analysis.learning.viewpoint_model import improved_pipeline

    video = write_video(tmp_path / "endoscope.avi", frames=60)
    with PtyFirmwarePeer() as peer:
        scenario = loopback_scenario("hardware_firmware.yaml", peer.device_path, video=video)
        stop = threading.Event()
        threads = []

        def start(station, _diagram):
            mtm = station.diagram.GetSubsystemByName("mtm")
            # The master keeps moving (20 mm/s) for the whole run, however late it starts.
            threads.append(streaming_thread(
                mtm.pose_address, stop, ready=lambda: peer.snapshot()[0], motion_end=60.0,
            ))  # fmt: skip

        try:
            run_teleop(
                scenario,
                meshcat=None,
                on_station=start,
                duration=0.8,
                record=tmp_path / "data",
                record_name="bench_run",
            )
        finally:
            stop.set()
            for thread in threads:
                thread.join()
    demo = open_dataset(tmp_path / "data").load("bench_run")
    assert demo.meta["source"] == "hardware" and demo.bodies == []
    assert demo.left.shape == (16, 32, 3)  # the video file's frame size
    assert 30 <= len(demo.times) <= 45  # 0.8 s at 50 Hz
    assert demo.trajectory["engaged"].max() == 1.0
    # The firmware was told -0.2 x the master's x motion: it moved.
    assert demo.X_BP[-1, 0, 3] < demo.X_BP[0, 0, 3] - 5e-4
    extract_candidates(demo, improved_pipeline())  # the learning code takes it as it is
