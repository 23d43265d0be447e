"""The console without Meshcat (`dwellcam teleop --no-meshcat --console`, as with a dVRK
master on the real rig): the view alone, no keys captured, the end of the run shown; in a
real browser (skipped, naming the package, without Playwright or Chromium)."""

import pytest

from dwellcam.analysis.testing.browser import TeleopProcess, launch_chromium, missing_browser
from tests.paths import SCENARIOS

pytestmark = pytest.mark.render

WAIT_MS = 600_000
"""ms: the safety net of every wait."""


def test_the_view_alone_until_the_run_ends():
    reason = missing_browser()
    if reason is not None:
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    args = [
        "--scenario", str(SCENARIOS / "sim_scripted.yaml"), "--no-meshcat", "--console",
        "--set", "camera: !SimulatedEndoscope {camera: {width_px: 192, height_px: 108}}",
        "--set", "console: {view_size: [192, 108], frame_rate: 10}",
    ]  # fmt: skip
    errors = []
    with TeleopProcess(args) as teleop, sync_playwright() as playwright:
        url = teleop.console_url(timeout=WAIT_MS / 1e3)
        browser = launch_chromium(playwright)
        try:
            page = browser.new_page()
            page.set_default_timeout(WAIT_MS)  # every action's safety net
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(url)
            page.wait_for_function("window.dwellcamConsole.frames >= 2", timeout=WAIT_MS)
            page.wait_for_function("document.getElementById('meshcat') === null", timeout=WAIT_MS)
            task, keys = page.inner_text("#task"), page.inner_text("#keys")
            page.wait_for_function("window.dwellcamConsole.ended !== null", timeout=WAIT_MS)
            ended = page.evaluate("window.dwellcamConsole.ended")
        finally:
            browser.close()
        code = teleop.wait(timeout=WAIT_MS / 1e3)
    assert code == 0, teleop.output
    assert task == "teleoperation" and keys == ""  # a scripted master listens to no key
    assert ended == "stopped by duration"
    assert errors == []
