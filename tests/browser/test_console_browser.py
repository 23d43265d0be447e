"""The surgeon's console in a real browser (Debian's Chromium, driven by Playwright) on a
running `dwellcam teleop` process: a generated experiment-2 scene, recorded.

One session (the module fixture) does what a person would: opens the console, checks the
keys follow the focus (Meshcat takes them when clicked, pointing at the view takes them
back), holds Space and ArrowRight until the platform has moved, releases Space with the
arrow still held, lets go, dwells, and presses Stop. The tests then check what it saw and
what the Diagram recorded. Nothing waits for a duration: every wait is for a condition,
with a generous timeout as a safety net only.

Skipped, naming the package, when Playwright or Chromium is missing (.ci/run installs
both, so CI never skips).
"""

import base64
import json
import socket
import subprocess
import sys
import time
import urllib.parse

import cv2
import numpy as np
import pytest

from dwellcam.analysis.demonstrations.dataset import open_dataset
from dwellcam.analysis.testing.browser import TeleopProcess, launch_chromium, missing_browser

pytestmark = pytest.mark.render

WAIT = 600.0
"""s: the safety net of every wait (a loaded 2-core machine renders slowly)."""
DWELL = 8.0
"""s of simulated time held still after the release: the servos settle (about 1 s), then the
learner's dwell filter needs 5 s."""
NAME = "browser_demo"


def wait_until(predicate, *, what: str, timeout: float = WAIT):
    """Polls until predicate() is truthy (returns it); fails naming `what` after timeout."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def grab(page) -> np.ndarray:
    """The endoscope view as the page shows it (its canvas, lossless)."""
    url = page.evaluate("window.dwellcamConsole.grab()")
    data = base64.b64decode(url.split(",", 1)[1])
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)


def frames_seen(page) -> list[dict]:
    return page.evaluate("window.__frames")


def port_closed(url: str) -> bool:
    parts = urllib.parse.urlsplit(url)
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=5).close()
    except ConnectionRefusedError:
        return True
    return False


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    reason = missing_browser()
    if reason is not None:
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    data = tmp_path_factory.mktemp("browser_demonstrations")
    seen = {"data": data, "console_messages": [], "page_errors": []}
    args = [
        "--experiment", "2", "--seed", "7", "--record", str(data), "--name", NAME,
        "--set", "camera: !SimulatedEndoscope {camera: {width_px: 384, height_px: 216}}",
        "--set", "console: {view_size: [320, 180], frame_rate: 10}",
    ]  # fmt: skip
    with TeleopProcess(args) as teleop, sync_playwright() as playwright:
        url = teleop.console_url(timeout=WAIT)
        browser = launch_chromium(playwright)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 720})
            page.set_default_timeout(WAIT * 1e3)  # every action's safety net
            page.on(
                "console",
                lambda message: seen["console_messages"].append((message.type, message.text)),
            )
            page.on("pageerror", lambda error: seen["page_errors"].append(str(error)))
            page.goto(url)
            _drive(page, seen)
            seen["exit_code"] = teleop.wait(timeout=WAIT)
            seen["output"] = teleop.output
            seen["console_closed"] = port_closed(url)
            seen["meshcat_closed"] = port_closed(seen["meshcat_url"])
        finally:
            browser.close()
    return seen


def _drive(page, seen: dict) -> None:
    console = "window.dwellcamConsole"
    page.wait_for_function(
        f"{console}.frames >= 2 && {console}.keys.includes('Space')", timeout=WAIT * 1e3
    )
    page.evaluate(
        f"""window.__frames = [];
        {console}.listeners.push((index, info) => window.__frames.push({{index, ...info}}));"""
    )
    seen["task"] = page.inner_text("#task")
    seen["meshcat_url"] = page.get_attribute("#meshcat", "src")

    # The focus: Meshcat takes the keys when clicked; pointing at the view takes them back.
    seen["keys_at_start"] = page.evaluate(f"{console}.keysActive")
    page.frame_locator("#meshcat").locator("body").click(position={"x": 200, "y": 300})
    page.wait_for_function(f"!{console}.keysActive", timeout=WAIT * 1e3)
    page.hover("#view")
    page.wait_for_function(f"{console}.keysActive", timeout=WAIT * 1e3)

    seen["before"] = grab(page)
    page.keyboard.down("Space")
    page.keyboard.down("ArrowRight")
    # The master to the right: the view moves right, the phantom (the platform) left.
    moved = wait_until(
        lambda: [f for f in frames_seen(page) if f["camera_pedal"] and f["pan_mm"][0] < -1.0],
        what="the platform to pan 1 mm",
    )
    seen["moved"] = moved[-1]
    seen["after_move"] = grab(page)

    page.keyboard.up("Space")  # the pedal released, the master still moving right

    def released_frames():
        after = moved[-1]["index"]
        return [f for f in frames_seen(page) if f["index"] > after and not f["camera_pedal"]]

    released = wait_until(released_frames, what="a frame with the pedal released")
    seen["released"] = released[0]
    wait_until(
        lambda: frames_seen(page)[-1]["t"] >= released[0]["t"] + 1.0,
        what="1 s of simulated time with the arrow still held",
    )
    page.keyboard.up("ArrowRight")

    # Held still: once the servos have settled, new frames are identical.
    def settled():
        frames = frames_seen(page)
        last = frames[-3:]
        return len(last) == 3 and all(f["pan_mm"] == last[0]["pan_mm"] for f in last)

    wait_until(settled, what="the platform to settle")
    seen["still_first"] = grab(page), frames_seen(page)[-1]
    wait_until(
        lambda: frames_seen(page)[-1]["index"] >= seen["still_first"][1]["index"] + 3,
        what="three newer frames",
    )
    seen["still_later"] = grab(page), frames_seen(page)[-1]
    wait_until(
        lambda: frames_seen(page)[-1]["t"] >= released[0]["t"] + DWELL,
        what="the dwell",
    )
    seen["frames"] = frames_seen(page)

    page.click("#stop")
    page.wait_for_function(f"{console}.ended !== null", timeout=WAIT * 1e3)
    seen["ended"] = page.evaluate(f"{console}.ended")
    seen["banner"] = page.inner_text("#ended")


def test_the_page_shows_the_task_and_owns_the_keys(session):
    assert session["task"] == "centre every blue body"
    assert session["keys_at_start"] is True
    assert session["meshcat_url"].startswith("http://")


def test_space_and_an_arrow_move_the_view_the_clutch_s_way(session):
    """ArrowRight moves the master +x in Mw: the platform pans -x (T_sw,mw, 180 deg about z)
    and the phantom's image moves left, so the view moves right."""
    moved = session["moved"]
    assert moved["engaged"] and moved["pan_mm"][0] < -1.0
    assert abs(moved["pan_mm"][1]) < 0.5 * abs(moved["pan_mm"][0])
    before = cv2.cvtColor(session["before"], cv2.COLOR_BGR2GRAY).astype(np.float32)
    after = cv2.cvtColor(session["after_move"], cv2.COLOR_BGR2GRAY).astype(np.float32)
    assert not np.array_equal(before, after)  # the view updated
    (dx, dy), _ = cv2.phaseCorrelate(before, after)
    assert dx < -2.0 and abs(dy) < abs(dx), (dx, dy)  # the image content moved left


def test_releasing_space_stops_the_platform(session):
    """After the release the arrow stayed held for 1 s more (the master moved 25 mm: 5 mm of
    platform if engaged); the platform only settles onto its last command."""
    frames = [f for f in session["frames"] if f["index"] >= session["released"]["index"]]
    assert not any(f["camera_pedal"] or f["engaged"] for f in frames)
    travel = abs(frames[-1]["pan_mm"][0] - session["released"]["pan_mm"][0])
    assert travel < 1.5, travel  # the servos' lag (tau 0.2 s at 5 mm/s: ~1 mm), no more

    demo = open_dataset(session["data"]).load(NAME)
    released = np.nonzero(demo.trajectory["pedal"] > 0.5)[0][-1] + 1
    commanded = demo.trajectory["X_BP_commanded"][released:, :3, 3]
    np.testing.assert_array_equal(commanded, np.broadcast_to(commanded[0], commanded.shape))
    master_x = demo.trajectory["X_MwM"][released:, 0, 3]
    assert master_x.max() - master_x.min() > 0.01  # while the master kept moving


def test_the_view_is_identical_while_the_platform_holds(session):
    (first, first_info), (later, later_info) = session["still_first"], session["still_later"]
    assert later_info["index"] >= first_info["index"] + 3  # newer frames, rendered anew
    assert later_info["t"] > first_info["t"]
    np.testing.assert_array_equal(first, later)


def test_stop_ends_the_run_and_the_ports_close(session):
    assert session["ended"] == "stopped by stop button"
    assert "stopped by stop button" in session["banner"]
    assert session["exit_code"] == 0, session["output"]
    assert "(stopped by stop button)" in session["output"]
    assert session["console_closed"] and session["meshcat_closed"]


def test_the_page_logs_no_errors(session):
    errors = [text for kind, text in session["console_messages"] if kind == "error"]
    assert errors == [] and session["page_errors"] == []


def test_the_demonstration_is_complete(session):
    demo = open_dataset(session["data"]).load(NAME)
    meta = demo.meta
    assert (meta["experiment"], meta["seed"]) == (2, 7)
    assert meta["task"] == "centre every blue body" and meta["source"] == "simulation"
    targets = [b for b in demo.bodies if b.is_target]
    assert targets and all(b.color == "blue" for b in targets)
    assert all(b.mask is not None for b in demo.bodies)
    assert not any(b.is_target for b in demo.bodies if b.color != "blue")
    assert demo.times[-1] - demo.times[0] > DWELL


def test_the_browser_demonstration_trains_a_model(session, tmp_path):
    """`dwellcam train` on the one demonstration: the paper's pipeline (the improved one
    holds out whole demonstrations, so it needs two or more)."""
    model = tmp_path / "model.json"
    result = subprocess.run(
        [sys.executable, "-m", "dwellcam", "train", "--data", str(session["data"])]
        + ["--out", str(model), "--pipeline", "paper"],
        capture_output=True,
        text=True,
        timeout=WAIT,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "trained the paper pipeline" in result.stdout and "of 1 demonstrations" in result.stdout
    assert json.loads(model.read_text())["meta"]["experiments"] == [2]
