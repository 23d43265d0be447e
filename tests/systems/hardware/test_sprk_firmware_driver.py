"""SprkFirmwareDriver against a firmware-protocol peer on a pseudo-terminal."""

import math
import os
import time

import numpy as np
import pytest
import serial
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from dwellcam.analysis.hardware.sprk_firmware import HOME_FRAME, decode_frame
from dwellcam.analysis.platform.kinematics import INCH, StewartGeometry, inverse_kinematics
from dwellcam.analysis.testing.sprk_firmware_peer import PtyFirmwarePeer
from dwellcam.systems.hardware.sprk_firmware_driver import (
    SprkFirmwareDriver,
    SprkFirmwareDriverConfig,
)
from tests.systems.pose_reader import PoseReader

HOME_HEIGHT = StewartGeometry.sprk().home_height


class SimClock:
    context = None

    def __call__(self) -> float:
        return self.context.get_time()


class CommandSource(LeafSystem):
    """X_BP_commanded = command(t), a Python function of the simulated time."""

    def __init__(self, command):
        super().__init__()
        self._command = command
        self.DeclareAbstractOutputPort(
            "X_BP", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context, output):
        output.set_value(self._command(context.get_time()))


def pose(x_in=0.0, y_in=0.0, z_in=0.0, yaw_deg=0.0):
    return RigidTransform(
        RollPitchYaw(0, 0, math.radians(yaw_deg)),
        [x_in * INCH, y_in * INCH, HOME_HEIGHT + z_in * INCH],
    )


class WallClock:
    """time.monotonic, remembering the last reading (the driver's 'now' of each poll)."""

    last = 0.0

    def __call__(self) -> float:
        self.last = time.monotonic()
        return self.last


def build(command, peer_path, *, sim_clock=True, **config):
    # The driver's mechanics at 100 Hz with a 1 s keep-alive (its shipped defaults, a
    # continuous stream, come from tests/analysis/hardware/test_sprk_firmware_reader.py).
    config.setdefault("max_rate_hz", 100.0)
    config.setdefault("keepalive_period", 1.0)
    # The poll's own mechanics (keep-alives on the poll, on the driver's clock); the shipped
    # keep-alive thread is tested below and in tests/analysis/hardware/test_keepalive_writer.py.
    config.setdefault("keepalive_thread", False)
    # The pty's reader is a thread of this process: on a loaded machine it can fall seconds
    # behind, and a full pty is not a fault these tests are about (a vanished one fails at once).
    config.setdefault("write_timeout", 5.0)
    clock = SimClock() if sim_clock else WallClock()
    builder = DiagramBuilder()
    source = builder.AddSystem(CommandSource(command))
    driver = builder.AddSystem(
        SprkFirmwareDriver(config=SprkFirmwareDriverConfig(port=peer_path, **config), clock=clock)
    )
    builder.Connect(source.get_output_port(), driver.GetInputPort("X_BP_commanded"))
    simulator = Simulator(builder.Build())
    if sim_clock:
        clock.context = simulator.get_context()
    driver.clock = clock  # for the tests
    return driver, simulator


def wait_for(predicate, timeout=60.0):  # a safety net
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


def driver_outputs(driver, simulator):
    context = driver.GetMyContextFromRoot(simulator.get_context())
    return (
        driver.GetOutputPort("X_BP_measured").Eval(context),
        driver.GetOutputPort("servo_angles_measured").Eval(context),
        driver.GetOutputPort("status").Eval(context),
    )


def test_ports():
    driver = SprkFirmwareDriver(config=SprkFirmwareDriverConfig(port="/nonexistent/tty"))
    assert driver.get_input_port(0).get_name() == "X_BP_commanded"
    names = [driver.get_output_port(i).get_name() for i in range(driver.num_output_ports())]
    assert names == ["X_BP_measured", "servo_angles_measured", "status"]


def triangle_in(t):
    """-0.45 .. +0.45 .. -0.45 in over 1 s: 1.8 in/s, a new 0.01 in step every 5.6 ms."""
    return 0.45 - 1.8 * abs((t % 1.0) - 0.5)


def test_every_frame_decodes_one_write_per_frame_rate_limited(write_log):
    def command(t):
        return pose(x_in=triangle_in(t), y_in=-0.1, yaw_deg=5.0)

    with PtyFirmwarePeer() as peer:
        driver, simulator = build(command, peer.device_path)
        # Time-stamp the writes with the simulated clock, as the driver's rate limit does.
        write_log.clock = simulator.get_context().get_time
        simulator.AdvanceTo(1.0)
        _, _, status = driver_outputs(driver, simulator)
        assert wait_for(lambda: len(peer.snapshot()[0]) == status.frames_written)
        driver.close()
        assert wait_for(lambda: len(peer.snapshot()[0]) == status.frames_written + 1)
        frames, _, violations = peer.snapshot()
    assert violations == [] and peer.split_frames == 0
    # Home first, home last (on exit).
    assert frames[0].frame == HOME_FRAME and frames[-1].frame == HOME_FRAME
    # Every write is exactly one whole frame, and the wire carries exactly those writes.
    writes = [data for _, data in write_log]
    assert all(len(w) in (1, 13) for w in writes)
    assert [f.frame for f in frames] == writes
    # At most 100 Hz (simulated clock), and it keeps up: ~100 frames in 1 s.
    times = np.array([t for t, _ in write_log[:-1]])
    assert np.all(np.diff(times) >= 0.01 - 1e-9)
    assert 95 <= status.pose_frames <= 100
    # Each frame is the command at its time, to the protocol's quantisation.
    for (t, data), received in zip(write_log[1:-1], frames[1:-1], strict=True):
        assert data == received.frame
        assert received.command.translation_in[0] == pytest.approx(triangle_in(t), abs=0.005)
        assert received.command.translation_in[1] == pytest.approx(-0.1)
        assert received.command.angles_deg.tolist() == [0.0, 0.0, -5.0]  # yaw sign flipped


def test_measured_pose_is_the_last_frame_told(write_log):
    with PtyFirmwarePeer() as peer:
        driver, simulator = build(lambda t: pose(0.123, -0.2, 0.05, yaw_deg=7.4), peer.device_path)
        simulator.AdvanceTo(0.05)
        X, angles, status = driver_outputs(driver, simulator)
        driver.close()
    assert status.pose_frames == 1 and status.last_frame == write_log[1][1]
    told = decode_frame(status.last_frame)
    # Nearest 0.01 in, nearest degree: the pose the firmware was told.
    np.testing.assert_allclose(
        X.translation(), [0.12 * INCH, -0.20 * INCH, HOME_HEIGHT + 0.05 * INCH], atol=1e-12
    )
    assert RollPitchYaw(X.rotation()).yaw_angle() == pytest.approx(math.radians(7.0), abs=1e-9)
    geometry = StewartGeometry.sprk()
    ik = inverse_kinematics(geometry, X.rotation().matrix(), X.translation())
    np.testing.assert_allclose(angles, ik.angles, atol=1e-9)
    assert told.translation_in.tolist() == pytest.approx([0.12, -0.2, 0.05])


def test_out_of_range_commands_are_clamped_never_wrapped():
    with PtyFirmwarePeer() as peer:
        driver, simulator = build(
            lambda t: pose(0.5 + t, -0.7, 0.3, yaw_deg=40.0), peer.device_path
        )
        simulator.AdvanceTo(0.2)
        _, _, status = driver_outputs(driver, simulator)
        assert wait_for(lambda: len(peer.snapshot()[0]) == status.frames_written)
        driver.close()
        frames, _, violations = peer.snapshot()
    assert violations == []
    pose_frames = [f for f in frames if f.frame != HOME_FRAME]
    assert pose_frames and status.clamped_frames == 1  # the clamped value never changes
    for received in pose_frames:
        assert received.command.codes[:2] == (99, 0)  # +0.49 in, -0.50 in: never "00" for +x
        assert received.command.angles_deg[2] == -15.0  # firmware yaw = -40 deg, clamped
        assert received.command.in_protocol_range


def test_keepalive_resends_an_unchanged_frame():
    with PtyFirmwarePeer() as peer:
        driver, simulator = build(lambda t: pose(0.1), peer.device_path, keepalive_period=0.5)
        simulator.AdvanceTo(1.26)
        _, _, status = driver_outputs(driver, simulator)
        driver.close()
    assert status.pose_frames == 3 and status.keepalive_frames == 2
    assert status.home_frames == 1


def test_non_finite_command_is_refused_and_the_last_one_held():
    def command(t):
        if t < 0.1:
            return pose(0.1)
        return RigidTransform([math.nan, 0.0, HOME_HEIGHT])

    with PtyFirmwarePeer() as peer:
        driver, simulator = build(command, peer.device_path)
        simulator.AdvanceTo(0.3)
        X, _, status = driver_outputs(driver, simulator)
        driver.close()
        frames, _, violations = peer.snapshot()
    assert violations == []
    assert status.rejected_commands > 100 and "finite" in status.last_error
    assert X.translation()[0] == pytest.approx(0.1 * INCH)
    assert {f.frame for f in frames if f.frame != HOME_FRAME} == {b"a060505515151"}


def test_real_time_rate_limit_on_the_wire(write_log):
    with PtyFirmwarePeer() as peer:
        driver, simulator = build(
            lambda t: pose(x_in=0.4 * math.sin(20 * t)), peer.device_path, sim_clock=False
        )
        write_log.clock = lambda: driver.clock.last  # stamp writes with the driver's 'now'
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.3)
        _, _, status = driver_outputs(driver, simulator)
        assert wait_for(lambda: len(peer.snapshot()[0]) == status.frames_written)
        driver.close()
        frames, _, violations = peer.snapshot()
    assert violations == [] and peer.split_frames == 0
    write_times = np.array([t for t, _ in write_log[:-1]])
    intervals = np.diff(write_times)
    assert (
        np.mean(intervals) >= 0.0099 - 1e-9 and intervals.min() >= 0.0075 - 1e-9
    )  # <= 100 Hz on average
    # Every frame written arrived whole (the arrival times are the bench's business).
    poses = [f for f in frames if f.frame != HOME_FRAME]
    assert status.pose_frames >= 1 and len(poses) == status.pose_frames


def test_port_closed_mid_run_holds_and_reconnects(tmp_path):
    link = tmp_path / "ttySPRK"
    first = PtyFirmwarePeer().__enter__()
    os.symlink(first.device_path, link)
    command_x = {"value": 0.1}
    driver, simulator = build(lambda t: pose(command_x["value"]), str(link))
    simulator.AdvanceTo(0.1)
    assert driver_outputs(driver, simulator)[2].connected
    first.close_master()  # the cable is pulled
    command_x["value"] = 0.2
    simulator.AdvanceTo(0.5)
    X, _, status = driver_outputs(driver, simulator)
    assert not status.connected and status.write_errors == 1 and status.open_failures >= 2
    assert "failed" in status.last_error or "cannot open" in status.last_error
    assert X.translation()[0] == pytest.approx(0.1 * INCH)  # held: what the firmware has
    failures_early = status.open_failures
    simulator.AdvanceTo(2.0)
    failures_late = driver_outputs(driver, simulator)[2].open_failures
    assert failures_late - failures_early <= 4  # exponential back-off, not 1 kHz retries
    # Plugged back in (a new device behind the same name): the latest command goes at once.
    with PtyFirmwarePeer() as second:
        os.unlink(link)
        os.symlink(second.device_path, link)
        t_plug = simulator.get_context().get_time()
        simulator.AdvanceTo(t_plug + 3.0)
        X, _, status = driver_outputs(driver, simulator)
        assert status.connected and status.reconnects == 1
        assert wait_for(lambda: len(second.snapshot()[0]) >= 1)
        frames, _, violations = second.snapshot()
        driver.close()
    assert violations == []
    assert frames[0].frame == b"a070505515151"  # 0.2 in, not home: commands were held
    assert X.translation()[0] == pytest.approx(0.2 * INCH)


def test_missing_port_never_crashes_the_diagram():
    driver, simulator = build(lambda t: pose(0.1), "/nonexistent/ttyUSB9")
    simulator.AdvanceTo(0.5)
    X, _, status = driver_outputs(driver, simulator)
    assert not status.connected and status.open_failures >= 2 and status.frames_written == 0
    assert "/nonexistent/ttyUSB9" in status.last_error
    np.testing.assert_allclose(X.translation(), [0, 0, HOME_HEIGHT])
    driver.close()


def test_config_yaml_and_validation():
    config = yaml_load_typed(
        schema=SprkFirmwareDriverConfig, data="port: /dev/ttyACM0\nmax_rate_hz: 50\n"
    )
    assert config.port == "/dev/ttyACM0" and config.max_rate_hz == 50 and config.baudrate == 57600
    with pytest.raises(ValueError, match="max_rate_hz"):
        SprkFirmwareDriverConfig(max_rate_hz=0).validate()
    with pytest.raises(ValueError, match="keepalive_period"):
        SprkFirmwareDriverConfig(keepalive_period=-1).validate()


def test_a_poll_that_writes_nothing_leaves_the_state_and_its_dependents_alone():
    """EventStatus.DidNothing does what the driver's docstring says: while the command is
    unchanged (no keep-alive) polls write no frame, Drake writes no state back, and what was
    computed from the driver's outputs is not computed again; a new command is."""
    x_in = [0.0]
    builder = DiagramBuilder()
    source = builder.AddSystem(CommandSource(lambda t: pose(x_in=x_in[0])))
    clock = SimClock()
    driver = builder.AddSystem(
        SprkFirmwareDriver(
            config=SprkFirmwareDriverConfig(
                port="loop://", keepalive_period=0.0, keepalive_thread=False
            ),
            clock=clock,
        )
    )
    reader = builder.AddSystem(PoseReader())
    builder.Connect(source.get_output_port(), driver.GetInputPort("X_BP_commanded"))
    builder.Connect(driver.GetOutputPort("X_BP_measured"), reader.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_context()
    clock.context = context
    reader_context = reader.GetMyContextFromRoot(context)
    try:
        simulator.AdvanceTo(0.02)  # home, then the first pose frame
        reader.get_output_port().Eval(reader_context)
        frames, calcs = driver_status(driver, context).frames_written, reader.calcs
        for k in range(1, 101):  # 100 polls of an unchanged command
            simulator.AdvanceTo(0.02 + 0.001 * k)
            reader.get_output_port().Eval(reader_context)
        assert driver_status(driver, context).frames_written == frames
        assert reader.calcs == calcs  # never recomputed
        x_in[0] = 0.1
        simulator.AdvanceTo(0.2)
        assert reader.get_output_port().Eval(reader_context)[0] == pytest.approx(0.1 * INCH)
        assert driver_status(driver, context).frames_written == frames + 1
        assert reader.calcs == calcs + 1
    finally:
        driver.close()


def driver_status(driver, context):
    return driver.GetOutputPort("status").Eval(driver.GetMyContextFromRoot(context))


class FakeClock:
    """A clock the test sets (read by the driver's update and its keep-alive thread)."""

    now = 0.0

    def __call__(self) -> float:
        return self.now


def threaded_driver(port="loop://"):
    """The shipped keep-alive thread (3 ms after the last write) on a clock the test sets;
    the rate limit at 1 kHz, so the pose frame can follow home before a keep-alive is due."""
    clock = FakeClock()
    builder = DiagramBuilder()
    source = builder.AddSystem(CommandSource(lambda t: pose(0.1)))
    config = SprkFirmwareDriverConfig(port=port, max_rate_hz=1000.0)
    assert config.keepalive_thread and config.keepalive_period == 0.003
    driver = builder.AddSystem(SprkFirmwareDriver(config=config, clock=clock))
    builder.Connect(source.get_output_port(), driver.GetInputPort("X_BP_commanded"))
    return driver, Simulator(builder.Build()), clock


def test_the_keepalive_thread_repeats_the_last_frame_and_the_state_counts_it(write_log):
    driver, simulator, clock = threaded_driver()
    try:
        simulator.AdvanceTo(0.002)  # home at clock 0 (the pose frame waits for its slot)
        clock.now = 0.001
        simulator.AdvanceTo(0.004)  # the pose frame, at clock 0.001
        context = simulator.get_context()
        assert [data for _, data in write_log] == [HOME_FRAME, b"a060505515151"]
        clock.now = 0.0039  # not yet due: the thread writes nothing
        simulator.AdvanceTo(0.006)
        assert len(write_log) == 2
        clock.now = 0.004  # due: the thread (not a poll: none runs now) resends the frame
        assert wait_for(lambda: len(write_log) == 3)
        clock.now = 0.0065  # the next one is due 3 ms after that write, at 0.007
        simulator.AdvanceTo(0.008)
        status = driver_status(driver, context)
        assert status.keepalive_frames == 1 and status.frames_written == 3
        assert status.pose_frames == 2 and status.last_frame_time == 0.004
        assert [data for _, data in write_log] == [HOME_FRAME] + [b"a060505515151"] * 2
    finally:
        driver.close()
    assert write_log[-1][1] == HOME_FRAME  # home on exit, after the thread stopped


def test_a_failed_keepalive_write_is_a_failed_write(monkeypatch):
    ports = []
    original = serial.serial_for_url

    def failing_port(*args, **kwargs):
        port = original(*args, **kwargs)
        real_write = port.write

        def write(data):
            if port.fail:
                raise serial.SerialException("device reports readiness to read but no data")
            return real_write(data)

        port.fail, port.write = False, write
        ports.append(port)
        return port

    monkeypatch.setattr(serial, "serial_for_url", failing_port)
    driver, simulator, clock = threaded_driver()
    try:
        simulator.AdvanceTo(0.002)  # home, at clock 0
        ports[0].fail = True
        clock.now = 0.003  # the thread's keep-alive of home fails
        assert wait_for(lambda: driver._writer.counts().error)
        simulator.AdvanceTo(0.003)
        status = driver_status(driver, simulator.get_context())
        assert not status.connected and status.write_errors == 1
        assert "keep-alive" in status.last_error
        clock.now = 1.0  # past the back-off: reconnected, the frame resent at once
        simulator.AdvanceTo(0.004)
        status = driver_status(driver, simulator.get_context())
        assert status.connected and status.reconnects == 1 and len(ports) == 2
    finally:
        driver.close()


def test_a_refused_realtime_priority_is_a_notice_not_a_failure(monkeypatch):
    import os

    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    clock = FakeClock()
    config = SprkFirmwareDriverConfig(port="loop://", realtime_priority=50)
    builder = DiagramBuilder()
    source = builder.AddSystem(CommandSource(lambda t: pose(0.1)))
    driver = builder.AddSystem(SprkFirmwareDriver(config=config, clock=clock))
    builder.Connect(source.get_output_port(), driver.GetInputPort("X_BP_commanded"))
    simulator = Simulator(builder.Build())
    try:
        simulator.AdvanceTo(0.002)
        assert wait_for(lambda: driver._writer.counts().notice)
        simulator.AdvanceTo(0.003)
        status = driver_status(driver, simulator.get_context())
        assert "SCHED_FIFO priority 50 refused" in status.notice and status.connected
    finally:
        driver.close()
