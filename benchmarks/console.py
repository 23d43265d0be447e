"""`dwellcam bench console`: the browser console's view, measured through a real browser.

- key to image: a `dwellcam teleop` process (the shipped sim_meshcat.yaml, real time, the
  view at 640x360) and Debian's Chromium on its console page, with the Meshcat iframe (as
  a user sees it; Chromium draws Meshcat's WebGL on the CPU here) and without it
  (`?meshcat=0`, `*_view_only`). Each trial holds Space (the
  pedal), then presses an arrow key; the page notes the key event's time and the time it
  draws the first frame whose pixels differ from the frame shown at the key press. Figures:
  the median and 95th percentile over the trials (ms), the frames per second the page drew
  while the trials ran, and the loop's real-time factor meanwhile (simulated seconds of the
  frames per wall second). The path measured: key event -> POST -> held keys -> the master's
  next poll (50 Hz) -> clutch -> guard -> IK -> the simulated servos' response (first order,
  0.2 s) -> the next pose handed to the view's renderer process (60 Hz of simulated time)
  -> its render (at most 15 frames/s) -> JPEG -> the page's request -> decode -> canvas;
  `stage_*` split it (STAGES). With `--baseline DIR` each run alternates with the
  baseline's (`*_baseline`, `*_ratio_to_baseline`).
- the view's render: one 640x360 colour image from a camera of that size (what the console
  does), against rendering the full 1920x1080 eye and shrinking it (the alternative), and
  the JPEG encoding of one view frame; each the median of `render_frames` frames.
"""

import os
import statistics
import sys
import time

import numpy as np

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.streaming.frames import encode_jpeg, fit_to_size
from dwellcam.analysis.testing.browser import TeleopProcess, launch_chromium, missing_browser
from dwellcam.benchmarks import render
from dwellcam.benchmarks.baseline import baseline_python, run_probe
from dwellcam.diagrams.twin import build_scene_preview

GOALS = {"view_fps": ">= 10", "key_to_image_ms_median": "<= 150"}
STAGES = ("key_to_moved_pose", "pose_to_view_image", "image_to_page", "page_to_drawn")
"""The key-to-image latency split at the first changed frame (medians over the trials, ms):
the key event to the Diagram's first pose that moved (the POST, the master's poll, the
clutch, IK, the servos' first motion, the next pose handed to the view), that pose to its
view image (waiting for the renderer, the render, fitting, overlay), the image to the
page's receipt of it (JPEG, the long poll's answer), and to its drawing (decode, canvas);
from wall clocks stamped in the frame's info and on the page (one machine, one clock)."""
VIEW_SIZE = (640, 360)
WAIT_MS = 120_000
"""ms: the safety net of every wait in the page."""

_PROBE = """
() => {
  const c = window.dwellcamConsole, view = document.getElementById("view");
  const context = view.getContext("2d", { willReadFrequently: true });
  const pixels = () => context.getImageData(0, 0, view.width, view.height).data;
  const probe = window.__probe = { latencies: [], stages: [], frames: [], pending: null };
  document.addEventListener("keydown", (event) => {
    if (event.code.startsWith("Arrow") && !event.repeat) {
      probe.pending = { t0: event.timeStamp, reference: pixels() };
    }
  }, true);
  const epoch = (ms) => (performance.timeOrigin + ms) / 1e3;  // s, as Python's time.time()
  c.listeners.push((index, info, now, received) => {
    probe.frames.push([now, info.t, info.pan_mm[0]]);
    const pending = probe.pending;
    if (pending === null) return;
    const data = pixels();
    for (let i = 0; i < data.length; i += 4) {
      if (data[i] !== pending.reference[i] || data[i + 1] !== pending.reference[i + 1]) {
        probe.latencies.push(now - pending.t0);
        probe.stages.push([epoch(pending.t0), info.wall_pose ?? NaN, info.wall_shown ?? NaN,
                           epoch(received), epoch(now)]);
        probe.pending = null;
        return;
      }
    }
  });
}
"""


def _settled(page) -> None:
    """Waits until the last three frames show the same platform pan (the servos at rest)."""
    page.wait_for_function(
        """() => { const f = window.__probe.frames.slice(-3);
                   return f.length === 3 && f.every((x) => x[2] === f[0][2]); }""",
        timeout=WAIT_MS,
    )


def _key_to_image(*, trials: int, meshcat: bool) -> dict:
    from playwright.sync_api import sync_playwright

    size = f"[{VIEW_SIZE[0]}, {VIEW_SIZE[1]}]"
    with TeleopProcess(["--set", f"console: {{view_size: {size}}}"]) as teleop:
        url = teleop.console_url(timeout=WAIT_MS / 1e3)
        with sync_playwright() as playwright:
            browser = launch_chromium(playwright)
            try:
                page = browser.new_page(viewport={"width": 1400, "height": 800})
                page.set_default_timeout(WAIT_MS)  # every action's safety net
                page.goto(url if meshcat else f"{url}?meshcat=0")
                page.wait_for_function("window.dwellcamConsole.frames >= 3", timeout=WAIT_MS)
                page.evaluate(_PROBE)
                page.locator("#view").focus()
                start = time.perf_counter()
                for trial in range(trials):
                    _settled(page)
                    page.keyboard.down("Space")
                    key = "ArrowRight" if trial % 2 == 0 else "ArrowLeft"  # stay in the box
                    page.keyboard.down(key)
                    page.wait_for_function(
                        f"window.__probe.latencies.length > {trial}", timeout=WAIT_MS
                    )
                    page.keyboard.up(key)
                    page.keyboard.up("Space")
                wall = time.perf_counter() - start
                probe = page.evaluate(
                    "({l: window.__probe.latencies, f: window.__probe.frames,"
                    " s: window.__probe.stages})"
                )
                page.click("#stop")
                page.wait_for_function("window.dwellcamConsole.ended !== null", timeout=WAIT_MS)
            finally:
                browser.close()
        teleop.wait(timeout=WAIT_MS / 1e3)
    latencies, frames = np.array(probe["l"]), np.array(probe["f"])
    drawn = frames[frames[:, 0] >= frames[-1, 0] - 1e3 * wall]
    span_s = (drawn[-1, 0] - drawn[0, 0]) / 1e3
    results = {
        "key_to_image_ms_median": float(np.median(latencies)),
        "key_to_image_ms_p95": float(np.percentile(latencies, 95)),
        "view_fps": (len(drawn) - 1) / span_s,
        "loop_realtime_factor_while_viewed": (drawn[-1, 1] - drawn[0, 1]) / span_s,
        "trials": len(latencies),
    }
    stages = np.diff(np.array(probe["s"], dtype=float), axis=1) * 1e3  # ms between stamps
    for column, name in enumerate(STAGES):
        if np.isfinite(stages[:, column]).all():
            results[f"stage_{name}_ms_median"] = float(np.median(stages[:, column]))
    return results


def _render_costs(*, frames: int) -> dict:
    """ms per view frame: a camera at the view's size vs the full eye shrunk to it."""
    scene = render._scene()
    results = {}
    for key, camera in (
        ("view_render_ms", EndoscopeCamera().with_size(*VIEW_SIZE)),
        ("full_render_ms", EndoscopeCamera()),
    ):
        preview = build_scene_preview(scene=scene, camera=camera, eyes=("left",))
        median, _, _ = render._time_frames(preview, ["left_color"], frames)
        results[key] = 1e3 * median
    full = np.zeros((1080, 1920, 3), np.uint8)
    full[::7] = 200
    view = fit_to_size(full, VIEW_SIZE)
    for key, work in (
        ("shrink_full_ms", lambda: fit_to_size(full, VIEW_SIZE)),
        ("jpeg_view_ms", lambda: encode_jpeg(view, quality=80)),
    ):
        times = []
        for _ in range(max(frames, 5)):
            t = time.perf_counter()
            work()
            times.append(time.perf_counter() - t)
        results[key] = 1e3 * statistics.median(times)
    results["full_render_and_shrink_ratio_to_view_render"] = (
        results["full_render_ms"] + results["shrink_full_ms"]
    ) / results["view_render_ms"]
    return results


_PROBE_KEY_TO_IMAGE = """
import json, sys
from dwellcam.benchmarks import console
arguments = json.loads(sys.argv[1])
print(json.dumps(console._key_to_image(**arguments)))
"""
"""The key-to-image trials in a fresh process (this checkout's or the baseline's)."""

COMPARED = ("key_to_image_ms_median", "key_to_image_ms_p95", "view_fps")


def run(*, trials: int = 20, render_frames: int = 8, baseline: str | None = None) -> dict:
    """The figures (module docstring); with `baseline` (a checkout with its own .venv,
    benchmarks/baseline.py) each key-to-image run alternates with the baseline's (``*_baseline``
    and this checkout's ratio to it: < 1 is faster for latencies, > 1 faster for frame rates)."""
    reason = missing_browser()
    if reason is not None:
        raise RuntimeError(f"dwellcam bench console needs a browser: {reason}")
    python = baseline_python(baseline) if baseline else None
    results = {}
    for meshcat, suffix in ((True, ""), (False, "_view_only")):
        sides = [("", None)] if python is None else [("", sys.executable), ("_baseline", python)]
        if meshcat:
            sides.reverse()  # alternate the order: neither side always runs first
        for side, interpreter in sides:
            if interpreter is None:
                figures = _key_to_image(trials=trials, meshcat=meshcat)
            else:
                arguments = {"trials": trials, "meshcat": meshcat}
                figures = run_probe(_PROBE_KEY_TO_IMAGE, arguments, python=interpreter)
            if not meshcat:
                figures["loop_realtime_factor"] = figures.pop("loop_realtime_factor_while_viewed")
                figures.pop("trials")
            results.update({f"{key}{suffix}{side}": value for key, value in figures.items()})
        if python is not None:
            for key in COMPARED:
                results[f"{key}{suffix}_ratio_to_baseline"] = (
                    results[f"{key}{suffix}"] / results[f"{key}{suffix}_baseline"]
                )
    results.update(_render_costs(frames=render_frames))
    results["load_average_1min"] = os.getloadavg()[0]
    return results
