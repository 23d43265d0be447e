"""Running a teleoperation station: simulated or real time, until the duration, Ctrl-C or the
Meshcat stop button; optional Meshcat recording (self-contained HTML) and left-camera video.

On every way out (the end, Ctrl-C, an exception) the platform is left holding its last safe
command (the Diagram simply stops stepping), and the hardware ports are closed, which homes
the platform first when the driver is configured so (`home_on_exit`); a further Ctrl-C
while they close is held back until they are closed.

Real time: with ``realtime_rate`` 1.0 Drake's Simulator paces the periodic events (the
socket polls, the control ticks, the serial writes) on the wall clock. Before the run the
objects built so far are frozen out of the garbage collector (`gc.freeze`): its full passes
over pydrake's many objects otherwise stall the loop for 20-40 ms."""

import dataclasses
import gc
import logging
import signal
import threading
import time
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dwellcam.diagrams.teleop import Scenario, TeleopStation, build_teleop

STOP_BUTTON = "Stop"
_log = logging.getLogger(__name__)


@dataclasses.dataclass
class RunResult:
    simulated_time: float
    wall_time: float
    stopped_by: str
    """"duration", "ctrl-c" or "stop button"."""


def run_teleop(
    scenario: Scenario,
    *,
    meshcat: Meshcat | None,
    duration: float | None = None,
    meshcat_html: Path | None = None,
    video: Path | None = None,
    video_fps: float = 10.0,
    step: float = 0.1,
    on_station=None,
) -> RunResult:
    """Builds and runs the scenario's station; see the module docstring.

    Args:
      meshcat: where to visualise (and where a MeshcatMtm reads its controls); None for none.
      duration: s of simulated time, overriding the scenario's (inf: until stopped).
      meshcat_html: save the run as a self-contained Meshcat recording.
      video: write the left camera's frames (mp4 via OpenCV) at video_fps of simulated time.
      step: s of simulated time between checks of the stop button.
      on_station: optional callback(station, diagram) before the run starts (tests, logging).
    """
    duration = scenario.duration if duration is None else duration
    if scenario.uses_hardware and scenario.realtime_rate != 1.0:
        raise ValueError(
            f"a scenario with hardware ports must run in real time (realtime_rate: 1.0), not "
            f"{scenario.realtime_rate}: the guard's speed limits are per simulated second"
        )
    station = build_teleop(scenario, meshcat=meshcat)
    try:
        builder = DiagramBuilder()
        builder.AddNamedSystem("station", station.diagram)
        writer = None
        if video is not None:
            if "color_image_left" not in _output_names(station):
                raise ValueError(
                    "--video needs a camera in the scenario (camera: !SimulatedEndoscope)"
                )
            from pydrake.visualization import VideoWriter

            writer = builder.AddSystem(
                VideoWriter(filename=str(video), fps=video_fps, backend="cv2")
            )
            builder.Connect(
                station.diagram.GetOutputPort("color_image_left"), writer.get_input_port()
            )
        diagram = builder.Build()
        if on_station is not None:
            on_station(station, diagram)
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(scenario.realtime_rate)
        # Everything built so far lives as long as the run: keep it out of the garbage
        # collector's full passes (see the module docstring).
        gc.collect()
        gc.freeze()
        simulator.Initialize()
        if meshcat is not None:
            meshcat.AddButton(STOP_BUTTON)
        if station.visualizer is not None and meshcat_html is not None:
            station.visualizer.StartRecording(set_transforms_while_recording=True)
        start = time.perf_counter()
        stopped_by = "duration"
        context = simulator.get_context()
        try:
            while context.get_time() < duration:
                target = min(duration, context.get_time() + step)
                simulator.AdvanceTo(target)
                if meshcat is not None and meshcat.GetButtonClicks(STOP_BUTTON) > 0:
                    stopped_by = "stop button"
                    break
        except KeyboardInterrupt:
            stopped_by = "ctrl-c"
        finally:
            wall = time.perf_counter() - start
            if writer is not None:
                writer.Save()
            if station.visualizer is not None and meshcat_html is not None:
                station.visualizer.StopRecording()
                station.visualizer.PublishRecording()
                _write_text(meshcat_html, meshcat.StaticHtml())
            if meshcat is not None:
                meshcat.DeleteButton(STOP_BUTTON, strict=False)
        _log.info("stopped by %s at t = %.3f s", stopped_by, context.get_time())
        return RunResult(simulated_time=context.get_time(), wall_time=wall, stopped_by=stopped_by)
    finally:
        gc.unfreeze()
        _close_deferring_ctrl_c(station)


def _close_deferring_ctrl_c(station: TeleopStation) -> None:
    """Closes the station's ports (homing the platform) with a further Ctrl-C held back
    until they are closed, then delivered; signals exist only in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        station.close()
        return
    pending = []
    previous = signal.signal(signal.SIGINT, lambda *_: pending.append(True))
    try:
        station.close()
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if previous is None else previous)
    if pending:
        raise KeyboardInterrupt


def _output_names(station: TeleopStation) -> set[str]:
    diagram = station.diagram
    return {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
