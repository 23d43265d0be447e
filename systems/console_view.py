"""ConsoleView: the endoscope view published to the browser console (analysis/streaming)."""

import dataclasses
import logging
import math
import time
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from dwellcam.analysis.camera.camera_model import plane_to_pixels
from dwellcam.analysis.learning.annotate import annotate
from dwellcam.analysis.learning.regions import Region
from dwellcam.analysis.streaming.frames import fit_to_size, side_by_side
from dwellcam.analysis.streaming.render_process import RenderProcess
from dwellcam.analysis.streaming.server import ConsoleConfig, FrameServer
from dwellcam.systems.region_proposer import Candidates
from dwellcam.systems.viewpoint_ranker import RankedViewpoints

RENDERER_READY_WAIT = 300.0
"""s a run waits at its start for the view's renderer process (a fresh interpreter that
imports Drake and builds the scene: a few seconds, a minute on a loaded machine)."""
_log = logging.getLogger(__name__)

VIEW_REQUEST_SIZE = 16 + 6
"""What a view renderer is handed: X_BP (4x4, row-major, m) and the six servo angles (rad)."""


def view_request(X_BP: np.ndarray, servo_angles: np.ndarray) -> np.ndarray:
    """(VIEW_REQUEST_SIZE,) the platform at X_BP (4, 4) with these servo angles (6, rad)."""
    return np.concatenate([np.asarray(X_BP, float).reshape(16), np.asarray(servo_angles, float)])


def split_view_request(request: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X_BP (4, 4), servo angles (6,)) of a `view_request`."""
    request = np.asarray(request, float)
    return request[:16].reshape(4, 4), request[16:VIEW_REQUEST_SIZE]


@dataclasses.dataclass(frozen=True)
class OverlayCamera:
    """What places the first image's proposals in later views: the camera that took it."""

    K: np.ndarray
    """(3, 3) intrinsics of the image the candidates are in."""
    X_WC: np.ndarray
    """(4, 4) its optical frame in W."""
    plane_height_P: float
    """m, the phantom plane's height in the top plate P."""


@dataclasses.dataclass(frozen=True)
class _Overlay:
    """The autocam's first ranking (immutable: Drake's state copies share it)."""

    regions: tuple[Region, ...] = ()
    scores: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    choice: int | None = None
    image_size: tuple[int, int] = (0, 0)
    X_BP: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    """The platform's pose when the image was taken."""

    def __deepcopy__(self, memo) -> "_Overlay":
        return self


class ConsoleView(LeafSystem):
    """Publishes the endoscope view to a `FrameServer` at `config.frame_rate` (simulated
    time), and only while someone watches, so an unwatched run renders nothing for it. The
    image is fitted to `config.view_size` (a camera rendering at that size costs no resize);
    publishing hands the frame to the server's encoder thread and returns, so the control
    loop waits only for the render.

    The images come either from input ports (a camera in the Diagram: a video capture, or
    a simulated endoscope with `config.render_process` off) or, given a `renderer`, from a
    process of its own (a simulated endoscope: diagrams/console_renderer.py) that renders
    the platform pose this system hands it at `config.pose_rate` (simulated time; only
    while watched): then a render costs the control loop nothing, and the renderer's
    frames are published from its receiving thread as they arrive.

    Input ports:
      color_image: ImageRgba8U, the left eye (not with a `renderer`).
      color_image_right: ImageRgba8U (only with config.stereo, not with a `renderer`),
        shown to the right.
      servo_angles: (6,) rad (only with a `renderer`: the twin's links are posed by them).
      X_BP_measured: RigidTransform, the platform (its pan is shown; m -> mm on the page).
      <each of status_names>: (1,), shown on the page as on (> 0.5) or off.
      candidates, ranked_viewpoints (only with an `overlay` camera): the autocam's
        proposals and ranking; the first image's are drawn over every later view (boxes,
        scores, the choice in green), moved with the platform's pan since then.

    Each frame's info (on the page, and to tests): t (s, simulated), pan_mm (x, y offsets
    from home), the status names as booleans, and wall_pose / wall_shown (s since the
    epoch: when the pose was read, when the image was handed to the server; benchmarks
    split the latency with them).

    In a real-time run (`real_time`) without a `renderer`, the view takes at most
    `config.render_budget` of the wall clock: after a frame that took c s, the next comes no
    sooner than c / budget s after it began (measured on `clock`), so the loop keeps real
    time on a busy machine.
    """

    def __init__(
        self,
        *,
        server: FrameServer,
        config: ConsoleConfig,
        home_position: np.ndarray,
        status_names: tuple[str, ...] = (),
        overlay: OverlayCamera | None = None,
        real_time: bool = False,
        clock: typing.Callable[[], float] = time.perf_counter,
        renderer: RenderProcess | None = None,
    ):
        super().__init__()
        self._renderer = renderer
        self._server = server
        self._real_time = real_time
        self._clock = clock
        self._resume_at = -math.inf
        """Wall clock (s) before which a real-time run skips frames (the render budget)."""
        self._config = config.validate()
        self._home = np.asarray(home_position, dtype=float)
        self._overlay_camera = overlay
        self._size = tuple(config.view_size)
        self._left = self._right = self._angles = None
        if renderer is None:
            self._left = self.DeclareAbstractInputPort(
                "color_image", AbstractValue.Make(ImageRgba8U())
            )
            if config.stereo:
                self._right = self.DeclareAbstractInputPort(
                    "color_image_right", AbstractValue.Make(ImageRgba8U())
                )
        else:
            self._angles = self.DeclareVectorInputPort("servo_angles", 6)
            renderer.connect(self._show_rendered)
            # The run starts once the view can be shown (a short run would show nothing).
            self.DeclareInitializationPublishEvent(self._wait_for_renderer)
        self._X_BP = self.DeclareAbstractInputPort(
            "X_BP_measured", AbstractValue.Make(RigidTransform())
        )
        self._status = {name: self.DeclareVectorInputPort(name, 1) for name in status_names}
        self._overlay = None
        if overlay is not None:
            self._candidates = self.DeclareAbstractInputPort(
                "candidates", AbstractValue.Make(Candidates())
            )
            self._ranked = self.DeclareAbstractInputPort(
                "ranked_viewpoints", AbstractValue.Make(RankedViewpoints())
            )
            self._overlay = self.DeclareAbstractState(AbstractValue.Make(_Overlay()))
            # The planner reads the first ranking at its first update: read it then too
            # (the same cached image and proposals, no extra render).
            self.DeclareInitializationUnrestrictedUpdateEvent(self._latch_overlay)
        rate = config.frame_rate if renderer is None else config.pose_rate
        self.DeclarePeriodicPublishEvent(1.0 / rate, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)  # ForcedPublish: a frame now

    def close(self) -> None:
        """Ends the renderer's process, the run on the page and closes the console's server
        (a station owns the server it was given; it closes it with its ports)."""
        if self._renderer is not None:
            self._renderer.close()
        self._server.close()

    def _wait_for_renderer(self, context) -> None:
        if not self._renderer.wait_ready(RENDERER_READY_WAIT):
            _log.warning(
                "the console view's renderer is not ready after %.0f s: the run starts "
                "without it (the view follows once it is)",
                RENDERER_READY_WAIT,
            )

    def _latch_overlay(self, context, state) -> None:
        candidates = self._candidates.Eval(context)
        ranked = self._ranked.Eval(context).viewpoints
        scores = np.zeros(len(candidates.regions))
        for viewpoint in ranked:
            scores[viewpoint.index] = viewpoint.score
        overlay = _Overlay(
            regions=tuple(candidates.regions),
            scores=scores,
            choice=ranked[0].index if ranked else None,
            image_size=tuple(candidates.image_size),
            X_BP=self._X_BP.Eval(context).GetAsMatrix4(),
        )
        state.get_mutable_abstract_state(self._overlay).set_value(overlay)

    def _publish(self, context) -> None:
        if not self._server.watching():
            return
        if self._renderer is not None:
            self._request(context)
            return
        start = self._clock()
        if self._real_time and start < self._resume_at:
            return  # the last frame used up the budget
        self._send(context)
        self._resume_at = start + (self._clock() - start) / self._config.render_budget

    def _info(self, context, X_BP: np.ndarray | None) -> dict:
        info = {"t": round(context.get_time(), 6), "wall_pose": time.time()}
        if X_BP is not None:
            info["pan_mm"] = [float(v) for v in 1e3 * (X_BP[:2, 3] - self._home[:2])]
        for name, port in self._status.items():
            if port.HasValue(context):
                info[name] = bool(port.Eval(context)[0] > 0.5)
        return info

    def _overlay_now(self, context) -> "_Overlay | None":
        if self._overlay is None:
            return None
        return context.get_abstract_state(self._overlay).get_value()

    def _send(self, context) -> None:
        X_BP = self._X_BP.Eval(context).GetAsMatrix4() if self._X_BP.HasValue(context) else None
        info = self._info(context, X_BP)
        left = self._left.Eval(context).data[..., :3]
        right = None
        if self._right is not None and self._right.HasValue(context):
            right = self._right.Eval(context).data[..., :3]
        self._show(info, X_BP, self._overlay_now(context), left, right)

    def _request(self, context) -> None:
        """Hands the platform's pose to the renderer (its frame comes to `_show_rendered`)."""
        X_BP = self._X_BP.Eval(context).GetAsMatrix4()
        info = self._info(context, X_BP)
        angles = self._angles.Eval(context)
        self._renderer.submit(
            view_request(X_BP, angles), tag=(info, X_BP, self._overlay_now(context))
        )

    def _show_rendered(self, tag, images: list[np.ndarray]) -> None:
        """(The renderer's receiving thread) a rendered request: shown with its info."""
        if tag is None:
            return  # a request too old to remember: a newer one follows
        info, X_BP, overlay = tag
        right = images[1] if self._config.stereo and len(images) > 1 else None
        self._show(dict(info), X_BP, overlay, images[0], right)

    def _show(self, info: dict, X_BP, overlay, left: np.ndarray, right) -> None:
        """Fits, annotates and hands the view to the server."""
        view = fit_to_size(np.asarray(left), self._size)
        if overlay is not None:
            view = self._annotated(view, overlay, X_BP)
        if right is not None:
            view = side_by_side(view, fit_to_size(np.asarray(right), self._size))
        info["wall_shown"] = time.time()
        self._server.publish(view, info)

    def _annotated(self, view: np.ndarray, overlay: _Overlay, X_BP: np.ndarray | None):
        """The first ranking drawn over the view, moved by the pan since the first image."""
        if not overlay.regions or X_BP is None:
            return view
        camera = self._overlay_camera
        shift = _pan_shift_px(camera, overlay.X_BP, X_BP)
        scale = np.array(self._size, dtype=float) / np.asarray(overlay.image_size, dtype=float)
        regions = [_moved_box(region, shift, scale) for region in overlay.regions]
        return annotate(view, regions, overlay.scores, choice=overlay.choice, title="autocam")


def _pan_shift_px(camera: OverlayCamera, X_BP_then: np.ndarray, X_BP_now: np.ndarray):
    """(2,) px: how far the phantom point under the lens moved in the image between two
    platform poses (a pan moves every point of the plane alike)."""
    p_W = camera.X_WC[:3, 3].copy()
    p_W[2] = X_BP_then[2, 3] + camera.plane_height_P  # on the plane, under the lens
    moved = X_BP_now[:3, :3] @ (X_BP_then[:3, :3].T @ (p_W - X_BP_then[:3, 3])) + X_BP_now[:3, 3]
    before = plane_to_pixels(p_W, K=camera.K, X_WC=camera.X_WC)
    after = plane_to_pixels(moved, K=camera.K, X_WC=camera.X_WC)
    return np.asarray(after, dtype=float).reshape(2) - np.asarray(before, dtype=float).reshape(2)


def _moved_box(region: Region, shift: np.ndarray, scale: np.ndarray) -> Region:
    """The region's box shifted (px of its image) then scaled to the view (box only: that
    is what `annotate` draws)."""
    x, y, w, h = region.box
    x0, y0 = (np.array([x, y], dtype=float) + shift) * scale
    w1, h1 = max(1, round(w * scale[0])), max(1, round(h * scale[1]))
    return Region(
        box=(round(x0), round(y0), w1, h1),
        contour=np.zeros((0, 2), np.int32),
        mask=np.ones((h1, w1), bool),
    )
