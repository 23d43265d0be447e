"""The console's HTTP server: the endoscope view as JPEG frames, the console page, the keys
held on it and its Stop button, on 127.0.0.1 in threads of its own (no Drake).

Routes:
  GET  /              the console page (analysis/streaming/console.html)
  GET  /frame.jpg?after=N
                      the newest frame once its index exceeds N (a long poll: at most
                      FRAME_WAIT s, then 204); headers X-Frame-Index and X-Frame-Info (the
                      publisher's JSON: simulated time, platform pan, pedal ...); 204 with
                      X-Run-Ended once the run has ended (no error status: a browser logs
                      those as console errors). The page draws these frames (it knows when
                      each one arrives).
  GET  /stream.mjpg   the same frames as MJPEG (multipart/x-mixed-replace), which an <img>,
                      OpenCV's VideoCapture (FFmpeg) and most video tools open.
  GET  /status        JSON: running or ended, the task line, the Meshcat URL ("" for none,
                      once `described`: the station is built), the keys the page is to
                      capture, the held keys, the newest frame's index and info.
  POST /keys          {"seq": n, "held": ["Space", ...]}: the keys held on the page.
  POST /stop          the page's Stop button.

`publish` never waits for encoding or for clients: it hands the newest raw frame to the
encoder thread (a newer one replaces a frame not yet encoded), so a control loop that
publishes keeps its pace. A publisher renders only while someone watches (`watching`).
"""

import contextlib
import dataclasses
import functools
import json
import logging
import math
import threading
import time
import typing
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np

from dwellcam.analysis.common.config import Config, setting
from dwellcam.analysis.streaming.frames import (
    MJPEG_CONTENT_TYPE,
    MJPEG_END,
    encode_jpeg,
    mjpeg_part,
)

FIRST_PORT = 7100
"""With port 0 the server takes the first free port from here (Meshcat's are from 7000)."""
PORTS_TRIED = 100
FRAME_WAIT = 1.0
"""s a /frame.jpg request waits for a newer frame before answering 204 (the page asks again)."""
WATCH_WINDOW = 1.0
"""s after a frame request during which the view still counts as watched (the page asks for
the next frame as soon as it has drawn one; this covers the time between)."""
END_SEEN_WAIT = 3.0
"""s `close` waits for a page that was polling to see that the run ended (so that it stops
asking before the port closes)."""
PAGE_FILE = Path(__file__).with_name("console.html")
MAX_BODY = 4096
"""bytes: the largest request body accepted (a key report is a few dozen)."""

_log = logging.getLogger(__name__)


@dataclasses.dataclass
class ConsoleConfig(Config):
    """The surgeon's console in the browser (a scenario's ``console:`` block)."""

    port: int = setting(0, low=0, high=65535)
    """TCP port on 127.0.0.1; 0: the first free one from 7100."""
    view_size: list[int] = setting([640, 360], length=2, low=16, high=4096, unit="px")
    """px (width, height) of each eye in the view."""
    frame_rate: float = setting(15.0, above=0, high=60, unit="Hz")
    """Frames per second the view is sent (rendered only while watched): of wall time when a
    simulated endoscope's view renders in its own process (`render_process`, at most this
    rate: the renderer takes the newest pose whenever it is free), else of simulated time."""
    render_process: bool = True
    """A simulated endoscope's view rendered in a process of its own from the platform pose
    (a core of its own; the control loop pays nothing for it), else in the simulator's
    thread under `render_budget`."""
    pose_rate: float = setting(60.0, above=0, high=1000, unit="Hz")
    """How often (simulated time, only while watched) a station hands the platform's pose to
    the view's renderer process: a key press reaches the next render at most 1 / pose_rate
    s late (a few floats each time: no render)."""
    stereo: bool = False
    """Both eyes side by side (the right one when the camera has one)."""
    jpeg_quality: int = setting(80, low=10, high=100)
    annotate: bool = False
    """Autocam: draw the proposals, their scores and the choice over the view."""
    render_budget: float = setting(0.5, above=0, high=1)
    """Share of the wall clock a real-time run may spend on the view's frames (render, fit,
    overlay): a frame that cost more delays the next one, so the control loop keeps real
    time on a slow or busy machine, at a lower frame rate. 1: never skip a frame."""
    key_timeout: float = setting(1.0, above=0, unit="s")
    """s: held keys count as released when the page has not reported them for this long (the
    page repeats its report every 0.25 s while a key is held; a closed or frozen tab so
    releases the camera pedal)."""


class HeldKeys:
    """The keys held down on the console page (KeyboardEvent.code names), as it last
    reported them, released by a watchdog when the reports stop. Thread-safe."""

    def __init__(self, *, timeout: float, clock: typing.Callable[[], float] = time.monotonic):
        self._timeout = timeout
        self._clock = clock
        self._lock = threading.Lock()
        self._codes: frozenset[str] = frozenset()
        self._legend = ""
        self._held: frozenset[str] = frozenset()
        self._seq = -1
        self._reported = -math.inf

    def listen(self, codes: typing.Iterable[str], *, legend: str) -> None:
        """Asks the page to capture these keys (and show the legend); others stay the
        browser's."""
        with self._lock:
            self._codes = self._codes | frozenset(codes)
            self._legend = legend

    @property
    def codes(self) -> frozenset[str]:
        return self._codes

    @property
    def legend(self) -> str:
        return self._legend

    def report(self, *, seq: int, held: typing.Iterable[str]) -> None:
        """The page's report number `seq` (reports may arrive out of order: older ones are
        ignored); keys nobody listens to are dropped."""
        with self._lock:
            if seq <= self._seq:
                return
            self._seq = seq
            self._held = frozenset(held) & self._codes
            self._reported = self._clock()

    def held(self) -> frozenset[str]:
        """The keys held now; none when the page's last report is older than the timeout."""
        with self._lock:
            if self._clock() - self._reported > self._timeout:
                return frozenset()
            return self._held


@dataclasses.dataclass(frozen=True)
class Frame:
    index: int
    """0, 1, ... in publishing order."""
    jpeg: bytes
    info: dict
    """What the publisher said about the frame (JSON-able)."""


class FrameServer:
    """The console's server (module docstring); `close` (or the context manager) stops it."""

    def __init__(self, *, config: ConsoleConfig, host: str = "127.0.0.1"):
        self.config = config.validate()
        self.keys = HeldKeys(timeout=config.key_timeout)
        self._changed = threading.Condition()
        self._raw: tuple[np.ndarray, dict] | None = None
        self._frame: Frame | None = None
        self._published = 0
        self._task = ""
        self._meshcat_url = ""
        self._described = False
        self._ended: str | None = None
        self._closing = False
        self._last_frame_request = -math.inf
        self._last_status_request = -math.inf
        self._watchers = 0
        self._ended_seen = threading.Event()
        self._stop_requested = threading.Event()
        self._page = PAGE_FILE.read_text()
        self._httpd = _bind(host, config.port)
        self._httpd.console = self
        self._threads = [
            threading.Thread(target=self._httpd.serve_forever, name="console-http", daemon=True),
            threading.Thread(target=self._encode_forever, name="console-jpeg", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    # ------------------------------------------------------------------ the publisher's side
    @property
    def port(self) -> int:
        return self._httpd.server_address[1]

    @property
    def url(self) -> str:
        """The console page."""
        return f"http://127.0.0.1:{self.port}/"

    @property
    def stream_url(self) -> str:
        """The MJPEG stream (for OpenCV's VideoCapture, an <img>, video tools)."""
        return f"{self.url}stream.mjpg"

    def describe(self, *, task: str | None = None, meshcat_url: str | None = None) -> None:
        """The task line and the Meshcat page the console embeds (shown as they change)."""
        with self._changed:
            if task is not None:
                self._task = task
            if meshcat_url is not None:
                self._meshcat_url = meshcat_url
            self._described = True

    def watching(self) -> bool:
        """Whether a page or a stream wants frames now (publish only then: rendering costs)."""
        with self._changed:
            recent = time.monotonic() - self._last_frame_request < WATCH_WINDOW
            return self._watchers > 0 or recent

    def publish(self, image_rgb: np.ndarray, info: dict | None = None) -> None:
        """Hands a frame ((H, W, 3) uint8 RGB, copied) to the encoder; returns at once."""
        raw = np.array(image_rgb, dtype=np.uint8, copy=True)
        with self._changed:
            self._raw = (raw, dict(info or {}))
            self._changed.notify_all()

    @property
    def frame(self) -> Frame | None:
        """The newest encoded frame."""
        with self._changed:
            return self._frame

    @property
    def stop_requested(self) -> bool:
        """Whether the page's Stop button was pressed."""
        return self._stop_requested.is_set()

    @property
    def ended(self) -> str | None:
        return self._ended

    def finish(self, reason: str) -> None:
        """The run has ended (reason shown on the page): frame requests get 410, streams end,
        the page stops asking and says so."""
        with self._changed:
            if self._ended is None:
                self._ended = reason
            self._changed.notify_all()

    def close(self) -> None:
        """Ends the run if not yet ended, gives a page that was polling up to END_SEEN_WAIT s
        to see it, then closes the port and joins the server's threads. Idempotent."""
        self.finish("closed")
        with self._changed:
            polled = time.monotonic() - self._last_status_request < END_SEEN_WAIT
            closing, self._closing = self._closing, True
            self._changed.notify_all()
        if closing:
            return
        if polled:
            self._ended_seen.wait(END_SEEN_WAIT)
        self._httpd.shutdown()
        self._httpd.server_close()  # joins the request threads (each sees `_closing`)
        for thread in self._threads:
            thread.join()

    def __enter__(self) -> "FrameServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------- the server's side
    def _encode_forever(self) -> None:
        quality = self.config.jpeg_quality
        while True:
            with self._changed:
                self._changed.wait_for(lambda: self._raw is not None or self._closing)
                if self._closing:
                    return
                (raw, info), self._raw = self._raw, None
            jpeg = encode_jpeg(raw, quality=quality)  # outside the lock; releases the GIL
            with self._changed:
                self._frame = Frame(index=self._published, jpeg=jpeg, info=info)
                self._published += 1
                self._changed.notify_all()

    def _status(self) -> dict:
        with self._changed:
            self._last_status_request = time.monotonic()
            if self._ended is not None:
                self._ended_seen.set()
            frame = self._frame
            return {
                "running": self._ended is None,
                "ended": self._ended,
                "task": self._task,
                "meshcat_url": self._meshcat_url,
                "described": self._described,
                "keys": sorted(self.keys.codes),
                "legend": self.keys.legend,
                "held": sorted(self.keys.held()),
                "frame": None if frame is None else frame.index,
                "info": None if frame is None else frame.info,
                "config": {
                    "view_size": self.config.view_size,
                    "frame_rate": self.config.frame_rate,
                    "stereo": self.config.stereo,
                },
            }

    def _next_frame(self, after: int) -> Frame | str | None:
        """The first frame with index > after, "ended", or None after FRAME_WAIT s."""
        with self._changed:
            self._watchers += 1
            try:
                self._changed.wait_for(
                    functools.partial(self._newer_or_ended, after), timeout=FRAME_WAIT
                )
                self._last_frame_request = time.monotonic()
                if self._ended is not None or self._closing:
                    return "ended"
                if self._frame is not None and self._frame.index > after:
                    return self._frame
                return None
            finally:
                self._watchers -= 1

    def _newer_or_ended(self, after: int) -> bool:
        """(Holding the lock) whether a frame newer than `after` is there or the run ended."""
        if self._ended is not None or self._closing:
            return True
        return self._frame is not None and self._frame.index > after

    def _stream(self, write) -> None:
        """Writes MJPEG parts as frames come, until the run ends or the client goes."""
        after = -1
        with self._changed:
            self._watchers += 1
        try:
            while True:
                with self._changed:
                    self._changed.wait_for(functools.partial(self._newer_or_ended, after))
                    if self._ended is not None or self._closing:
                        break
                    frame = self._frame
                write(mjpeg_part(frame.jpeg))
                after = frame.index
            write(MJPEG_END)
        finally:
            with self._changed:
                self._watchers -= 1


def _bind(host: str, port: int) -> ThreadingHTTPServer:
    """The HTTP server on `port`, or on the first free port from FIRST_PORT when 0."""
    ports = [port] if port else range(FIRST_PORT, FIRST_PORT + PORTS_TRIED)
    error = None
    for candidate in ports:
        try:
            server = ThreadingHTTPServer((host, candidate), _Handler)
        except OSError as refused:
            error = refused
            continue
        server.daemon_threads = False
        server.block_on_close = True
        return server
    raise OSError(f"the console found no free port in {ports}: {error}")


class _Handler(BaseHTTPRequestHandler):
    """One request (HTTP/1.0: one per connection, so closing the server leaves none open)."""

    server_version = "dwellcam-console"

    @property
    def console(self) -> FrameServer:
        return self.server.console

    def log_message(self, format, *args) -> None:
        _log.debug("%s %s", self.address_string(), format % args)

    def _send(self, status: HTTPStatus, body: bytes = b"", content_type: str = "", **headers):
        self.send_response(status)
        if content_type:
            self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for name, value in headers.items():
            self.send_header(name.replace("_", "-"), value)
        self.end_headers()
        if body:
            self.wfile.write(body)

    def do_GET(self) -> None:
        url = urlsplit(self.path)
        console = self.console
        if url.path in ("/", "/index.html"):
            self._send(HTTPStatus.OK, console._page.encode(), "text/html; charset=utf-8")
        elif url.path == "/status":
            body = json.dumps(console._status()).encode()
            self._send(HTTPStatus.OK, body, "application/json")
        elif url.path == "/frame.jpg":
            self._frame(url.query)
        elif url.path == "/stream.mjpg":
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", MJPEG_CONTENT_TYPE)
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            with contextlib.suppress(BrokenPipeError, ConnectionResetError):  # client went
                console._stream(self._write_flushed)
        elif url.path == "/favicon.ico":
            self._send(HTTPStatus.NO_CONTENT)
        else:
            self._send(HTTPStatus.NOT_FOUND, b"not found", "text/plain")

    def _write_flushed(self, data: bytes) -> None:
        self.wfile.write(data)
        self.wfile.flush()

    def _frame(self, query: str) -> None:
        try:
            after = int(parse_qs(query).get("after", ["-1"])[0])
        except ValueError:
            self._send(HTTPStatus.BAD_REQUEST, b"after must be an integer", "text/plain")
            return
        found = self.console._next_frame(after)
        if found == "ended":
            self._send(HTTPStatus.NO_CONTENT, X_Run_Ended=self.console.ended or "ended")
        elif found is None:
            self._send(HTTPStatus.NO_CONTENT)
        else:
            self._send(
                HTTPStatus.OK,
                found.jpeg,
                "image/jpeg",
                X_Frame_Index=str(found.index),
                X_Frame_Info=json.dumps(found.info),
            )

    def do_POST(self) -> None:
        url = urlsplit(self.path)
        length = int(self.headers.get("Content-Length") or 0)
        if length > MAX_BODY:
            self._send(HTTPStatus.REQUEST_ENTITY_TOO_LARGE)
            return
        body = self.rfile.read(length)
        if url.path == "/keys":
            try:
                report = json.loads(body)
                held = [str(code) for code in report["held"]]
                self.console.keys.report(seq=int(report["seq"]), held=held)
            except (ValueError, KeyError, TypeError):
                self._send(HTTPStatus.BAD_REQUEST, b'expected {"seq": n, "held": [...]}')
                return
            self._send(HTTPStatus.NO_CONTENT)
        elif url.path == "/stop":
            self.console._stop_requested.set()
            self._send(HTTPStatus.NO_CONTENT)
        else:
            self._send(HTTPStatus.NOT_FOUND, b"not found", "text/plain")
