"""DvrkSocketMtm: the dVRK master (MTM) and camera pedal from sawSocketStreamer over UDP.

The system binds non-blocking UDP sockets (the pose stream, and optionally a separate
pedal/button stream) when it is constructed, and drains them in a periodic unrestricted
update (default every 1 ms). Every datagram goes through the pure `MtmStreamFilter`
(analysis/dvrk_stream.py: validation, watchdog, pedal debounce), which is the system's
abstract state. Arrival times come from the receiver's monotonic clock (``clock``,
time.monotonic by default), not from the Context time: the watchdog measures real packet
arrival, which is what matters when the Diagram runs against hardware.

Ports (outputs only):

* ``X_MwM`` (abstract RigidTransform): pose of the MTM tip M in the MTM world Mw, metres;
  the last accepted pose (identity before the first).
* ``camera_pedal`` (BasicVector 1): 1.0 pressed, 0.0 released; released whenever
  ``valid`` is 0 or since a watchdog trip until the pedal is pressed again.
* ``valid`` (BasicVector 1): 1.0 while fresh poses arrive (within ``watchdog_timeout``).
* ``status`` (abstract `MtmStatus`): counters per rejection reason, last error, time of the
  last fresh pose (receiver clock).

Bad input never raises: rejections are counted and logged (Python logging, rate-limited).
The sockets belong to the system, not to a Context: run one live Context at a time. Call
`close()` (or use the system as a context manager) to release the ports.
"""

import contextlib
import dataclasses
import logging
import socket
import time
from collections.abc import Callable

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from dwellcam.analysis.dvrk_stream import (
    MtmStatus,
    MtmStreamConfig,
    MtmStreamFilter,
    parse_udp_address,
)
from dwellcam.analysis.rate_limited_log import RateLimitedLog

_logger = logging.getLogger(__name__)


@dataclasses.dataclass
class DvrkSocketMtmConfig(MtmStreamConfig):
    """Where to listen, how often to poll, and the stream filter's settings (inherited from
    `MtmStreamConfig`: pose_command, button_event, watchdog_timeout, ...)."""

    pose_address: str = "127.0.0.1:10000"
    """'host:port' to bind for the pose stream (port 0: an ephemeral port, for tests)."""
    button_address: str | None = None
    """'host:port' for a separate pedal stream; None when the pedal events come on the pose
    port."""
    poll_period: float = 0.001
    """s between socket polls."""
    max_datagrams_per_poll: int = 1000
    """Bounds the work of one poll under a flood; the rest waits for the next poll."""
    receive_buffer_bytes: int = 1 << 20
    """SO_RCVBUF asked for each socket."""
    log_period: float = 1.0
    """s: at most one log line per kind of problem per period."""

    def validate(self, *, source: str = "DvrkSocketMtmConfig") -> "DvrkSocketMtmConfig":
        super().validate(source=source)
        parse_udp_address(self.pose_address, field=f"{source}: field 'pose_address'")
        if self.button_address is not None:
            parse_udp_address(self.button_address, field=f"{source}: field 'button_address'")
        if not (isinstance(self.poll_period, (int, float)) and 0 < self.poll_period <= 1.0):
            raise ValueError(
                f"{source}: field 'poll_period' must be in (0, 1] s, got {self.poll_period!r}"
            )
        if not (isinstance(self.max_datagrams_per_poll, int) and self.max_datagrams_per_poll > 0):
            raise ValueError(
                f"{source}: field 'max_datagrams_per_poll' must be an integer > 0, "
                f"got {self.max_datagrams_per_poll!r}"
            )
        return self

    def stream_config(self) -> MtmStreamConfig:
        names = {f.name for f in dataclasses.fields(MtmStreamConfig)}
        return MtmStreamConfig(**{n: getattr(self, n) for n in names})


def _open_socket(address: str, buffer_bytes: int) -> socket.socket:
    host, port = parse_udp_address(address)
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, buffer_bytes)
        sock.bind((host, port))
        sock.setblocking(False)
    except OSError as error:
        sock.close()
        raise OSError(f"DvrkSocketMtm: cannot bind UDP {address!r}: {error}") from error
    return sock


class DvrkSocketMtm(LeafSystem):
    """MTM pose, camera pedal and validity from sawSocketStreamer UDP datagrams."""

    def __init__(
        self,
        *,
        config: DvrkSocketMtmConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        self._config = (config or DvrkSocketMtmConfig()).validate()
        self._clock = clock
        self._log = RateLimitedLog(_logger, period=self._config.log_period, clock=clock)
        self._sockets: list[tuple[str, socket.socket]] = [
            ("pose", _open_socket(self._config.pose_address, self._config.receive_buffer_bytes))
        ]
        if self._config.button_address is not None:
            try:
                button = _open_socket(
                    self._config.button_address, self._config.receive_buffer_bytes
                )
            except OSError:
                self.close()
                raise
            self._sockets.append(("button", button))
        self._closed = False
        self._max_bytes = self._config.max_datagram_bytes

        self._filter_index = self.DeclareAbstractState(
            AbstractValue.Make(MtmStreamFilter(self._config.stream_config()))
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=self._config.poll_period, offset_sec=0.0, update=self._poll
        )
        state_ticket = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort(
            "X_MwM",
            alloc=lambda: AbstractValue.Make(RigidTransform()),
            calc=self._calc_pose,
            prerequisites_of_calc=state_ticket,
        )
        self.DeclareVectorOutputPort(
            "camera_pedal", 1, self._calc_pedal, prerequisites_of_calc=state_ticket
        )
        self.DeclareVectorOutputPort(
            "valid", 1, self._calc_valid, prerequisites_of_calc=state_ticket
        )
        self.DeclareAbstractOutputPort(
            "status",
            alloc=lambda: AbstractValue.Make(MtmStatus()),
            calc=self._calc_status,
            prerequisites_of_calc=state_ticket,
        )

    # ------------------------------------------------------------------- lifecycle
    @property
    def config(self) -> "DvrkSocketMtmConfig":
        return self._config

    @property
    def pose_address(self) -> tuple[str, int]:
        """The bound (host, port) of the pose socket (useful with port 0)."""
        return self._sockets[0][1].getsockname()[:2]

    @property
    def button_address(self) -> tuple[str, int] | None:
        for name, sock in self._sockets:
            if name == "button":
                return sock.getsockname()[:2]
        return None

    def close(self) -> None:
        """Closes the sockets (idempotent); later polls report a receive error."""
        for _, sock in self._sockets:
            with contextlib.suppress(OSError):
                sock.close()
        self._closed = True

    def __enter__(self) -> "DvrkSocketMtm":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------------- events
    def _poll(self, context, state) -> None:
        stream_filter: MtmStreamFilter = context.get_abstract_state(self._filter_index).get_value()
        stream_filter = stream_filter.copy()
        before = stream_filter.status
        budget = self._config.max_datagrams_per_poll
        for name, sock in self._sockets:
            while budget > 0:
                try:
                    data = sock.recv(self._max_bytes + 1)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as error:
                    now = self._clock()
                    stream_filter.note_receive_error(now, f"{name} socket: {error}")
                    self._log.log(
                        f"socket-{name}",
                        logging.ERROR,
                        f"DvrkSocketMtm: {name} socket error: {error}",
                    )
                    break
                budget -= 1
                stream_filter.feed(self._clock(), data)
        stream_filter.advance(self._clock())
        self._report(before, stream_filter.status)
        state.get_mutable_abstract_state(self._filter_index).set_value(stream_filter)

    def _report(self, before: MtmStatus, after: MtmStatus) -> None:
        if after.total_rejected > before.total_rejected:
            counts = {
                reason: n - before.rejected_by_reason().get(reason, 0)
                for reason, n in after.rejected_by_reason().items()
            }
            summary = ", ".join(f"{n} {reason}" for reason, n in counts.items() if n)
            self._log.log(
                "rejected",
                logging.WARNING,
                f"DvrkSocketMtm: rejected {summary}; last: {after.last_error}",
            )
        if after.watchdog_trips > before.watchdog_trips:
            self._log.log(
                "watchdog",
                logging.WARNING,
                f"DvrkSocketMtm: no fresh MTM pose for {self._config.watchdog_timeout * 1e3:.0f}"
                " ms: output invalid, pedal released until pressed again",
            )
        if after.clock_resets > before.clock_resets:
            self._log.log("clock", logging.WARNING, "DvrkSocketMtm: dVRK clock restarted")

    # --------------------------------------------------------------------- outputs
    def _filter(self, context) -> MtmStreamFilter:
        return context.get_abstract_state(self._filter_index).get_value()

    def _calc_pose(self, context, output) -> None:
        out = self._filter(context).output
        output.set_value(RigidTransform(RotationMatrix(out.R_MwM), out.p_MwM))

    def _calc_pedal(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self._filter(context).output.pedal_pressed else 0.0)

    def _calc_valid(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self._filter(context).output.valid else 0.0)

    def _calc_status(self, context, output) -> None:
        output.set_value(self._filter(context).status)
