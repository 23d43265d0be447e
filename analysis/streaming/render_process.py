"""A renderer in a process of its own that renders the newest request, for the console's view.

Why a process: a render of the simulated endoscope's view (RenderEngineVtk on Mesa's
llvmpipe, 640x360: about 40 ms) holds the Python interpreter's lock in the simulator's
thread, so in that thread it shares the control loop's wall clock (DESIGN.md, "Console").
Here it has a core of its own, and the Diagram only hands over the newest pose (a few
floats: `submit` never waits).

- The parent writes each request (a float vector, e.g. the platform's pose) into shared
  memory with a sequence number and wakes the child; a newer request replaces one the child
  has not started on (the newest wins: a view lagging behind is worse than skipped frames).
- The child, a `multiprocessing` "spawn" process (a fresh interpreter: no state forked from
  the parent's threads, renderer or sockets), calls `factory(**factory_kwargs)` once for a
  `render(vector) -> list of (H, W, 3) uint8 images`, then answers the newest request at
  most `max_rate` times per wall second; a request equal to the last one rendered reuses its
  images (a platform at rest costs no render, and its frames are identical), and a moved
  one waits only for the last render to be 1 / max_rate s old (not for the frames at rest).
- Each result comes back through a pipe to a thread of the parent that calls
  `deliver(tag, images)` with the tag given to `submit` (the caller's info for that
  request).

`factory` must be importable by name (a module-level function): the child imports it.
"""

import dataclasses
import itertools
import logging
import multiprocessing
import multiprocessing.connection
import threading
import time
import typing

import numpy as np

JOIN_WAIT = 10.0
"""s `close` waits for the child to end before terminating it."""
IDLE_WAIT = 0.5
"""s the child waits for a request before checking that its parent is still alive."""
READY = "ready"
"""What the child sends once its renderer is built."""
TAGS_KEPT = 64
"""Requests remembered for pairing with their results (older ones have been superseded)."""

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Rendered:
    """What the child sends back for one request."""

    seq: int
    images: list[np.ndarray]
    render_s: float
    """s the render took in the child (0: the images were reused)."""


class RenderProcess:
    """The renderer process (module docstring); `close` ends it. Thread-safe `submit`."""

    def __init__(
        self,
        *,
        factory: typing.Callable[..., typing.Callable[[np.ndarray], list[np.ndarray]]],
        factory_kwargs: dict,
        request_size: int,
        max_rate: float,
        name: str = "render-process",
    ):
        if max_rate <= 0:
            raise ValueError(f"max_rate must be > 0 (frames per second), got {max_rate}")
        context = multiprocessing.get_context("spawn")
        self._size = int(request_size)
        self._shared = context.Array("d", self._size + 1, lock=True)  # [seq, vector...]
        self._wake = context.Event()
        self._stop = context.Event()
        receive, send = context.Pipe(duplex=False)
        self._receive = receive
        self._lock = threading.Lock()
        self._tags: dict[int, object] = {}
        self._seq = itertools.count(1)
        self._deliver: typing.Callable[[object, list[np.ndarray]], None] | None = None
        self._ready = threading.Event()
        self.render_seconds: list[float] = []
        """s per render in the child (not the reused frames), for benchmarks."""
        self._process = context.Process(
            target=_serve,
            kwargs=dict(
                factory=factory,
                factory_kwargs=factory_kwargs,
                shared=self._shared,
                size=self._size,
                wake=self._wake,
                stop=self._stop,
                send=send,
                period=1.0 / max_rate,
            ),
            name=name,
            daemon=True,  # ends with the parent whatever happens
        )
        self._process.start()
        send.close()  # the child's end; EOF here once the child has gone
        self._receiver = threading.Thread(target=self._receive_forever, name=f"{name}-receive")
        self._receiver.daemon = True
        self._receiver.start()
        self._closed = False

    def wait_ready(self, timeout: float) -> bool:
        """Waits (at most `timeout` s) until the child has built its renderer; whether it has."""
        return self._ready.wait(timeout)

    def connect(self, deliver: typing.Callable[[object, list[np.ndarray]], None]) -> None:
        """Where results go: deliver(tag, images), called in the receiving thread."""
        self._deliver = deliver

    def submit(self, vector: np.ndarray, tag: object = None) -> None:
        """The newest request (`request_size` floats); returns at once."""
        vector = np.asarray(vector, dtype=float).reshape(-1)
        if vector.size != self._size:
            raise ValueError(f"a request has {self._size} values, got {vector.size}")
        with self._lock:
            seq = next(self._seq)
            self._tags[seq] = tag
            for old in [s for s in self._tags if s <= seq - TAGS_KEPT]:
                del self._tags[old]
        with self._shared.get_lock():
            self._shared[1:] = vector.tolist()
            self._shared[0] = float(seq)
        self._wake.set()

    @property
    def alive(self) -> bool:
        return self._process.is_alive()

    def close(self) -> None:
        """Ends the child (joins it; terminates it when it does not end) and the receiving
        thread. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._wake.set()
        self._process.join(JOIN_WAIT)
        if self._process.is_alive():
            _log.warning("the view's renderer did not end within %.0f s: terminated", JOIN_WAIT)
            self._process.terminate()
            self._process.join()
        self._receiver.join()
        self._receive.close()

    def _receive_forever(self) -> None:
        while True:
            try:
                rendered: Rendered | str = self._receive.recv()
            except (EOFError, OSError):
                return  # the child has ended
            if rendered == READY:
                self._ready.set()
                continue
            if rendered.render_s > 0:
                self.render_seconds.append(rendered.render_s)
            with self._lock:
                tag = self._tags.get(rendered.seq)
            deliver = self._deliver
            if deliver is not None:
                try:
                    deliver(tag, rendered.images)
                except Exception:  # a bad frame must not end the view for good
                    _log.exception("the console could not show a rendered frame")


def _serve(*, factory, factory_kwargs, shared, size, wake, stop, send, period) -> None:
    """The child: sends a frame for the newest request at most once per `period` s, and
    renders at most once per `period` s (a moved pose after frames at rest renders at once
    when the last render is a period old) until `stop`."""
    render = factory(**factory_kwargs)
    send.send(READY)
    parent = multiprocessing.parent_process()
    done, last_vector, last_images = 0, None, None
    last_sent = last_render = -np.inf

    def newest():
        with shared.get_lock():
            return int(shared[0]), np.array(shared[1 : size + 1])

    try:
        while not stop.is_set():
            if not wake.wait(IDLE_WAIT):
                if parent is not None and not parent.is_alive():
                    return
                continue
            wake.clear()
            seq, vector = newest()
            if seq <= done:
                continue
            moved = last_vector is None or not np.array_equal(vector, last_vector)
            pause = (last_render if moved else last_sent) + period - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
                seq, vector = newest()  # the newest request after the pause
            start = time.perf_counter()
            render_s = 0.0
            if last_vector is None or not np.array_equal(vector, last_vector):
                last_images = [np.ascontiguousarray(image) for image in render(vector)]
                last_vector, last_render = vector, start
                render_s = time.perf_counter() - start
            send.send(Rendered(seq=seq, images=last_images, render_s=render_s))
            done, last_sent = seq, start
    except (BrokenPipeError, EOFError):
        return  # the parent has gone
    finally:
        send.close()
