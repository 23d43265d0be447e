"""VideoCaptureCamera: the endoscope's video through OpenCV's VideoCapture.

``source`` is a device index (a string of digits, e.g. "0"), a stream URL or a video file.
A periodic unrestricted update at ``capture_rate_hz`` reads one frame (blocking for a live
device, which paces it; a file is played at the capture rate). Outputs, like Drake's
RgbdSensor:

* ``color_image`` (abstract ImageRgba8U): the last good frame, RGBA; with
  ``stereo_split`` the left half of a side-by-side stereo frame;
* ``color_image_right`` (only with ``stereo_split``): the right half;
* ``stale`` (BasicVector 1): 1.0 when there is no frame yet or the last read failed (the
  stream was lost or the file ended); the last good frame is kept;
* ``status`` (abstract `CameraStatus`).

A lost stream (device or URL) is reopened with exponential back-off; a video file that
ended stays stale with its last frame (``loop_file`` rewinds it instead). Before the first
frame the image is black, ``width`` x ``height`` (from the source when it opens at
construction). The capture belongs to the system: run one live
Context at a time and `close()` it (or use the system as a context manager).
"""

import dataclasses
import logging
import math
import os
import time
from collections.abc import Callable

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from dwellcam.analysis.rate_limited_log import RateLimitedLog
from dwellcam.analysis.reconnect import ExponentialBackoff

_logger = logging.getLogger(__name__)


@dataclasses.dataclass
class VideoCaptureCameraConfig:
    source: str = "0"
    """Device index (digits), stream URL or video file path."""
    capture_rate_hz: float = 30.0
    stereo_split: bool = False
    """Split a side-by-side stereo frame into left (color_image) and right halves."""
    loop_file: bool = False
    """Rewind a video file at its end instead of reporting a lost stream."""
    width: int = 640
    height: int = 480
    """Size of the black image before the first frame, when the source does not say."""
    reopen_initial_delay: float = 0.5
    reopen_max_delay: float = 5.0
    log_period: float = 1.0

    def validate(self, *, source: str = "VideoCaptureCameraConfig") -> "VideoCaptureCameraConfig":
        def fail(field: str, expected: str) -> None:
            raise ValueError(
                f"{source}: field '{field}' must be {expected}, got {getattr(self, field)!r}"
            )

        if not (isinstance(self.source, str) and self.source):
            fail("source", "a device index, stream URL or file path")
        if not (
            isinstance(self.capture_rate_hz, (int, float))
            and math.isfinite(self.capture_rate_hz)
            and 0 < self.capture_rate_hz <= 1000
        ):
            fail("capture_rate_hz", "in (0, 1000] Hz")
        for field in ("width", "height"):
            if not (isinstance(getattr(self, field), int) and getattr(self, field) >= 2):
                fail(field, "an integer >= 2 (pixels)")
        if not 0 < self.reopen_initial_delay <= self.reopen_max_delay:
            fail("reopen_initial_delay", "in (0, reopen_max_delay] s")
        return self

    def capture_argument(self) -> int | str:
        return int(self.source) if self.source.isdigit() else self.source


@dataclasses.dataclass(frozen=True)
class CameraStatus:
    """Health of the video stream (a frozen snapshot)."""

    source: str = ""
    opened: bool = False
    frames: int = 0
    read_failures: int = 0
    open_failures: int = 0
    reopens: int = 0
    stale: bool = True
    last_error: str = ""
    last_error_time: float = math.nan
    last_frame_time: float = math.nan
    """s, driver clock."""
    width_px: int = 0
    height_px: int = 0

    def __deepcopy__(self, memo) -> "CameraStatus":
        return self


@dataclasses.dataclass(frozen=True)
class _Frame:
    left: np.ndarray
    right: np.ndarray | None
    status: CameraStatus

    def __deepcopy__(self, memo) -> "_Frame":
        return self  # arrays are read-only


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.flags.writeable = False
    return array


class VideoCaptureCamera(LeafSystem):
    """Colour frames from an OpenCV VideoCapture (see module doc)."""

    def __init__(
        self,
        *,
        config: VideoCaptureCameraConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        self._config = (config or VideoCaptureCameraConfig()).validate()
        self._clock = clock
        self._log = RateLimitedLog(_logger, period=self._config.log_period, clock=clock)
        self._backoff = ExponentialBackoff(
            self._config.reopen_initial_delay, self._config.reopen_max_delay
        )
        self._capture: cv2.VideoCapture | None = None
        self._ever_opened = False
        self._ended = False
        self._closed = False
        status = self._open(clock(), CameraStatus(source=self._config.source))
        width, height = self._config.width, self._config.height
        if self._capture is not None:
            width = int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH)) or width
            height = int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT)) or height
        left, right = self._split(np.zeros((height, width, 4), np.uint8))
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(_Frame(left, right, status))
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=1.0 / self._config.capture_rate_hz, offset_sec=0.0, update=self._update
        )
        ticket = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort(
            "color_image",
            alloc=lambda: AbstractValue.Make(ImageRgba8U(left.shape[1], left.shape[0])),
            calc=lambda context, output: self._calc_image(context, output, right_half=False),
            prerequisites_of_calc=ticket,
        )
        if self._config.stereo_split:
            self.DeclareAbstractOutputPort(
                "color_image_right",
                alloc=lambda: AbstractValue.Make(ImageRgba8U(right.shape[1], right.shape[0])),
                calc=lambda context, output: self._calc_image(context, output, right_half=True),
                prerequisites_of_calc=ticket,
            )
        self.DeclareVectorOutputPort("stale", 1, self._calc_stale, prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort(
            "status",
            alloc=lambda: AbstractValue.Make(CameraStatus()),
            calc=self._calc_status,
            prerequisites_of_calc=ticket,
        )

    # ------------------------------------------------------------------- lifecycle
    @property
    def config(self) -> "VideoCaptureCameraConfig":
        return self._config

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
        self._capture = None
        self._closed = True

    def __enter__(self) -> "VideoCaptureCamera":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _open(self, now: float, status: CameraStatus) -> "CameraStatus":
        try:
            capture = cv2.VideoCapture(self._config.capture_argument())
            opened = capture.isOpened()
        except cv2.error as error:
            capture, opened = None, False
            message = f"cannot open {self._config.source!r}: {error}"
        else:
            message = f"cannot open {self._config.source!r}"
        if not opened:
            if capture is not None:
                capture.release()
            wait = self._backoff.failed(now)
            self._log.log(
                "open", logging.ERROR, f"VideoCaptureCamera: {message}; retry in {wait:.2g} s"
            )
            return dataclasses.replace(
                status,
                opened=False,
                open_failures=status.open_failures + 1,
                last_error=message,
                last_error_time=now,
            )
        self._capture = capture
        self._backoff.succeeded()
        reopens = status.reopens + (1 if self._ever_opened else 0)
        self._ever_opened = True
        return dataclasses.replace(status, opened=True, reopens=reopens)

    def _split(self, rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        if not self._config.stereo_split:
            return _frozen(rgba), None
        half = rgba.shape[1] // 2
        return _frozen(rgba[:, :half]), _frozen(rgba[:, half : 2 * half])

    # ---------------------------------------------------------------------- events
    def _update(self, context, state) -> None:
        frame: _Frame = context.get_abstract_state(self._state_index).get_value()
        if self._closed:
            return
        now = self._clock()
        status = frame.status
        if self._capture is None and not self._ended and self._backoff.ready(now):
            status = self._open(now, status)
        if self._capture is not None:
            ok, image = self._read()
            if not ok and self._config.loop_file:
                self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                ok, image = self._read()
            if ok:
                rgba = cv2.cvtColor(image, cv2.COLOR_BGR2RGBA)
                left, right = self._split(rgba)
                status = dataclasses.replace(
                    status,
                    frames=status.frames + 1,
                    stale=False,
                    last_frame_time=now,
                    width_px=rgba.shape[1],
                    height_px=rgba.shape[0],
                )
                frame = _Frame(left, right, status)
            else:
                ended = os.path.isfile(self._config.source)
                message = (
                    f"video file {self._config.source!r} ended"
                    if ended
                    else f"stream {self._config.source!r} lost (no frame)"
                )
                self._log.log("read", logging.WARNING, f"VideoCaptureCamera: {message}")
                self._capture.release()
                self._capture = None
                self._backoff.failed(now)
                self._ended = ended  # a finished file is not reopened
                status = dataclasses.replace(
                    status,
                    opened=False,
                    stale=True,
                    read_failures=status.read_failures + 1,
                    last_error=message,
                    last_error_time=now,
                )
        state.get_mutable_abstract_state(self._state_index).set_value(
            dataclasses.replace(frame, status=status)
        )

    def _read(self) -> tuple[bool, np.ndarray | None]:
        try:
            ok, image = self._capture.read()
        except cv2.error:
            return False, None
        if not ok or image is None or image.ndim != 3 or image.shape[2] != 3:
            return False, None
        return True, image

    # --------------------------------------------------------------------- outputs
    def _frame(self, context) -> "_Frame":
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_image(self, context, output, *, right_half: bool) -> None:
        frame = self._frame(context)
        data = frame.right if right_half else frame.left
        image = output.get_mutable_value()
        height, width = data.shape[:2]
        if (image.width(), image.height()) != (width, height):
            image.resize(width, height)
        image.mutable_data[:] = data

    def _calc_stale(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self._frame(context).status.stale else 0.0)

    def _calc_status(self, context, output) -> None:
        output.set_value(self._frame(context).status)
