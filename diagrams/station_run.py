"""Running a station (teleoperation or autocam): simulated or real time, until the duration,
the caller's end condition, Ctrl-C or a Stop button (Meshcat's, the browser console's);
optional Meshcat recording (self-contained HTML), left-camera video and the run saved as a
demonstration (with the generated scene's experiment, seed, task, targets and ground truth
when the scenario generated it).

On every way out (the end, Ctrl-C, an exception) the platform is left holding its last safe
command (the Diagram simply stops stepping), and the hardware ports are closed, which homes
the platform first when the driver is configured so (`home_on_exit`); a further Ctrl-C
while they close is held back until they are closed. During the run, Ctrl-C sets a flag that
the loop reads after each step (`_CtrlC`) rather than raising wherever the main thread is,
so that it cannot be lost.

Real time: with the simulator's ``target_realtime_rate`` 1.0 the periodic events (the socket
polls, the control ticks, the serial writes) are paced on the wall clock: by `WakeOnDataPacer`
(diagrams/pacing.py) when the station receives dVRK datagrams, so that a datagram is polled as
soon as it arrives rather than at the next 1 ms tick; otherwise by Drake's Simulator. Before
the run the objects built so far are frozen out of the garbage collector (`gc.freeze`): its
full passes over pydrake's many objects otherwise stall the loop (DESIGN.md, "Measured
figures")."""

import dataclasses
import gc
import logging
import signal
import threading
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from dwellcam.analysis.common.files import write_atomically
from dwellcam.analysis.demonstrations.dataset import DatasetWriter
from dwellcam.analysis.streaming.server import FrameServer
from dwellcam.diagrams.pacing import WakeOnDataPacer
from dwellcam.diagrams.recorder import (
    TrajectorySampler,
    camera_meta,
    first_images,
    ground_truth_bodies,
)
from dwellcam.diagrams.scenario import SimulatedEndoscope, StationScenario, TeleopScenario
from dwellcam.diagrams.station import Station
from dwellcam.diagrams.teleop import build_teleop

STOP_BUTTON = "Stop"
_log = logging.getLogger(__name__)


@dataclasses.dataclass
class RunResult:
    simulated_time: float
    wall_time: float
    stopped_by: str
    """"duration", "ctrl-c" or "stop button"."""


def run_teleop(
    scenario: TeleopScenario,
    *,
    meshcat: Meshcat | None,
    console: FrameServer | None = None,
    **kwargs,
) -> RunResult:
    """Builds the scenario's teleoperation station (with the browser console when given its
    server) and runs it (`run_station`'s arguments)."""
    try:
        scenario.check_real_time()
    except ValueError:
        if console is not None:
            console.close()  # the station would have owned it
        raise
    station = build_teleop(scenario, meshcat=meshcat, console=console)
    return run_station(station, scenario, meshcat=meshcat, **kwargs)


class RunObserver:
    """What a run tells an observer, in order; an observer overrides what it needs. Each is
    given the station's own Context."""

    def initialized(self, context) -> None:
        """After the simulator is initialised, before the first step."""

    def stepped(self, context) -> bool:
        """After every step; True ends the run (stopped_by "done")."""
        return False

    def finished(self, context, stopped_by: str) -> None:
        """Once the run has ended, whatever ended it (before the ports close)."""


def run_station(
    station: Station,
    scenario: StationScenario,
    *,
    meshcat: Meshcat | None,
    duration: float | None = None,
    meshcat_html: Path | None = None,
    video: Path | None = None,
    video_fps: float = 10.0,
    step: float = 0.1,
    on_station=None,
    observers: list[RunObserver] = (),
    record: Path | None = None,
    record_name: str | None = None,
    sample_period: float = 0.02,
) -> RunResult:
    """Runs a built station (see the module docstring) and closes its ports: it owns the
    station from here on.

    Args:
      scenario: the station's scenario (its simulator settings, duration, camera).
      meshcat: the station's Meshcat (its Stop button ends the run); None for none. The
        station's console (`Station.console`), if any, has a Stop button too, is told when
        the run ends, and closes with the station.
      duration: s of simulated time, overriding the scenario's (inf: until stopped).
      meshcat_html: save the run as a self-contained Meshcat recording.
      video: write the left camera's frames (mp4 via OpenCV) at video_fps of simulated time.
      step: s of simulated time between checks of the stop button and the observers.
      on_station: optional callback(station, diagram) before the run starts (tests, logging).
      observers: told of the run's start, steps and end (`RunObserver`).
      record: a dataset folder: the run is saved as one demonstration (first images,
        trajectory sampled every sample_period s; ground-truth bodies in simulation, none on
        hardware), also when stopped by Ctrl-C or the stop button.
      record_name: the demonstration's folder name (default: teleop_<date>_<time>).
    """
    duration = scenario.duration if duration is None else duration
    observers = list(observers)
    try:
        scenario.check_real_time()
        if record is not None:
            observers.append(_RunRecording(scenario, station, root=record, name=record_name))
            step = min(step, sample_period)
        builder = DiagramBuilder()
        builder.AddNamedSystem("station", station.diagram)
        writer = None
        if video is not None:
            if "color_image_left" not in station.output_names:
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
        ApplySimulatorConfig(scenario.simulator, simulator)
        advance = simulator.AdvanceTo
        # Everything built so far lives as long as the run: keep it out of the garbage
        # collector's full passes (see the module docstring).
        gc.collect()
        gc.freeze()
        simulator.Initialize()
        context = simulator.get_context()
        station_context = station.diagram.GetMyContextFromRoot(context)
        receiver = next((p for p in station.ports if hasattr(p, "wake_sockets")), None)
        if receiver is not None and scenario.simulator.target_realtime_rate == 1.0:
            pacer = WakeOnDataPacer(
                simulator, sockets=receiver.wake_sockets(), period=scenario.control_period
            )
            advance = pacer.advance_to
        for observer in observers:
            observer.initialized(station_context)
        if meshcat is not None:
            meshcat.AddButton(STOP_BUTTON)
        if station.visualizer is not None and meshcat_html is not None:
            station.visualizer.StartRecording(set_transforms_while_recording=True)
        start = time.perf_counter()
        stopped_by = "duration"
        interrupted = _CtrlC()
        try:
            with interrupted:
                while context.get_time() < duration:
                    advance(min(duration, context.get_time() + step))
                    done = [observer.stepped(station_context) for observer in observers]
                    if interrupted.pressed:
                        stopped_by = "ctrl-c"
                        break
                    if _stop_pressed(meshcat, station):
                        stopped_by = "stop button"
                        break
                    if any(done):
                        stopped_by = "done"
                        break
        except KeyboardInterrupt:  # off the main thread, or raised by a caller's handler
            stopped_by = "ctrl-c"
        finally:
            wall = time.perf_counter() - start
            if station.console is not None:
                station.console.finish(f"stopped by {stopped_by}")
            if writer is not None:
                writer.Save()
            if station.visualizer is not None and meshcat_html is not None:
                station.visualizer.StopRecording()
                station.visualizer.PublishRecording()
                write_atomically(meshcat_html, meshcat.StaticHtml())
            if meshcat is not None:
                meshcat.DeleteButton(STOP_BUTTON, strict=False)
            for observer in observers:
                observer.finished(station_context, stopped_by)
        _log.info("stopped by %s at t = %.3f s", stopped_by, context.get_time())
        return RunResult(simulated_time=context.get_time(), wall_time=wall, stopped_by=stopped_by)
    finally:
        gc.unfreeze()
        _close_deferring_ctrl_c(station)


class _CtrlC:
    """Ctrl-C (SIGINT) during the run as a flag the run loop reads after each step.

    A KeyboardInterrupt is raised wherever the main thread happens to be, and CPython drops
    one raised inside a finaliser or a callback it cannot propagate from ("Exception
    ignored in ..."): a lost Ctrl-C leaves the platform following the master. The handler
    only sets a flag, so no Ctrl-C is lost; the loop stops within one `step` of simulated
    time. Only the main thread can install a handler; elsewhere nothing changes (the
    KeyboardInterrupt path stays)."""

    def __init__(self):
        self.pressed = False
        self._installed = False
        self._previous = None

    def __enter__(self) -> "_CtrlC":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._press)
            self._installed = True
        return self

    def _press(self, *_) -> None:
        self.pressed = True

    def __exit__(self, *_) -> None:
        if self._installed:
            previous = self._previous
            restored = signal.default_int_handler if previous is None else previous
            signal.signal(signal.SIGINT, restored)


def _stop_pressed(meshcat: Meshcat | None, station: Station) -> bool:
    """Whether Meshcat's or the console's Stop button was pressed."""
    if meshcat is not None and meshcat.GetButtonClicks(STOP_BUTTON) > 0:
        return True
    return station.console is not None and station.console.stop_requested


def _close_deferring_ctrl_c(station: Station) -> None:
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


class _RunRecording(RunObserver):
    """A run recorded as a demonstration (analysis/demonstrations/dataset.py's format)."""

    def __init__(self, scenario: StationScenario, station: Station, *, root: Path, name):
        if "color_image_left" not in station.output_names:
            raise ValueError("recording a run needs a camera in the scenario")
        self.scenario = scenario
        self.station = station
        self.root, self.name = Path(root), name
        self.sampler = TrajectorySampler()

    def initialized(self, context) -> None:
        ports = self.station.diagram
        self.left = np.array(ports.GetOutputPort("color_image_left").Eval(context).data[..., :3])
        self.right = None
        if "color_image_right" in self.station.output_names:
            image = ports.GetOutputPort("color_image_right").Eval(context)
            self.right = np.array(image.data[..., :3])
        self.X_WP = ports.GetOutputPort("X_BP_measured").Eval(context).GetAsMatrix4()
        self.labels = None  # an off-nominal twin lens: its masks from the render labels
        camera = self.scenario.camera
        if isinstance(camera, SimulatedEndoscope) and not camera.mounting.is_nominal:
            self.labels = np.array(ports.GetOutputPort("label_image_left").Eval(context).data)
        self.sampler.sample(ports, context)

    def stepped(self, context) -> bool:
        self.sampler.sample(self.station.diagram, context)
        return False

    def finished(self, context, stopped_by: str) -> None:
        self.save(self.root, self.name)

    def save(self, root: Path, name: str | None) -> None:
        if len(self.sampler) < 2:
            _log.warning("nothing recorded: the run ended before a second sample")
            return
        station, generated = self.station, self.station.generated
        name = name or time.strftime("teleop_%Y%m%d_%H%M%S")
        simulated = isinstance(self.scenario.camera, SimulatedEndoscope)
        bodies, masks = [], {}
        left, right = self.left, self.right
        if simulated:  # the twin knows its bodies; a generated scene knows the targets too
            bodies, masks = ground_truth_bodies(
                station.scene,
                station.camera,
                station.X_WC["left"],
                self.X_WP,
                targets=generated.targets if generated is not None else [],
                label_image=self.labels,
                labels=station.labels,
                pinhole=self.labels is None,
            )
            if generated is not None:  # the learner's first images, as scripted ones
                left, right = first_images(generated, left=left, right=right)
        meta = {
            "source": "hardware" if self.scenario.uses_hardware else "simulation",
            "master": type(getattr(self.scenario, "mtm", None)).__name__,
            "task": station.task,
            "camera": camera_meta(station, image_size=(left.shape[1], left.shape[0])),
            "bodies": bodies,
        }
        if generated is not None:
            meta["experiment"], meta["seed"] = generated.experiment, generated.seed
        if simulated:
            meta["scene_yaml"] = station.scene.dumps()
        writer = DatasetWriter(root)
        writer.write(
            name, meta=meta, left=left, right=right, trajectory=self.sampler.arrays(), masks=masks
        )
        _log.info("recorded the run as %s", Path(root) / name)
