"""DynamixelDriver (real dynamixel-sdk) against six simulated servos on a pseudo-terminal.

The servos run in their own process (`ProcessServoPeer`: the sdk polls for replies without
sleeping, so a peer thread beside it would answer late on a loaded machine), on the driver's
simulated clock, and the driver runs its bus cycle in the Diagram's update
(``bus_thread: false``) unless a test is about the worker thread: what is sent, held, stopped
and reported follows from the simulated time alone.
"""

import logging
import math
import threading
import time

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dwellcam.analysis.hardware.dynamixel import XL320, XM430, goal_ranges
from dwellcam.analysis.platform.kinematics import (
    StewartGeometry,
    inverse_kinematics,
    pose_from_offsets,
)
from dwellcam.analysis.testing.dynamixel_peer import ProcessServoPeer
from dwellcam.systems.hardware import dynamixel_driver
from dwellcam.systems.hardware.dynamixel_driver import (
    DynamixelDriver,
    DynamixelDriverConfig,
    ServoConfigurationError,
)

GEOMETRY = StewartGeometry.sprk()
YAW_6_DEG = math.radians(6)
HOME_ANGLES = inverse_kinematics(GEOMETRY, *GEOMETRY.home_pose).angles


class SimClock:
    """The driver's clock: the simulated time, which also becomes the servos' clock."""

    def __init__(self, peer):
        self.peer = peer
        self.context = None

    def __call__(self) -> float:
        t = self.context.get_time()
        self.peer.set_time(t)
        return t


def configured_peer(model=XL320, *, shared_clock=True, **kwargs) -> ProcessServoPeer:
    """Six servos set up as the driver needs (angle limits = the SPRK's servo range), on the
    driver's simulated clock (``shared_clock``) or their own."""
    peer = ProcessServoPeer(model, shared_clock=shared_clock, **kwargs)
    ranges = goal_ranges(model, GEOMETRY.servo_limits, GEOMETRY.mirrored)
    for servo_id, (low, high) in zip(range(1, 7), ranges, strict=True):
        lower, upper = model.lower_limit_register, model.upper_limit_register
        peer.call("set_register", servo_id, lower.address, lower.size, low)
        peer.call("set_register", servo_id, upper.address, upper.size, high)
    return peer


def target_pose(offsets=(0.004, -0.003, 0.002, 0.0, 0.0, YAW_6_DEG)):
    return pose_from_offsets(GEOMETRY, np.array(offsets))


def build(peer, angles, *, model="XL320", clock=True, **config):
    config.setdefault("bus_thread", False)
    config.setdefault("start_speed_deg_s", 1000.0)
    config.setdefault("home_speed_deg_s", 1000.0)
    sim_clock = SimClock(peer) if clock else None
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(np.asarray(angles, dtype=float)))
    kwargs = {"clock": sim_clock} if clock else {}
    driver = builder.AddSystem(
        DynamixelDriver(
            config=DynamixelDriverConfig(port=peer.device_path, model=model, **config), **kwargs
        )
    )
    builder.Connect(source.get_output_port(), driver.GetInputPort("servo_angles_commanded"))
    simulator = Simulator(builder.Build())
    if sim_clock is not None:
        sim_clock.context = simulator.get_context()
    return driver, simulator


def outputs(driver, simulator):
    context = driver.GetMyContextFromRoot(simulator.get_context())
    return (
        driver.GetOutputPort("X_BP_measured").Eval(context),
        driver.GetOutputPort("servo_angles_measured").Eval(context),
        driver.GetOutputPort("status").Eval(context),
    )


def expected_ticks(model, angles, center, ticks_per_degree):
    """DESIGN.md's mapping written out: centre +- angle (mirrored legs 1, 3, 5 reversed)."""
    signs = [1, -1, 1, -1, 1, -1]
    return [
        center + round(s * math.degrees(a) * ticks_per_degree)
        for s, a in zip(signs, angles, strict=True)
    ]


def test_ports():
    driver = DynamixelDriver(config=DynamixelDriverConfig(port="/nonexistent"))
    assert driver.get_input_port(0).get_name() == "servo_angles_commanded"
    assert driver.get_input_port(0).size() == 6
    names = [driver.get_output_port(i).get_name() for i in range(driver.num_output_ports())]
    assert names == ["X_BP_measured", "servo_angles_measured", "status"]


@pytest.mark.parametrize(
    ("model", "center", "ticks_per_degree", "position_tol", "angle_tol_deg"),
    [(XL320, 512, 1023 / 300, 3e-4, 0.3), (XM430, 2048, 4096 / 360, 1e-4, 0.1)],
)
def test_sync_write_goals_and_measured_pose_through_fk(
    model, center, ticks_per_degree, position_tol, angle_tol_deg
):
    R, p = target_pose()
    angles = inverse_kinematics(GEOMETRY, R, p).angles
    with configured_peer(model, time_constant=1e-4) as peer:
        driver, simulator = build(peer, angles, model=model.name)
        simulator.AdvanceTo(0.3)
        X, measured, status = outputs(driver, simulator)
        assert all(peer.call("torque_states"))
        driver.close()
        assert not any(peer.call("torque_states"))  # torque off on exit
        goals = peer.call("goals")
    target = expected_ticks(model, angles, center, ticks_per_degree)
    home = expected_ticks(model, HOME_ANGLES, center, ticks_per_degree)
    # The run's goals end at the target; on exit they go home, before torque went off.
    assert target in [list(g) for g in goals]
    assert list(goals[-1]) == home
    assert status.connected and status.verified and not status.faulted
    assert status.sync_reads_ok >= 5
    np.testing.assert_allclose(measured, angles, atol=0.5 / ticks_per_degree * math.pi / 180)
    assert np.linalg.norm(X.translation() - p) < position_tol
    rpy = RollPitchYaw(X.rotation()).vector()
    np.testing.assert_allclose(np.degrees(rpy), [0, 0, 6], atol=angle_tol_deg)


def test_start_moves_from_the_present_position_at_bounded_speed():
    """The servos stand at tick 400 when the driver connects; the command is home (597 /
    427): the goals start at 400 and move at most 30 deg/s (1.02 ticks per 10 ms cycle on
    an XL-320, so one tick per cycle) until they reach it."""
    home = expected_ticks(XL320, HOME_ANGLES, 512, 1023 / 300)
    with configured_peer(time_constant=1e-4, initial_ticks=400) as peer:
        driver, simulator = build(peer, HOME_ANGLES, start_speed_deg_s=30.0)
        simulator.AdvanceTo(0.5)
        ramping = outputs(driver, simulator)[2].ramping
        simulator.AdvanceTo(2.5)
        status = outputs(driver, simulator)[2]
        goals = np.array(peer.call("goals"))
        driver.close()
    assert ramping and not status.ramping
    np.testing.assert_array_equal(goals[0], [401] * 6)  # all targets lie above 400
    assert np.abs(np.diff(goals, axis=0)).max() <= 1
    np.testing.assert_array_equal(goals[-1], home)


def test_servos_follow_a_lag_and_the_measurement_tracks_them():
    R, p = target_pose((0.0, 0.0, 0.004, 0.0, 0.0, 0.0))
    angles = inverse_kinematics(GEOMETRY, R, p).angles
    with configured_peer(XM430, time_constant=0.05) as peer:
        driver, simulator = build(peer, angles, model="XM430")
        heights = []
        for k in range(1, 16):
            simulator.AdvanceTo(0.02 * k)
            heights.append(outputs(driver, simulator)[0].translation()[2])
        driver.close()
    rise = np.array(heights) - GEOMETRY.home_height
    assert rise[0] < 0.6 * 0.004  # not there at once
    assert rise[-1] == pytest.approx(0.004, abs=1e-4)
    assert np.all(np.diff(rise) > -1e-6)  # monotone approach


# ------------------------------------------------------------------------ faults


def test_alarm_mid_run_stops_every_servo_where_it_is():
    """Leg 2's servo (id 3) overheats and shuts down (its Torque Limit drops to 0: limp): the
    driver sends every servo its present position once, then nothing, reports the fault,
    and does not home on exit; no goal ever moved a powered servo beside the limp one."""
    R, p = target_pose((0.004, 0.0, 0.0, 0.0, 0.0, 0.0))
    angles = inverse_kinematics(GEOMETRY, R, p).angles
    with configured_peer(time_constant=0.05) as peer:
        driver, simulator = build(peer, angles, start_speed_deg_s=20.0)
        simulator.AdvanceTo(0.2)  # still on the way to the target
        peer.call("inject_shutdown", 3, 0b010)
        simulator.AdvanceTo(0.3)
        written = len(peer.call("goals"))
        simulator.AdvanceTo(0.6)
        _, _, status = outputs(driver, simulator)
        goals = peer.call("goals")
        driver.close()
        after_close = peer.call("goals")
        violations = peer.call("moved_while_unpowered")
        torque = peer.call("torque_states")
    assert status.faulted and "hardware error alarm: id 3: overheating" in status.fault
    assert status.hardware_error_text[2] == "overheating"
    assert len(goals) == written and after_close == goals  # nothing after the stop
    assert violations == []
    assert not any(torque)  # torque off on exit (configured), without homing first


def test_torque_enable_failing_on_one_servo_powers_none():
    with configured_peer(time_constant=1e-4) as peer:
        peer.call("fail_torque_enable", 4)
        driver, simulator = build(peer, HOME_ANGLES)
        simulator.AdvanceTo(0.2)
        _, _, status = outputs(driver, simulator)
        powered = peer.call("powered_states")
        goals = peer.call("goals")
        driver.close()
    assert status.faulted and "torque enable failed: id 4" in status.fault
    assert "torque off on all" in status.fault and not status.torque_enabled
    assert not any(powered) and goals == []


def test_reads_timing_out_stop_the_servos_after_the_limit():
    """A mute servo (it still obeys, but never answers): the sync reads fail; after
    ``max_failed_reads`` in a row the fault stop. One corrupt reply is only an error."""
    R, p = target_pose((0.0, 0.003, 0.0, 0.0, 0.0, 0.0))
    angles = inverse_kinematics(GEOMETRY, R, p).angles
    with configured_peer(time_constant=1e-4) as peer:
        driver, simulator = build(peer, angles, max_failed_reads=3)
        simulator.AdvanceTo(0.05)
        peer.call("set_corrupt_replies", 1)
        simulator.AdvanceTo(0.1)
        X_before, _, status = outputs(driver, simulator)
        assert not status.faulted and status.comm_errors == 1
        assert status.last_comm_error == "sync read: [TxRxResult] Incorrect status packet!"
        peer.call("mute", 5)
        simulator.AdvanceTo(0.2)
        X_after, _, status = outputs(driver, simulator)
        goals = len(peer.call("goals"))
        simulator.AdvanceTo(0.3)
        assert len(peer.call("goals")) == goals
        driver.close()
    assert status.faulted and status.fault == "3 sync reads failed in a row"
    np.testing.assert_allclose(X_after.GetAsMatrix4(), X_before.GetAsMatrix4(), atol=1e-9)


@pytest.mark.parametrize(
    ("register", "value", "message"),
    [
        ((0, 2), 1020, "servo id 4: Model Number 1020, expected XL320 (350)"),
        ((11, 1), 1, "servo id 4: Control Mode 1 (wheel mode), expected 2 (joint mode)"),
        ((6, 2), 300, "servo id 4: CW Angle Limit 300 would stop goals down to 171"),
        ((8, 2), 700, "servo id 4: CCW Angle Limit 700 would stop goals up to 853"),
        ((5, 1), 10, "servo id 4: Return Delay Time 10 (20 us), expected 250 (500 us)"),
    ],
)
def test_a_servo_set_up_otherwise_refuses_the_start(register, value, message):
    with configured_peer(time_constant=1e-4) as peer:
        peer.call("set_register", 4, register[0], register[1], value)
        driver, simulator = build(peer, HOME_ANGLES)
        with pytest.raises(ServoConfigurationError, match="refusing") as refused:
            simulator.AdvanceTo(0.05)
        torque = peer.call("torque_states")
        goals = peer.call("goals")
        driver.close()
    assert message in str(refused.value) and "configure: true" in str(refused.value)
    assert not any(torque) and goals == []


def test_configure_writes_what_the_driver_needs():
    with ProcessServoPeer(XL320, shared_clock=True, time_constant=1e-4) as peer:
        peer.call("set_register", 2, 11, 1, 1)  # wheel mode
        peer.call("set_register", 5, 5, 1, 0)  # no return delay
        driver, simulator = build(peer, HOME_ANGLES, configure=True)
        simulator.AdvanceTo(0.1)
        status = outputs(driver, simulator)[2]
        registers = [peer.call("register", i, 6, 2) for i in range(1, 7)]
        mode, delay = peer.call("register", 2, 11, 1), peer.call("register", 5, 5, 1)
        driver.close()
    assert status.verified and status.torque_enabled and not status.faulted
    assert (mode, delay) == (2, 250)
    assert registers == [low for low, _ in goal_ranges(XL320, GEOMETRY.servo_limits,
                                                        GEOMETRY.mirrored)]  # fmt: skip


def test_read_timeout_from_the_return_delay_and_a_warning_at_the_ftdi_default(caplog):
    with configured_peer(time_constant=1e-4) as peer:
        driver, simulator = build(peer, HOME_ANGLES, latency_timer_ms=16.0)
        with caplog.at_level(logging.WARNING):
            simulator.AdvanceTo(0.05)
        status = outputs(driver, simulator)[2]
        driver.close()
    # 6 replies of 13 bytes at 1 Mbaud (0.78 ms), 6 x 500 us, 2 x 16 ms + 2 ms.
    assert status.read_timeout_ms == pytest.approx(0.78 + 3.0 + 34.0)
    assert status.latency_timer_ms == 16.0
    assert "latency timer of 16 ms" in caplog.text and "Set it to 1 ms" in caplog.text


def test_xm430_bus_watchdog_stops_the_servos_when_the_host_hangs():
    """The host stops talking (the Diagram hangs: no more cycles) while the servos are on
    their way: 0.1 s later the watchdog stops them where they are, short of the goal."""
    R, p = target_pose((0.0, 0.0, 0.006, 0.0, 0.0, 0.0))
    angles = inverse_kinematics(GEOMETRY, R, p).angles
    with configured_peer(XM430, time_constant=0.3) as peer:
        driver, simulator = build(peer, angles, model="XM430", bus_watchdog=0.1)
        simulator.AdvanceTo(0.05)
        assert peer.call("register", 1, 98, 1) == 5  # 5 x 20 ms
        stopped_near = peer.call("present_ticks")
        peer.set_time(2.0)  # the host hangs for 2 s
        hung = peer.call("present_ticks")
        tripped = peer.call("register", 1, 98, 1)
        driver.close()
    goal = expected_ticks(XM430, angles, 2048, 4096 / 360)
    assert tripped == 0xFF
    # Stopped within the watchdog's 0.1 s of lag, far from the goal (10 time constants on).
    for before, after, target in zip(stopped_near, hung, goal, strict=True):
        assert abs(after - target) > 0.4 * abs(before - target)


def test_a_slow_bus_never_runs_in_the_diagrams_thread(monkeypatch):
    """Replies 20 ms late: with the bus thread (the default) every bus cycle runs in the
    worker, never in the thread stepping the Diagram, and the measurement still arrives."""
    threads = set()
    cycle = dynamixel_driver._ServoBus.cycle

    def recording(self):
        threads.add(threading.get_ident())
        cycle(self)

    monkeypatch.setattr(dynamixel_driver._ServoBus, "cycle", recording)
    R, p = target_pose((0.003, 0.0, 0.0, 0.0, 0.0, 0.0))
    angles = inverse_kinematics(GEOMETRY, R, p).angles
    with configured_peer(time_constant=1e-4, shared_clock=False) as peer:
        peer.call("set_reply_delay", 0.02)
        driver, simulator = build(peer, angles, clock=False, bus_thread=True)
        deadline = time.monotonic() + 60  # a safety net: the servos get there long before
        step = 0
        while time.monotonic() < deadline:
            step += 1
            simulator.AdvanceTo(0.01 * step)
            X = outputs(driver, simulator)[0]
            if np.linalg.norm(X.translation() - p) < 3e-4:
                break
            time.sleep(0.002)
        driver.close()
    assert threading.get_ident() not in threads and len(threads) == 1
    assert np.linalg.norm(X.translation() - p) < 3e-4


def test_port_vanishes_mid_run_measurement_held_diagram_runs():
    angles = inverse_kinematics(GEOMETRY, *target_pose()).angles
    peer = configured_peer(time_constant=1e-4)
    driver, simulator = build(peer, angles)
    simulator.AdvanceTo(0.05)
    X_before = outputs(driver, simulator)[0]
    peer.close()
    simulator.AdvanceTo(1.0)
    X_after, _, status = outputs(driver, simulator)
    driver.close()
    assert not status.connected and status.open_failures >= 2
    assert "failed" in status.last_error or "cannot open" in status.last_error
    np.testing.assert_allclose(X_after.GetAsMatrix4(), X_before.GetAsMatrix4())


def test_non_finite_command_refused():
    with configured_peer(time_constant=1e-4) as peer:
        driver, simulator = build(peer, [0, 0, math.nan, 0, 0, 0], home_speed_deg_s=30.0)
        simulator.AdvanceTo(0.05)
        _, _, status = outputs(driver, simulator)
        driver.close()
        goals = np.array(peer.call("goals"))
    home_ticks = expected_ticks(XL320, HOME_ANGLES, 512, 1023 / 300)
    # Nothing sent while running; on exit only the ramp from where they stand to home.
    assert np.abs(goals[0] - 512).max() <= 1 and np.abs(np.diff(goals, axis=0)).max() <= 1
    np.testing.assert_array_equal(goals[-1], home_ticks)
    assert status.rejected_commands >= 5
    assert "finite" in status.last_error


def test_config_yaml_and_validation():
    config = yaml_load_typed(
        schema=DynamixelDriverConfig,
        data="port: /dev/ttyUSB1\nmodel: XM430\nids: [11, 12, 13, 14, 15, 16]\nconfigure: true\n",
    )
    assert config.ids == [11, 12, 13, 14, 15, 16] and config.model == "XM430" and config.configure
    with pytest.raises(ValueError, match="ids"):
        DynamixelDriverConfig(ids=[1, 1, 2, 3, 4, 5]).validate()
    with pytest.raises(ValueError, match="model"):
        DynamixelDriverConfig(model="AX12").validate()


def test_an_empty_read_waits_for_the_reply_instead_of_spinning():
    """The SDK calls readPort in a loop until the reply or the packet timeout; ours waits in
    select (the GIL released) instead of returning at once, so the loop does not spin."""
    import os

    master, slave = os.openpty()
    port = dynamixel_driver._TimedPortHandler(os.ttyname(slave))
    try:
        assert port.openPort()
        reads = []
        real_read = port.ser.read
        port.ser.read = lambda n: reads.append(n) or real_read(n)
        port.setPacketTimeoutMillis(30.0)
        assert port.readPort(11) == b""  # nothing came within the packet timeout
        assert len(reads) == 2  # one read, one wait, one read: no spin
        os.write(master, b"\xff\xff\xfd")
        assert port.readPort(11) == b"\xff\xff\xfd"  # what came, at once
        port.setPacketTimeoutMillis(30.0)
        port.isPacketTimeout()
        port.packet_timeout = 0  # timed out: no wait at all
        reads.clear()
        assert port.readPort(11) == b"" and len(reads) == 1
    finally:
        port.closePort()
        os.close(master)
        os.close(slave)
