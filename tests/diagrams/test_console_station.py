"""A station with the browser console, without a browser: its own view-sized camera (in a
renderer process of its own, or in the Diagram), frames with the Diagram's status, the
console's Stop button, and a recorded generated scene."""

import json
import socket
import threading
import urllib.error
import urllib.request

import numpy as np
import pytest

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.demonstrations.dataset import open_dataset
from dwellcam.analysis.streaming.frames import decode_jpeg
from dwellcam.analysis.streaming.render_process import RenderProcess
from dwellcam.analysis.streaming.server import ConsoleConfig, FrameServer
from dwellcam.diagrams.scenario import (
    ExperimentScene,
    SimulatedEndoscope,
    VideoCaptureCamera,
    load_scenario,
)
from dwellcam.diagrams.station_run import RunObserver, run_station, run_teleop
from dwellcam.diagrams.teleop import build_teleop
from dwellcam.models import model_path

pytestmark = pytest.mark.render


def scripted(**console) -> object:
    scenario = load_scenario(model_path("scenarios/sim_scripted.yaml"))
    scenario.camera = SimulatedEndoscope(camera=EndoscopeCamera().with_size(192, 108))
    scenario.console = ConsoleConfig(view_size=[96, 54], frame_rate=10.0, **console)
    scenario.simulator.target_realtime_rate = 0.0
    return scenario


class Page:
    """What the console page does for frames: asks for the next one until the run ends."""

    def __init__(self, server: FrameServer):
        self.infos: list[dict] = []
        self._url = server.url
        self.thread = threading.Thread(target=self._run)
        self.thread.start()

    def _run(self) -> None:
        index = -1
        while True:
            try:
                r = urllib.request.urlopen(f"{self._url}frame.jpg?after={index}", timeout=60)
            except urllib.error.URLError:
                return  # closed before this page saw the end (it does not poll the status)
            with r:
                if r.headers.get("X-Run-Ended"):
                    return
                if r.status == 200:
                    index = int(r.headers["X-Frame-Index"])
                    self.infos.append(json.loads(r.headers["X-Frame-Info"]))


def test_the_view_has_its_own_small_camera_and_frames_carry_the_status():
    scenario = scripted(render_process=False)
    server = FrameServer(config=scenario.console)
    station = build_teleop(scenario, console=server)
    view = station.diagram.GetSubsystemByName("view_left")
    assert view.color_image_output_port().Allocate().get_value().width() == 96
    page = Page(server)
    with server._changed:  # the page is asking before the run starts
        server._changed.wait_for(lambda: server._watchers > 0, timeout=60)
    result = run_station(station, scenario, meshcat=None, duration=3.0)
    page.thread.join(timeout=60)
    assert result.stopped_by == "duration"
    assert {"t", "pan_mm", "camera_pedal", "engaged", "limited"} <= set(page.infos[-1])
    # demo_motion.csv: the pedal is pressed and the master pans +x: the platform -x.
    assert any(info["engaged"] for info in page.infos)
    assert page.infos[-1]["pan_mm"][0] < -1.0
    with pytest.raises(ConnectionRefusedError):  # closed with the station
        socket.create_connection(("127.0.0.1", server.port), timeout=5)


class PannedInConsole(RunObserver):
    """Keeps the console's first frame; ends the run once the console has sent a frame whose
    platform has panned 1 mm in -x since."""

    def __init__(self, console: FrameServer):
        self.console = console
        self.first = None

    def stepped(self, context) -> bool:
        frame = self.console.frame
        if frame is not None and self.first is None:
            self.first = frame
        return frame is not None and frame.info["pan_mm"][0] < self.first.info["pan_mm"][0] - 1


def test_the_view_renders_in_its_own_process_from_the_platform_pose():
    """The default: the Diagram has no view camera, it hands the platform's pose to the
    renderer process, whose frames show the pan (with their status) and differ from the
    first; the process ends with the station."""
    scenario = scripted()
    scenario.simulator.target_realtime_rate = 1.0  # as teleop runs
    server = FrameServer(config=scenario.console)
    station = build_teleop(scenario, console=server)
    systems = {system.get_name() for system in station.diagram.GetSystems()}
    assert "view_left" not in systems and "console_view" in systems
    (renderer,) = [port for port in station.ports if isinstance(port, RenderProcess)]
    assert renderer.wait_ready(timeout=120)  # built and warmed up before the run starts
    with server._changed:  # a page watching
        server._watchers += 1
    observer = PannedInConsole(server)
    result = run_station(station, scenario, meshcat=None, duration=600.0, observers=[observer])
    assert result.stopped_by == "done"
    frame = server.frame
    assert {"t", "pan_mm", "camera_pedal", "engaged", "limited"} <= set(frame.info)
    assert frame.info["engaged"]
    view = decode_jpeg(frame.jpeg)
    assert view.shape == (54, 96, 3)
    assert np.abs(view.astype(int) - decode_jpeg(observer.first.jpeg).astype(int)).max() > 30
    assert not renderer.alive  # ended with the station


def test_the_console_stop_button_ends_the_run():
    scenario = scripted()
    server = FrameServer(config=scenario.console)
    request = urllib.request.Request(f"{server.url}stop", data=b"")
    with urllib.request.urlopen(request, timeout=60) as response:
        assert response.status == 204
    result = run_teleop(scenario, meshcat=None, console=server, duration=float("inf"))
    assert result.stopped_by == "stop button"
    assert server.ended == "stopped by stop button"


def test_a_generated_scene_is_recorded_with_its_task_and_targets(tmp_path):
    scenario = scripted()
    scenario.experiment_scene = ExperimentScene(experiment=2, seed=7)
    result = run_teleop(scenario, meshcat=None, duration=0.5, record=tmp_path, record_name="run")
    assert result.stopped_by == "duration"
    demo = open_dataset(tmp_path).load("run")
    assert (demo.meta["experiment"], demo.meta["seed"]) == (2, 7)
    assert demo.meta["task"] == "centre every blue body"
    assert demo.meta["master"] == "ScriptedMtm"
    targets = {b.name for b in demo.bodies if b.is_target}
    assert targets and targets == {b.name for b in demo.bodies if b.color == "blue"}


class ShownInConsole(RunObserver):
    """Ends the run once the console has sent a frame showing the camera's pattern."""

    def __init__(self, console: FrameServer):
        self.console = console

    def stepped(self, context) -> bool:
        frame = self.console.frame
        if frame is None:
            return False
        view = decode_jpeg(frame.jpeg).astype(int)
        return abs(view[:, : view.shape[1] // 2].mean() - 220) < 10 and view[:, -4:].mean() < 30


def test_a_video_camera_is_shown_in_the_console():
    """A hardware-in-the-loop rehearsal's camera: one FrameServer serves MJPEG as the
    endoscope (VideoCaptureCamera opens the URL through OpenCV), the station's console shows
    it, shrunk to the view's size."""
    frame = np.zeros((72, 128, 3), np.uint8)
    frame[:, :64] = 220  # left half bright
    with FrameServer(config=ConsoleConfig(jpeg_quality=95)) as camera:
        stop = threading.Event()

        def feed():  # a camera: a frame every 30 ms
            while not stop.wait(0.03):
                camera.publish(frame)

        feeder = threading.Thread(target=feed)
        feeder.start()
        try:
            scenario = scripted()
            scenario.camera = VideoCaptureCamera(source=camera.stream_url, width=128, height=72)
            scenario.simulator.target_realtime_rate = 1.0  # a hardware camera: real time
            console = FrameServer(config=scenario.console)
            station = build_teleop(scenario, console=console)
            with console._changed:  # a page watching
                console._watchers += 1
            observer = ShownInConsole(console)
            result = run_station(
                station, scenario, meshcat=None, duration=120.0, observers=[observer]
            )
        finally:
            stop.set()
            feeder.join()
    assert result.stopped_by == "done"
    assert decode_jpeg(console.frame.jpeg).shape == (54, 96, 3)
