"""DynamixelDriver: direct servo control of the SPRK over Dynamixel Protocol 2.0, failing safe.

Input ``servo_angles_commanded`` (BasicVector 6, rad, DESIGN.md's convention: from the
horizontal, positive up; our own IK sits upstream). Outputs: ``X_BP_measured`` (abstract
RigidTransform, P in B, m: FK of the present positions), ``servo_angles_measured``
(BasicVector 6, rad), ``status`` (abstract `DynamixelStatus`: the fault, if any, in words;
communication errors; hardware error bits per servo; torque state).

The bus belongs to `_ServoBus`, run by a worker thread (``bus_thread``, the default) every
``period``: the Diagram's periodic update only hands it the latest goal ticks and takes its
latest measurement, so a slow reply (a 16 ms FTDI latency timer makes a sync read of six
servos about 34 ms) never stalls the control loop. With ``bus_thread: false`` the update runs
the bus cycle itself (deterministic, for tests). Each cycle, through the real dynamixel-sdk
(sync objects built once per connection): first one group sync read of the present
positions and the Hardware Error Status registers (one block from 37 to 50 on the XL-320; two
reads on the XM430, whose registers are 62 bytes apart), then, unless that showed an alarm,
the goals in one group sync write. So no goal is written after an alarm the servos reported
before it.

Failing safe (analysis/hardware/dynamixel.py cites the registers):

- On connect every servo is verified: Model Number, the control mode (joint / position),
  the angle limits (they must let every goal of the geometry's servo range through) and the
  Return Delay Time. A mismatch refuses the start: no torque, no goal, and the update raises
  `ServoConfigurationError` naming each servo and register. ``configure: true`` writes them
  instead (torque off first: they are EEPROM).
- Fault stop, latched for the run: torque enable failing on any servo, a hardware error
  alarm on any servo, or ``max_failed_reads`` sync reads failing in a row. The driver sends
  every servo its present position once (the plate stops where it is) and then no goal
  again; the fault is on ``status``; torque is switched off on all servos if any could not be
  enabled (never five powered legs beside a limp one); `close()` does not home.
- Start and home move at bounded speed: goals start at the present positions and move
  towards the command at ``start_speed_deg_s`` until they reach it; `close()` ramps to home at
  ``home_speed_deg_s``, waits for the servos, then switches torque off.
- Read timeouts come from the servos' Return Delay Time and the adapter's USB latency timer
  (read from sysfs; a warning at the FTDI default of 16 ms: set it to 1).
- XM430: the Bus Watchdog (``bus_watchdog`` s) is set, so a hung host stops the servos.

A failed or vanished port is closed and reopened with exponential back-off (and verified
again); meanwhile the last measurement is held and nothing raises into the Diagram. A
non-finite command is refused and the servos keep their last goal. The port belongs to the
system, not to a Context: run one live Context at a time.
"""

import contextlib
import dataclasses
import logging
import math
import select
import threading
import time
from collections.abc import Callable

import dynamixel_sdk as sdk
import numpy as np
import serial
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from dwellcam.analysis.common.config import Config, fail, setting
from dwellcam.analysis.hardware.dynamixel import (
    SDK_LATENCY_TIMER_MS,
    DynamixelModel,
    Register,
    ServoExpectation,
    dynamixel_model,
    goal_ranges,
    read_timeout_ms,
    registers_to_verify,
    servo_mismatches,
    step_toward,
    ticks_per_cycle,
    usb_latency_timer_ms,
)
from dwellcam.analysis.hardware.keepalive_writer import request_fifo
from dwellcam.analysis.hardware.rate_limited_log import RateLimitedLog
from dwellcam.analysis.hardware.reconnect import (
    PORT_ERRORS,
    ExponentialBackoff,
    check_backoff_fields,
)
from dwellcam.analysis.platform.kinematics import (
    ForwardKinematicsError,
    StewartGeometry,
    forward_kinematics,
    inverse_kinematics,
)
from dwellcam.analysis.platform.servo_ticks import angles_to_ticks, ticks_to_angles

_logger = logging.getLogger(__name__)


class ServoConfigurationError(RuntimeError):
    """A servo is not set up as the driver needs (which servo, which register)."""


@dataclasses.dataclass
class DynamixelDriverConfig(Config):
    """Bus, servo model and IDs (leg i uses ids[i]), what the servos must hold, and timing."""

    port: str = setting("/dev/ttyUSB0", min_length=1)
    """Serial device path (the dynamixel-sdk opens device paths, not URLs)."""
    baudrate: int = setting(1000000, low=1)
    model: str = setting("XL320", expected="'XL320' or 'XM430'")
    """'XL320' or 'XM430'."""
    ids: list[int] = setting([1, 2, 3, 4, 5, 6], length=6, low=0, high=252)
    """Servo ID of leg 0..5 (distinct)."""
    period: float = setting(0.01, above=0, unit="s")
    """s between bus cycles (goals written, positions read)."""
    configure: bool = False
    """On connect, write the control mode, angle limits and return delay the driver needs
    instead of refusing to start when a servo differs (EEPROM: torque goes off first)."""
    return_delay_time: int = setting(250, low=0, high=254)
    """The servos' Return Delay Time register (2 us units; the factory 250 = 500 us)."""
    max_failed_reads: int = setting(5, low=1)
    """Sync reads failing in a row before the fault stop."""
    start_speed_deg_s: float = setting(30.0, above=0, unit="deg/s")
    """deg/s: goals move from the present positions to the command at most this fast."""
    home_speed_deg_s: float = setting(30.0, above=0, unit="deg/s")
    """deg/s: the same for homing in `close()`."""
    bus_watchdog: float = setting(0.1, low=0, high=2.54, unit="s")
    """s (XM430 only, 20 ms steps): a bus silent this long stops the servos; 0 disables."""
    latency_timer_ms: float = setting(0.0, low=0, unit="ms")
    """ms: the USB adapter's latency timer; 0 reads it from sysfs (else the SDK's 16)."""
    bus_thread: bool = True
    """Run the bus in a worker thread (a slow reply never stalls the Diagram)."""
    realtime_priority: int = setting(0, low=0, high=99)
    """SCHED_FIFO priority for the bus thread (Linux; needs CAP_SYS_NICE or an rtprio limit,
    else a warning and ``status.notice``); 0: normal scheduling. The SDK's reads poll the
    port until the reply or the read timeout, so keep it below any other real-time work."""
    torque_on_start: bool = True
    home_on_exit: bool = True
    """In `close()`, ramp to the home pose's goals and wait (``home_timeout`` after the ramp)
    for the servos to get there before torque goes off, so the plate does not drop."""
    home_timeout: float = setting(1.0, low=0, high=10, unit="s")
    """s to wait for home after the ramp on exit (then torque goes off, with a warning)."""
    home_tolerance_deg: float = setting(2.0, above=0, unit="deg")
    """deg: every servo within this of its home goal counts as home."""
    torque_off_on_exit: bool = True
    reconnect_initial_delay: float = setting(0.1, above=0, unit="s")
    reconnect_max_delay: float = setting(5.0, above=0, unit="s")
    log_period: float = setting(1.0, above=0, unit="s")

    def cross_check(self, source: str) -> None:
        super().cross_check(source)
        try:
            dynamixel_model(self.model)
        except ValueError:
            fail(source, "model", "'XL320' or 'XM430'", self.model)
        if len(set(self.ids)) != len(self.ids):
            fail(source, "ids", "6 distinct servo IDs", self.ids)
        check_backoff_fields(self, source, "reconnect")


@dataclasses.dataclass(frozen=True)
class DynamixelStatus:
    """Health of the servo bus (a frozen snapshot)."""

    connected: bool = False
    verified: bool = False
    """Every servo passed the connect checks (or was configured)."""
    torque_enabled: bool = False
    fault: str = ""
    """Why the driver stopped commanding the servos ('' = not stopped). Latched."""
    ramping: bool = False
    """Goals still on their bounded-speed way from the present positions to the command."""
    cycles: int = 0
    sync_writes: int = 0
    sync_reads_ok: int = 0
    failed_reads_in_row: int = 0
    comm_errors: int = 0
    last_comm_error: str = ""
    hardware_errors: tuple[int, ...] = (0,) * 6
    """Hardware Error Status register per leg (0 = fine)."""
    hardware_error_text: tuple[str, ...] = ("",) * 6
    rejected_commands: int = 0
    fk_failures: int = 0
    open_failures: int = 0
    reconnects: int = 0
    latency_timer_ms: float = math.nan
    read_timeout_ms: float = math.nan
    last_error: str = ""
    last_error_time: float = math.nan
    last_measurement_time: float = math.nan
    """s, driver clock: the last successful sync read."""
    notice: str = ""
    """Why the requested real-time priority was not granted ("" otherwise)."""

    def __deepcopy__(self, memo) -> "DynamixelStatus":
        return self

    @property
    def any_hardware_error(self) -> bool:
        return any(self.hardware_errors)

    @property
    def faulted(self) -> bool:
        return bool(self.fault)


@dataclasses.dataclass(frozen=True)
class _Measured:
    """The abstract state: the measured platform and the bus's status."""

    X_BP: np.ndarray
    angles: np.ndarray
    status: DynamixelStatus
    reading: int = -1
    """The bus's read counter of the angles shown (FK runs once per new reading)."""

    def __deepcopy__(self, memo) -> "_Measured":
        return self


class _TimedPortHandler(sdk.PortHandler):
    """The SDK's port with the packet timeout computed from the bus's real delays."""

    latency_timer_ms = SDK_LATENCY_TIMER_MS
    return_delay = 250

    def setPacketTimeout(self, packet_length):  # (the SDK's name)
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = read_timeout_ms(
            baudrate=self.baudrate,
            packet_bytes=packet_length,
            return_delay=self.return_delay,
            latency_timer_ms=self.latency_timer_ms,
            servos=6,
        )

    def readPort(self, length):  # (the SDK's name)
        """The SDK's read, but waiting for the reply instead of spinning on it. The SDK opens
        the port with timeout=0 and its rxPacket calls readPort in a loop until the reply is
        whole or isPacketTimeout (ROBOTIS-GIT/DynamixelSDK @2ded684dff05
        python/src/dynamixel_sdk/port_handler.py: readPort, Serial(timeout=0), getCurrentTime
        in ms; protocol2_packet_handler.py: rxPacket's `while True` loop): a busy poll that
        holds a core and, in Python, takes the GIL from the Diagram's thread for up to a switch
        interval (5 ms) at a time. Here an empty read waits (select, the GIL released) until a
        byte arrives or the packet timeout ends, then reads what came."""
        data = self.ser.read(length)
        if data or length <= 0:
            return data
        remaining_ms = self.packet_start_time + self.packet_timeout - self.getCurrentTime()
        if remaining_ms > 0:
            try:
                select.select([self.ser.fileno()], [], [], remaining_ms / 1000.0)
            except (OSError, ValueError, AttributeError):  # no file descriptor to wait on
                return data
            data = self.ser.read(length)
        return data


class _ServoBus:
    """The serial bus and everything done on it (see the module doc). Thread-safe: `post`,
    `note` and `snapshot` for the Diagram's thread; `cycle` and `close` hold the bus lock."""

    def __init__(self, config: DynamixelDriverConfig, geometry: StewartGeometry, clock, log):
        self._config = config
        self._geometry = geometry
        self._servo: DynamixelModel = dynamixel_model(config.model)
        self._ids = list(config.ids)
        self._clock = clock
        self._log = log
        self._backoff = ExponentialBackoff(
            config.reconnect_initial_delay, config.reconnect_max_delay
        )
        self._packet = sdk.PacketHandler(2.0)
        self._port: _TimedPortHandler | None = None
        self._write_group: sdk.GroupSyncWrite | None = None
        self._read_group: sdk.GroupSyncRead | None = None
        self._error_group: sdk.GroupSyncRead | None = None
        """None when the position read's block includes the Hardware Error Status."""
        self._ever_connected = False
        self._closed = False
        ranges = goal_ranges(self._servo, geometry.servo_limits, geometry.mirrored)
        self._expect = [
            ServoExpectation(goal_range=r, return_delay=config.return_delay_time) for r in ranges
        ]
        self._bus_lock = threading.Lock()
        self._lock = threading.Lock()
        self.status = DynamixelStatus()
        self._target: np.ndarray | None = None
        self._goals: np.ndarray | None = None
        self._ticks: np.ndarray | None = None
        self._reading = -1
        self._refusal: str = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------- the Diagram's side
    def post(self, ticks: np.ndarray) -> None:
        with self._lock:
            self._target = np.asarray(ticks, dtype=float)

    def note(self, **changes) -> None:
        with self._lock:
            self.status = dataclasses.replace(self.status, **changes)

    def snapshot(self):
        """(status, present ticks or None, reading counter, refusal text)."""
        with self._lock:
            return self.status, self._ticks, self._reading, self._refusal

    def start_thread(self) -> None:
        if self._thread is None and not self._closed:
            self._thread = threading.Thread(target=self._run, name="dynamixel-bus", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        notice = request_fifo(self._config.realtime_priority)
        if notice:
            self._log.log("priority", logging.WARNING, f"DynamixelDriver: {notice}")
            self._set(notice=notice)
        period = self._config.period
        next_time = time.monotonic()
        while not self._stop.is_set():
            self.cycle()
            next_time += period
            delay = next_time - time.monotonic()
            if delay < 0:
                next_time = time.monotonic()
            elif self._stop.wait(delay):
                return

    # ---------------------------------------------------------------- the bus
    def _set(self, **changes) -> None:
        with self._lock:
            self.status = dataclasses.replace(self.status, **changes)

    def _error(self, text: str, level=logging.WARNING, **changes) -> None:
        now = self._clock()
        self._log.log(text.split(":")[0], level, f"DynamixelDriver: {text}")
        self._set(last_error=text, last_error_time=now, **changes)

    def _comm_error(self, what: str, result: int) -> None:
        text = f"{what}: {self._packet.getTxRxResult(result)}"
        with self._lock:
            errors = self.status.comm_errors + 1
        self._error(text, comm_errors=errors, last_comm_error=text)

    def cycle(self) -> None:
        """One bus cycle: connect when due; else read positions and alarms, then write the
        goals unless that (or anything before) stopped the driver."""
        with self._bus_lock:
            if self._closed or self._refusal:
                return
            now = self._clock()
            with self._lock:
                self.status = dataclasses.replace(self.status, cycles=self.status.cycles + 1)
                target = None if self._target is None else self._target.copy()
                faulted = self.status.faulted
            try:
                if self._port is None:
                    if not faulted and self._backoff.ready(now):
                        self._connect(now)
                    return
                self._read_present(now)
                self._read_hardware_errors()
                with self._lock:
                    faulted = self.status.faulted
                if not faulted and target is not None:
                    self._write_goals(target)
            except (*PORT_ERRORS, TypeError) as error:
                # TypeError: the sdk indexes a None packet when the port dies mid-read.
                self._port_failed(now, error)

    def _connect(self, now: float) -> None:
        port = _TimedPortHandler(self._config.port)
        try:
            opened = port.openPort() and port.setBaudRate(self._config.baudrate)
            if not opened:
                raise serial.SerialException(f"baud rate {self._config.baudrate} refused")
        except (*PORT_ERRORS, ValueError) as error:
            wait = self._backoff.failed(now)
            message = f"cannot open {self._config.port!r}: {error}"
            self._log.log(
                "open", logging.ERROR, f"DynamixelDriver: {message}; retry in {wait:.2g} s"
            )
            with self._lock:
                failures = self.status.open_failures + 1
            self._set(connected=False, open_failures=failures, last_error=message,
                      last_error_time=now)  # fmt: skip
            return
        latency = self._config.latency_timer_ms or usb_latency_timer_ms(self._config.port)
        if latency is None:
            latency = SDK_LATENCY_TIMER_MS
        elif latency >= 16:
            self._log.log(
                "latency",
                logging.WARNING,
                f"DynamixelDriver: {self._config.port} has a USB latency timer of {latency:g} ms"
                " (the FTDI default): every reply waits for it. Set it to 1 ms: echo 1 | sudo"
                " tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer",
            )
        port.latency_timer_ms = latency
        port.return_delay = self._config.return_delay_time
        self._port = port
        self._backoff.succeeded()
        n = self._servo.position_bytes
        self._write_group = sdk.GroupSyncWrite(
            port, self._packet, self._servo.addr_goal_position, n
        )
        position, error = self._servo.addr_present_position, self._servo.addr_hardware_error_status
        start, end = min(position, error), max(position + n, error + 1)
        if end - start <= 16:  # one block for both (XL-320: 14 bytes)
            self._read_group, self._error_group = self._sync_read(start, end - start), None
        else:
            self._read_group = self._sync_read(position, n)
            self._error_group = self._sync_read(error, 1)
        with self._lock:
            reconnects = self.status.reconnects + (1 if self._ever_connected else 0)
        self._ever_connected = True
        timeout = read_timeout_ms(
            baudrate=self._config.baudrate,
            packet_bytes=6 * (11 + n),
            return_delay=self._config.return_delay_time,
            latency_timer_ms=latency,
            servos=6,
        )
        self._set(connected=True, reconnects=reconnects, latency_timer_ms=latency,
                  read_timeout_ms=timeout, verified=False, ramping=False)  # fmt: skip
        self._verify()
        if self._refusal:
            return
        if not self._read_present(now):
            self._start_fault("no positions read after connecting")
            return
        self._goals = self._ticks.astype(float)
        self._set(ramping=True)
        self._read_hardware_errors()  # an alarm already raised: no torque at all
        if self._config.torque_on_start and not self.status.faulted:
            self._enable_torque()

    def _sync_read(self, address: int, length: int) -> sdk.GroupSyncRead:
        group = sdk.GroupSyncRead(self._port, self._packet, address, length)
        for servo_id in self._ids:
            group.addParam(servo_id)
        return group

    def _read_register(self, servo_id: int, register: Register) -> int:
        reads = {1: self._packet.read1ByteTxRx, 2: self._packet.read2ByteTxRx,
                 4: self._packet.read4ByteTxRx}  # fmt: skip
        for _attempt in range(3):  # a lost reply is not a mismatch
            value, result, _error = reads[register.size](self._port, servo_id, register.address)
            if result == sdk.COMM_SUCCESS:
                break
        if result != sdk.COMM_SUCCESS:
            raise ServoConfigurationError(
                f"servo id {servo_id}: {register.name} not read: "
                f"{self._packet.getTxRxResult(result)}"
            )
        return int(value)

    def _write_register(self, servo_id: int, register: Register, value: int) -> str:
        writes = {1: self._packet.write1ByteTxRx, 2: self._packet.write2ByteTxRx,
                  4: self._packet.write4ByteTxRx}  # fmt: skip
        result, error = writes[register.size](self._port, servo_id, register.address, value)
        if result != sdk.COMM_SUCCESS:
            return f"id {servo_id}: {register.name}: {self._packet.getTxRxResult(result)}"
        if error & 0x7F:
            return f"id {servo_id}: {register.name}: {self._packet.getRxPacketError(error)}"
        return ""

    def _verify(self) -> None:
        """Reads every servo's checked registers; configures or refuses on a mismatch."""
        try:
            problems = self._mismatches()
            if problems and self._config.configure:
                self._set_torque(False)
                failed = [
                    text
                    for servo_id, expect in zip(self._ids, self._expect, strict=True)
                    for register, value in expect.writes(self._servo)
                    if (text := self._write_register(servo_id, register, value))
                ]
                self._log.log("configure", logging.WARNING,
                              "DynamixelDriver: configured: " + "; ".join(problems))  # fmt: skip
                problems = failed + self._mismatches()
        except ServoConfigurationError as error:
            problems = [str(error)]
        if problems:
            text = (
                "refusing to drive the servos: " + "; ".join(problems)
                + ("" if self._config.configure else " (configure: true writes the settings)")
            )  # fmt: skip
            self._log.log("verify", logging.ERROR, f"DynamixelDriver: {text}")
            with self._lock:
                self._refusal = text
                self.status = dataclasses.replace(self.status, fault=text, last_error=text)
            return
        self._set(verified=True)

    def _mismatches(self) -> list[str]:
        problems = []
        for servo_id, expect in zip(self._ids, self._expect, strict=True):
            values = {
                register.name: self._read_register(servo_id, register)
                for register in registers_to_verify(self._servo)
            }
            problems += servo_mismatches(self._servo, servo_id, values, expect)
        return problems

    def _set_torque(self, enable: bool) -> list[str]:
        """Writes Torque Enable to every servo; returns the errors (empty on success)."""
        register = Register("Torque Enable", self._servo.addr_torque_enable, 1)
        errors = [self._write_register(i, register, int(enable)) for i in self._ids]
        return [e for e in errors if e]

    def _enable_torque(self) -> None:
        errors = self._set_torque(True)
        if errors:
            self._set_torque(False)  # none powered beside a limp one
            self._start_fault(f"torque enable failed: {'; '.join(errors)}; torque off on all")
            self._set(torque_enabled=False)
            return
        self._set(torque_enabled=True)
        watchdog = self._servo.bus_watchdog_register
        if watchdog is not None and self._config.bus_watchdog > 0:
            units = max(1, round(self._config.bus_watchdog / 0.02))
            for servo_id in self._ids:
                self._write_register(servo_id, watchdog, 0)  # clear a tripped watchdog
                if text := self._write_register(servo_id, watchdog, units):
                    self._error(f"bus watchdog: {text}")

    def _start_fault(self, reason: str) -> None:
        """Latches the fault: every servo is sent its present position once (the plate stops
        where it is), then no goal again."""
        with self._lock:
            if self.status.faulted:
                return
            self.status = dataclasses.replace(self.status, fault=reason, ramping=False)
        self._log.log("fault", logging.ERROR, f"DynamixelDriver: FAULT STOP: {reason}")
        if self._ticks is not None and self._port is not None and self.status.torque_enabled:
            with contextlib.suppress(*PORT_ERRORS, TypeError):
                self._send(self._ticks)
        self._set(last_error=f"fault stop: {reason}", last_error_time=self._clock())

    def _send(self, goals) -> int:
        group = self._write_group
        group.clearParam()
        n = self._servo.position_bytes
        for servo_id, tick in zip(self._ids, goals, strict=True):
            group.addParam(servo_id, list(round(float(tick)).to_bytes(n, "little")))
        return group.txPacket()

    def _write_goals(self, target: np.ndarray) -> None:
        with self._lock:
            ramping = self.status.ramping
            torque = self.status.torque_enabled
        if not torque or self._goals is None:
            return
        if ramping:
            step = ticks_per_cycle(self._servo, self._config.start_speed_deg_s,
                                   self._config.period)  # fmt: skip
            goals = step_toward(self._goals, target, step)
            ramping = not np.array_equal(goals, target)
        else:
            goals = target
        result = self._send(goals)
        if result != sdk.COMM_SUCCESS:
            self._comm_error("sync write", result)
            return
        self._goals = goals
        with self._lock:
            self.status = dataclasses.replace(
                self.status, sync_writes=self.status.sync_writes + 1, ramping=ramping
            )

    def _read_present(self, now: float) -> bool:
        n = self._servo.position_bytes
        address = self._servo.addr_present_position
        result = self._read_group.txRxPacket()
        if result != sdk.COMM_SUCCESS:
            self._comm_error("sync read", result)
            with self._lock:
                failed = self.status.failed_reads_in_row + 1
            self._set(failed_reads_in_row=failed)
            if failed >= self._config.max_failed_reads:
                self._start_fault(f"{failed} sync reads failed in a row")
            return False
        ticks = np.array([self._read_group.getData(i, address, n) for i in self._ids], float)
        with self._lock:
            self._ticks = ticks
            self._reading += 1
            self.status = dataclasses.replace(
                self.status,
                sync_reads_ok=self.status.sync_reads_ok + 1,
                failed_reads_in_row=0,
                last_measurement_time=now,
            )
        return True

    def _read_hardware_errors(self) -> None:
        address = self._servo.addr_hardware_error_status
        group = self._error_group
        if group is None:  # read with the positions
            group = self._read_group
            if self.status.failed_reads_in_row:
                return
        else:
            result = group.txRxPacket()
            if result != sdk.COMM_SUCCESS:
                self._comm_error("hardware error read", result)
                return
        values = tuple(int(group.getData(i, address, 1)) for i in self._ids)
        texts = tuple(self._servo.describe_hardware_error(v) for v in values)
        self._set(hardware_errors=values, hardware_error_text=texts)
        if any(values):
            described = "; ".join(
                f"id {i}: {t}" for i, t in zip(self._ids, texts, strict=True) if t
            )
            self._error(f"hardware error: {described}", logging.ERROR)
            self._start_fault(f"hardware error alarm: {described}")

    def _port_failed(self, now: float, error: Exception) -> None:
        self._disconnect()
        wait = self._backoff.failed(now)
        message = f"port {self._config.port!r} failed: {error}"
        self._log.log("port", logging.ERROR, f"DynamixelDriver: {message}; retry in {wait:.2g} s")
        self._set(connected=False, torque_enabled=False, ramping=False, last_error=message,
                  last_error_time=now)  # fmt: skip

    def _disconnect(self) -> None:
        if self._port is not None:
            with contextlib.suppress(*PORT_ERRORS, AttributeError):
                self._port.closePort()
        self._port = None
        self._write_group = self._read_group = self._error_group = None

    # ----------------------------------------------------------------- closing
    def close(self) -> None:
        """Stops the worker; homes (not after a fault), torque off, port closed."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with self._bus_lock:
            if self._port is not None and not self._closed:
                status = self.status
                try:
                    if (self._config.home_on_exit and status.torque_enabled
                            and not status.faulted):  # fmt: skip
                        self._go_home()
                    if self._config.torque_off_on_exit:
                        watchdog = self._servo.bus_watchdog_register
                        if watchdog is not None and self._config.bus_watchdog > 0:
                            for servo_id in self._ids:
                                self._write_register(servo_id, watchdog, 0)
                        errors = self._set_torque(False)
                        if errors:
                            self._log.log("exit", logging.ERROR,
                                          f"DynamixelDriver: torque off: {errors[-1]}")  # fmt: skip
                except (*PORT_ERRORS, TypeError) as error:
                    self._log.log("exit", logging.ERROR, f"DynamixelDriver: on exit: {error}")
            self._disconnect()
            self._closed = True

    def _go_home(self) -> None:
        """Ramps the goals to the home pose's at ``home_speed_deg_s``, then reads until every
        servo is within ``home_tolerance_deg`` or ``home_timeout`` passes."""
        R, p = self._geometry.home_pose
        angles = np.asarray(inverse_kinematics(self._geometry, R, p).angles)
        home = angles_to_ticks(self._servo.ticks, angles, self._geometry.mirrored).astype(float)
        goals = self._goals if self._goals is not None else self._ticks
        step = ticks_per_cycle(self._servo, self._config.home_speed_deg_s, self._config.period)
        while True:
            goals = step_toward(goals, home, step)
            if self._send(goals) != sdk.COMM_SUCCESS:
                self._log.log("exit", logging.ERROR, "DynamixelDriver: home on exit: write failed")
                return
            if np.array_equal(goals, home):
                break
            time.sleep(self._config.period)
        self._goals = goals
        ticks_per_rad = self._servo.ticks.ticks_per_rad
        tolerance = math.radians(self._config.home_tolerance_deg) * ticks_per_rad
        n = self._servo.position_bytes
        address = self._servo.addr_present_position
        deadline = time.monotonic() + self._config.home_timeout
        while True:
            if self._read_group.txRxPacket() == sdk.COMM_SUCCESS:
                present = np.array([self._read_group.getData(i, address, n) for i in self._ids])
                if np.all(np.abs(present - home) <= tolerance):
                    return
            if time.monotonic() >= deadline:
                self._log.log("exit", logging.WARNING,
                              f"DynamixelDriver: not home {self._config.home_timeout:g} s"
                              " after the ramp on exit")  # fmt: skip
                return
            time.sleep(0.01)


class DynamixelDriver(LeafSystem):
    """Six Dynamixel servos driven by angle, measured back through FK (see module doc)."""

    def __init__(
        self,
        *,
        config: DynamixelDriverConfig | None = None,
        geometry: StewartGeometry | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        self._config = (config or DynamixelDriverConfig()).validate()
        self._geometry = geometry or StewartGeometry.sprk()
        self._servo: DynamixelModel = dynamixel_model(self._config.model)
        self._clock = clock
        log = RateLimitedLog(_logger, period=self._config.log_period, clock=clock)
        self._log = log
        self._bus = _ServoBus(self._config, self._geometry, clock, log)

        R, p = self._geometry.home_pose
        X_home = np.eye(4)
        X_home[:3, 3] = p
        angles = np.asarray(inverse_kinematics(self._geometry, R, p).angles)
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(_Measured(X_home, angles, DynamixelStatus()))
        )
        self._command_port = self.DeclareVectorInputPort("servo_angles_commanded", 6)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=self._config.period, offset_sec=0.0, update=self._update
        )
        ticket = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort(
            "X_BP_measured",
            alloc=lambda: AbstractValue.Make(RigidTransform()),
            calc=self._calc_pose,
            prerequisites_of_calc=ticket,
        )
        self.DeclareVectorOutputPort(
            "servo_angles_measured", 6, self._calc_angles, prerequisites_of_calc=ticket
        )
        self.DeclareAbstractOutputPort(
            "status",
            alloc=lambda: AbstractValue.Make(DynamixelStatus()),
            calc=self._calc_status,
            prerequisites_of_calc=ticket,
        )

    # ------------------------------------------------------------------- lifecycle
    @property
    def config(self) -> "DynamixelDriverConfig":
        return self._config

    def close(self) -> None:
        """Stops the bus worker, homes the servos at bounded speed (``home_on_exit``, not
        after a fault), disables torque (``torque_off_on_exit``) and closes the port;
        idempotent. Call it when the Diagram no longer runs."""
        self._bus.close()

    def __enter__(self) -> "DynamixelDriver":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------------- events
    def _update(self, context, state) -> None:
        measured: _Measured = context.get_abstract_state(self._state_index).get_value()
        self._post_command(context)
        if self._config.bus_thread:
            self._bus.start_thread()
        else:
            self._bus.cycle()
        status, ticks, reading, refusal = self._bus.snapshot()
        if refusal:
            raise ServoConfigurationError(f"DynamixelDriver on {self._config.port}: {refusal}")
        X_BP, angles = measured.X_BP, measured.angles
        if ticks is not None and reading != measured.reading:
            angles = ticks_to_angles(self._servo.ticks, ticks, self._geometry.mirrored)
            try:
                X_BP = forward_kinematics(self._geometry, angles, measured.X_BP).X_BP
            except ForwardKinematicsError as error:
                self._log.log("fk", logging.WARNING, f"DynamixelDriver: {error}")
                self._bus.note(
                    fk_failures=status.fk_failures + 1,
                    last_error=f"forward kinematics: {error}",
                    last_error_time=self._clock(),
                )
                status = self._bus.snapshot()[0]
        state.get_mutable_abstract_state(self._state_index).set_value(
            _Measured(X_BP, angles, status, reading)
        )

    def _post_command(self, context) -> None:
        if not self._command_port.HasValue(context):
            return
        angles = self._command_port.Eval(context)
        try:
            ticks = angles_to_ticks(
                self._servo.ticks,
                angles,
                self._geometry.mirrored,
                limits=tuple(self._geometry.servo_limits),
            )
        except ValueError as error:
            self._log.log("command", logging.WARNING, f"DynamixelDriver: {error}")
            status = self._bus.snapshot()[0]
            self._bus.note(
                rejected_commands=status.rejected_commands + 1,
                last_error=f"command refused: {error}",
                last_error_time=self._clock(),
            )
            return
        self._bus.post(ticks)

    # --------------------------------------------------------------------- outputs
    def _measured(self, context) -> "_Measured":
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_pose(self, context, output) -> None:
        X = self._measured(context).X_BP
        output.set_value(RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3]))

    def _calc_angles(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._measured(context).angles)

    def _calc_status(self, context, output) -> None:
        output.set_value(self._measured(context).status)
