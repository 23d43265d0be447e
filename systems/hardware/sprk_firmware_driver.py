"""SprkFirmwareDriver: drives the SPRK through its stock firmware's serial protocol.

Input ``X_BP_commanded`` (abstract RigidTransform): pose of the top plate P in the base B,
metres, already limited to the safe workspace upstream. A periodic unrestricted update
(``poll_period``, default 1 ms) maps it to the firmware's frame (analysis/hardware/sprk_firmware.py:
nearest 0.01 in / 1 deg, pitch and yaw sign-flipped, clamped to the protocol's range, never
the wrapping code) and writes the frame in ONE write when it changed, at most
``max_rate_hz`` (default 300 Hz), plus a keep-alive resend of the last frame
``keepalive_period`` s after the last write (default 3 ms: a continuous stream).

Keep-alives (``keepalive_thread``, default on): the update writes every frame it decides
(home, a change, a forced resend) at once; the keep-alives go from the driver's own thread
(analysis/hardware/keepalive_writer.py `KeepaliveWriter`), on a deadline ``keepalive_period``
after the last write, so the stream does not wait for the Diagram's 1 ms poll grid nor for
a Diagram tick that runs late. The thread only repeats the frame the update last wrote; the
update folds its counts into the state. ``realtime_priority`` > 0 asks for SCHED_FIFO for
that thread (a warning, and ``status.notice``, when not permitted). With
``keepalive_thread: false`` the update writes the keep-alives itself on its polls (needed
with a simulated clock; deterministic tests use it).

Outputs:

* ``X_BP_measured`` (abstract RigidTransform): the firmware gives no feedback, so this is the
  pose the firmware was last told, decoded from the last frame written, as our model of the
  firmware places the plate (`FirmwareModel.platform_pose`: exactly the told pose for pure
  translations and single-axis rotations). Home before any frame.
* ``servo_angles_measured`` (BasicVector 6, rad, DESIGN.md's convention): the servo angles
  the firmware computes for that frame (held when the model finds no solution).
* ``status`` (abstract `SprkSerialStatus`).

Faults: a port that cannot be opened or fails while writing is closed and reopened with
exponential back-off; meanwhile commands are held (on reconnection the latest command is
sent at once), the error is in ``status`` and in a rate-limited log, and nothing raises into
the Diagram. A non-finite command is refused (counted) and the last command held.
Homes (``h``) on the first connection (``home_on_start``) and in `close()`
(``home_on_exit``).

State: what the outputs show and what decides the next frame (the last frame, the status,
the send policy's `FrameScheduler`) is the Context's abstract state, advanced by the
update. The serial port and its reconnection back-off belong to the system (an outside
resource, not simulation state): run one live Context at a time. A poll that writes nothing
and changes nothing returns EventStatus.DidNothing; when no other system's unrestricted
update falls due at the same instant, Drake then leaves the state (and every cache computed
from it) untouched, which is most polls (tests/systems/hardware/test_sprk_firmware_driver.py
shows it).
"""

import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable

import numpy as np
import serial
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from dwellcam.analysis.common.config import Config, setting
from dwellcam.analysis.hardware.keepalive_writer import KeepaliveWriter
from dwellcam.analysis.hardware.rate_limited_log import RateLimitedLog
from dwellcam.analysis.hardware.reconnect import (
    PORT_ERRORS,
    ExponentialBackoff,
    check_backoff_fields,
)
from dwellcam.analysis.hardware.sprk_firmware import (
    BAUDRATE,
    HOME_FRAME,
    FirmwareModel,
    FrameScheduler,
    decode_frame,
    quantise_offsets,
)
from dwellcam.analysis.platform.kinematics import (
    StewartGeometry,
    inverse_kinematics,
    offsets_from_pose,
)

_logger = logging.getLogger(__name__)


@dataclasses.dataclass
class SprkFirmwareDriverConfig(Config):
    """Serial port and send policy for the stock SPRK firmware."""

    port: str = setting("/dev/ttyUSB0", min_length=1)
    """Device path or pyserial URL (e.g. 'socket://host:port', 'loop://')."""
    baudrate: int = setting(BAUDRATE, low=1)
    """The stock firmware reads 57600 8N1."""
    poll_period: float = setting(0.001, above=0, unit="s")
    """s between looks at the input."""
    max_rate_hz: float = setting(300.0, above=0, unit="Hz")
    """Frames per second at most for changes. With ``keepalive_period`` below one period,
    the frame streams continuously at this rate: the least garbage the stock firmware lets
    through, over its possible loop periods (tests/analysis/hardware/
    test_sprk_firmware_reader.py; README, "Residual risk of the stock firmware")."""
    keepalive_period: float = setting(0.003, low=0, unit="s")
    """s after the last frame before an unchanged one is resent; 0 disables."""
    keepalive_thread: bool = True
    """Keep-alives from the driver's own thread on their own deadline (see the module doc);
    false: from the update's polls (required when ``clock`` is not a wall clock)."""
    realtime_priority: int = setting(0, low=0, high=99)
    """SCHED_FIFO priority for the keep-alive thread (Linux; needs CAP_SYS_NICE or an rtprio
    limit, warns otherwise); 0: normal scheduling."""
    home_on_start: bool = True
    home_on_exit: bool = True
    write_timeout: float = setting(0.05, above=0, unit="s")
    """s a write may block before the port counts as failed."""
    reconnect_initial_delay: float = setting(0.1, above=0, unit="s")
    reconnect_max_delay: float = setting(5.0, above=0, unit="s")
    log_period: float = setting(1.0, above=0, unit="s")

    def cross_check(self, source: str) -> None:
        super().cross_check(source)
        check_backoff_fields(self, source, "reconnect")


@dataclasses.dataclass(frozen=True)
class SprkSerialStatus:
    """Health of the serial link (a frozen snapshot)."""

    connected: bool = False
    port: str = ""
    frames_written: int = 0
    pose_frames: int = 0
    home_frames: int = 0
    keepalive_frames: int = 0
    clamped_frames: int = 0
    """Frames in which at least one value was clamped to the protocol's range."""
    rejected_commands: int = 0
    """Polls whose command could not be encoded (non-finite); the last command was held."""
    write_errors: int = 0
    open_failures: int = 0
    reconnects: int = 0
    last_error: str = ""
    last_error_time: float = math.nan
    last_frame: bytes = b""
    last_frame_time: float = math.nan
    """s, the driver's clock."""
    notice: str = ""
    """Why the requested real-time priority was not granted ("" otherwise)."""
    model_reachable: bool = True
    """False when the firmware model found no servo solution for the last frame."""

    def __deepcopy__(self, memo) -> "SprkSerialStatus":
        return self


@dataclasses.dataclass(frozen=True)
class _Told:
    """The abstract state: what the firmware was last told, the link's status and when the
    next frame may go (the send policy's own state)."""

    X_BP: np.ndarray
    servo_angles: np.ndarray
    status: SprkSerialStatus
    scheduler: FrameScheduler
    ever_connected: bool = False
    """The port was open once (then the start's home frame went, or was not asked for)."""
    thread_keepalives: int = 0
    """The keep-alive thread's count already folded into ``status``."""

    def __deepcopy__(self, memo) -> "_Told":
        return self


class SprkFirmwareDriver(LeafSystem):
    """Platform driver for the stock SPRK firmware over a serial port (see module doc)."""

    def __init__(
        self,
        *,
        config: SprkFirmwareDriverConfig | None = None,
        geometry: StewartGeometry | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        self._config = (config or SprkFirmwareDriverConfig()).validate()
        self._geometry = geometry or StewartGeometry.sprk()
        self._model = FirmwareModel(self._geometry)
        self._clock = clock
        self._log = RateLimitedLog(_logger, period=self._config.log_period, clock=clock)
        self._serial: serial.SerialBase | None = None
        self._backoff = ExponentialBackoff(
            self._config.reconnect_initial_delay, self._config.reconnect_max_delay
        )
        self._closed = False
        self._threaded = self._config.keepalive_thread and self._config.keepalive_period > 0
        self._writer = KeepaliveWriter(
            keepalive_period=self._config.keepalive_period,
            clock=clock,
            realtime_priority=self._config.realtime_priority,
            name="sprk-keepalive",
        )

        R_home, p_home = self._geometry.home_pose
        home_angles = np.asarray(inverse_kinematics(self._geometry, R_home, p_home).angles)
        X_home = np.eye(4)
        X_home[:3, 3] = p_home
        scheduler = FrameScheduler(  # with the thread, the update decides no keep-alive
            max_rate_hz=self._config.max_rate_hz,
            keepalive_period=0.0 if self._threaded else self._config.keepalive_period,
        )
        initial = _Told(X_home, home_angles, SprkSerialStatus(port=self._config.port), scheduler)
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(initial))

        self._command_port = self.DeclareAbstractInputPort(
            "X_BP_commanded", AbstractValue.Make(RigidTransform())
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=self._config.poll_period, offset_sec=0.0, update=self._update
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
            alloc=lambda: AbstractValue.Make(SprkSerialStatus()),
            calc=self._calc_status,
            prerequisites_of_calc=ticket,
        )

    # ------------------------------------------------------------------- lifecycle
    @property
    def config(self) -> "SprkFirmwareDriverConfig":
        return self._config

    def close(self) -> None:
        """Stops the keep-alive thread, homes the platform (``home_on_exit``) and closes the
        port; idempotent."""
        self._writer.stop()
        if self._serial is not None and self._config.home_on_exit and not self._closed:
            try:
                self._serial.write(HOME_FRAME)
            except PORT_ERRORS as error:
                self._log.log("exit", logging.ERROR, f"SprkFirmwareDriver: home on exit: {error}")
        self._disconnect()
        self._closed = True

    def __enter__(self) -> "SprkFirmwareDriver":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _disconnect(self) -> None:
        self._writer.detach()
        if self._serial is not None:
            with contextlib.suppress(*PORT_ERRORS):
                self._serial.close()
        self._serial = None

    def _connect(self, now: float, told: _Told) -> "_Told":
        """Opens the port; on a reconnection the next frame is resent even if unchanged (the
        firmware may have missed frames meanwhile)."""
        status = told.status
        try:
            self._serial = serial.serial_for_url(
                self._config.port,
                baudrate=self._config.baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=0,
                write_timeout=self._config.write_timeout,
            )
        except (*PORT_ERRORS, ValueError) as error:
            self._serial = None
            wait = self._backoff.failed(now)
            message = f"cannot open {self._config.port!r}: {error}"
            self._log.log(
                "open", logging.ERROR, f"SprkFirmwareDriver: {message}; retry in {wait:.2g} s"
            )
            status = dataclasses.replace(
                status,
                connected=False,
                open_failures=status.open_failures + 1,
                last_error=message,
                last_error_time=now,
            )
            return dataclasses.replace(told, status=status)
        self._backoff.succeeded()
        self._writer.attach(self._serial)
        if self._threaded:
            self._writer.start()
        scheduler = told.scheduler
        if told.ever_connected:
            scheduler = scheduler.forced()
            self._log.log(
                "open", logging.WARNING, f"SprkFirmwareDriver: reconnected to {self._config.port!r}"
            )
        status = dataclasses.replace(
            status, connected=True, reconnects=status.reconnects + told.ever_connected
        )
        return dataclasses.replace(told, status=status, scheduler=scheduler)

    # ---------------------------------------------------------------------- events
    def _update(self, context, state):
        before: _Told = context.get_abstract_state(self._state_index).get_value()
        if self._closed:
            return EventStatus.DidNothing()
        now = self._clock()
        told = before
        if self._threaded and self._serial is not None:
            told = self._fold_thread(now, told)
        if self._serial is None and self._backoff.ready(now):
            told = self._connect(now, told)
        frame, kind, quantised = None, None, None
        if self._serial is not None:
            if not told.ever_connected:
                told = dataclasses.replace(told, ever_connected=True)
                if self._config.home_on_start:
                    frame, kind = HOME_FRAME, "home"
            if frame is None and self._command_port.HasValue(context):
                quantised, told = self._quantised_command(context, now, told)
            candidate = quantised.command.frame() if quantised is not None else None
            if frame is None:
                frame = candidate if candidate is not None else told.scheduler.last_frame
                if frame is not None:
                    kind = told.scheduler.decide(now, frame)
                    if kind is None:
                        frame = None
        if frame is not None:
            told = self._write(now, frame, kind, quantised, told)
        elif told is before:
            # Nothing written and nothing to report (most polls): see the class docstring.
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(self._state_index).set_value(told)
        return EventStatus.Succeeded()

    def _quantised_command(self, context, now: float, told: _Told):
        """(the guarded command quantised to the protocol, or None when it cannot be encoded
        (counted and logged), the state)."""
        X_BP = self._command_port.Eval(context)
        offsets = offsets_from_pose(self._geometry, X_BP.rotation().matrix(), X_BP.translation())
        try:
            return quantise_offsets(offsets), told
        except ValueError as error:
            self._log.log("command", logging.WARNING, f"SprkFirmwareDriver: {error}")
            status = dataclasses.replace(
                told.status,
                rejected_commands=told.status.rejected_commands + 1,
                last_error=f"command refused: {error}",
                last_error_time=now,
            )
            return None, dataclasses.replace(told, status=status)

    def _fold_thread(self, now: float, told: _Told) -> "_Told":
        """The keep-alive thread's writes, failure and notice since the last update, into the
        state (a failed keep-alive is a failed write: disconnect and retry)."""
        counts = self._writer.counts()
        new = counts.keepalive_frames - told.thread_keepalives
        if not new and counts.notice == told.status.notice and not counts.error:
            return told
        if counts.notice != told.status.notice:
            self._log.log("priority", logging.WARNING, f"SprkFirmwareDriver: {counts.notice}")
        status = told.status
        home = status.last_frame == HOME_FRAME
        status = dataclasses.replace(
            status,
            frames_written=status.frames_written + new,
            pose_frames=status.pose_frames + new * (not home),
            home_frames=status.home_frames + new * home,
            keepalive_frames=status.keepalive_frames + new,
            last_frame_time=counts.last_write_time if new else status.last_frame_time,
            notice=counts.notice,
        )
        told = dataclasses.replace(told, status=status, thread_keepalives=counts.keepalive_frames)
        return self._write_failed(now, counts.error, told) if counts.error else told

    def _write_failed(self, now: float, error, told: _Told) -> "_Told":
        self._disconnect()
        wait = self._backoff.failed(now)
        message = f"write to {self._config.port!r} failed: {error}"
        self._log.log(
            "write", logging.ERROR, f"SprkFirmwareDriver: {message}; retry in {wait:.2g} s"
        )
        status = told.status
        return dataclasses.replace(
            told,
            scheduler=told.scheduler.forced(),
            thread_keepalives=self._writer.counts().keepalive_frames,
            status=dataclasses.replace(
                status,
                connected=False,
                write_errors=status.write_errors + 1,
                last_error=message,
                last_error_time=now,
            ),
        )

    def _write(self, now, frame, kind, quantised, told: _Told) -> "_Told":
        status = told.status
        try:
            written = self._writer.write(frame, now)  # one write per frame
            if written != len(frame):
                raise serial.SerialException(f"wrote {written} of {len(frame)} bytes")
        except PORT_ERRORS as error:
            return self._write_failed(now, error, told)
        scheduler = told.scheduler.sent(now, frame, kind)
        command = decode_frame(frame)
        if frame == told.status.last_frame:
            X_BP, angles, reachable = told.X_BP, told.servo_angles, told.status.model_reachable
        else:
            pose = self._model.platform_pose(command)
            X_BP = np.eye(4)
            X_BP[:3, :3], X_BP[:3, 3] = pose.R_BP, pose.p_BP
            reachable = pose.reachable
            angles = pose.servo_angles if reachable else told.servo_angles
        clamped = (
            quantised is not None
            and kind in ("change", "forced")
            and frame == quantised.command.frame()
            and quantised.any_clamped
        )
        status = dataclasses.replace(
            status,
            frames_written=status.frames_written + 1,
            pose_frames=status.pose_frames + (frame != HOME_FRAME),
            home_frames=status.home_frames + (frame == HOME_FRAME),
            keepalive_frames=status.keepalive_frames + (kind == "keepalive"),
            clamped_frames=status.clamped_frames + bool(clamped),
            last_frame=frame,
            last_frame_time=now,
            model_reachable=reachable,
        )
        return dataclasses.replace(
            told, X_BP=X_BP, servo_angles=angles, status=status, scheduler=scheduler
        )

    # --------------------------------------------------------------------- outputs
    def _told(self, context) -> "_Told":
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_pose(self, context, output) -> None:
        X = self._told(context).X_BP
        output.set_value(RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3]))

    def _calc_angles(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._told(context).servo_angles)

    def _calc_status(self, context, output) -> None:
        output.set_value(self._told(context).status)
