"""The functions that add each scenario variant to a station's Diagram (wiring only).

Each adder is registered with its YAML tag (diagrams/scenario.py) by ``@KIND.adder(Tag)`` and
takes the tag's config and the `StationParts` being wired. Every variant of a kind has the
same ports, so nothing else changes when a simulated part is swapped for a hardware one:

* master sources give `X_MwM`, `camera_pedal`, `valid` (see systems/camera_clutch.py);
* platforms take `X_BP_commanded` and give `X_BP_measured`, `servo_angles_measured`, and
  `servo_angles_commanded` when our IK drives the servos (`PlatformPorts`);
* cameras give `color_image_left` (and `color_image_right` when there is a right eye),
  `label_image_left` (rendered), `camera_stale` and `camera_status` (video) (`CameraPorts`).

A hardware port system is appended to `StationParts.ports`, which the station closes.

With a console (the browser's endoscope view, analysis/streaming), the simulated endoscope
gets a camera of its own at the view's size (cheaper than rendering the full size and
shrinking it: benchmarks/console.py), by default in a renderer process of its own posed from
the platform (diagrams/console_renderer.py), else in the Diagram (rendered only when the
view needs a frame); the Meshcat master takes its keys from the console page.
"""

import dataclasses
import logging

import numpy as np
from pydrake.geometry import Meshcat, SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort

from dwellcam.analysis.camera.calibration import CameraCalibration, CameraModel
from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.demonstrations.mtm_script import MtmScript
from dwellcam.analysis.demonstrations.rosbag_mtm import read_mtm_bag
from dwellcam.analysis.platform.kinematics import StewartGeometry
from dwellcam.analysis.streaming.render_process import RenderProcess
from dwellcam.analysis.streaming.server import FrameServer
from dwellcam.analysis.twin.scene import PhantomScene
from dwellcam.diagrams.console_renderer import start_view_renderer
from dwellcam.diagrams.scenario import (
    CAMERAS,
    MTM_SOURCES,
    PLATFORMS,
    DvrkSocketMtm,
    DynamixelServos,
    MeshcatMtm,
    RosbagMtm,
    ScriptedMtm,
    SimulatedEndoscope,
    SimulatedPlatform,
    SprkFirmwareSerial,
    VideoCaptureCamera,
    resolve_path,
)
from dwellcam.diagrams.twin import add_sprk_and_phantom, add_stereo_endoscope
from dwellcam.systems.console_view import OverlayCamera
from dwellcam.systems.hardware.dvrk_socket_receiver import DvrkSocketReceiver
from dwellcam.systems.hardware.dynamixel_driver import DynamixelDriver
from dwellcam.systems.hardware.sprk_firmware_driver import SprkFirmwareDriver
from dwellcam.systems.hardware.video_capture_reader import VideoCaptureReader
from dwellcam.systems.meshcat_mtm_controls import MeshcatMtmControls
from dwellcam.systems.mtm_script_player import MtmScriptPlayer
from dwellcam.systems.simulated_servos import SimulatedServos
from dwellcam.systems.stewart_forward_kinematics import StewartForwardKinematics
from dwellcam.systems.stewart_platform_ik import StewartPlatformIk

MASTER_OUTPUTS = ("X_MwM", "camera_pedal", "valid")
_log = logging.getLogger(__name__)

FK_WARM_START_PERIOD = 0.1
"""s between the simulated platform's FK warm-start refreshes: the servos' 0.2 s lag moves the
plate little in 0.1 s, so Newton from there still converges in a few iterations, and an
unread FK costs 10 solves per simulated second whatever the loop's rate."""


@dataclasses.dataclass
class PlatformPorts:
    X_BP_commanded: InputPort
    X_BP_measured: OutputPort
    servo_angles_measured: OutputPort
    servo_angles_commanded: OutputPort | None = None
    """The angles our IK sends (simulation, Dynamixel); None when the firmware does IK."""


@dataclasses.dataclass
class Twin:
    """The digital twin in the Diagram: the SPRK drawing with the phantom."""

    scene_graph: SceneGraph
    plant: MultibodyPlant
    labels: dict[str, int]
    """Foreign-body name -> render label."""


@dataclasses.dataclass
class CameraPorts:
    camera: EndoscopeCamera
    """The nominal endoscope (image size, field of view)."""
    model: CameraModel
    """What maps pixels to the platform: the calibration, else the nominal camera."""
    outputs: dict[str, OutputPort]
    """color_image_left, color_image_right, label_image_left, camera_stale, camera_status
    (those there)."""
    view_outputs: dict[str, OutputPort] = dataclasses.field(default_factory=dict)
    """Eye -> colour image at the console view's size (simulated, with a console rendering
    in the simulator's thread); empty: the console shrinks `outputs`' images."""
    view_renderer: RenderProcess | None = None
    """The console view's renderer process (simulated, with a console's `render_process`):
    the console hands it the platform's pose instead of reading images."""

    @property
    def X_WC(self) -> dict[str, np.ndarray]:
        """Eye -> (4, 4) the lens's optical frame in W, as the pixel mapping knows it."""
        return self.model.X_WC


def camera_model(
    camera: EndoscopeCamera,
    calibration_file: str,
    plane_height_W: float,
    *,
    warn_nominal: bool,
) -> CameraModel:
    """The scenario camera's pixel mapping: its calibration file, else the nominal camera
    (saying so when `warn_nominal`: hardware, or a simulated lens that is not nominal)."""
    if calibration_file:
        path = resolve_path(calibration_file)
        calibration = CameraCalibration.load(path)
        return CameraModel.from_calibration(
            calibration, width_px=camera.width_px, height_px=camera.height_px, source=str(path)
        )
    if warn_nominal:
        _log.warning(
            "no camera calibration (calibration_file): pixels are mapped to the platform with "
            "the nominal camera (straight down, axes along the platform's, the nominal field "
            "of view); run `dwellcam calibrate` for this rig"
        )
    return CameraModel.nominal(camera, plane_height_W)


@dataclasses.dataclass
class ConsoleOverlay:
    """What the front offers the console to draw over the view (the autocam's ranking)."""

    candidates: OutputPort
    ranked_viewpoints: OutputPort
    camera: OverlayCamera


@dataclasses.dataclass
class StationParts:
    """What the adders share while one station is wired."""

    builder: DiagramBuilder
    geometry: StewartGeometry
    scene: PhantomScene
    period: float
    """s, the control period."""
    meshcat: Meshcat | None
    console: FrameServer | None = None
    """The browser console's server (None: no console)."""
    ports: list = dataclasses.field(default_factory=list)
    """Systems holding outside resources (hardware ports, the console's server), in the
    order added (the station closes them)."""
    console_status: dict[str, OutputPort] = dataclasses.field(default_factory=dict)
    """(1,) ports the console page shows as on / off, by name (camera_pedal, engaged, ...)."""
    console_overlay: ConsoleOverlay | None = None
    platform: PlatformPorts | None = None
    twin: Twin | None = None
    camera: CameraPorts | None = None

    @property
    def plane_height_W(self) -> float:
        """z of the phantom plane in W at home."""
        return self.scene.plane_height_W_at_home(self.geometry)

    def port_system(self, name: str, system):
        """Adds a hardware port system (closed with the station)."""
        added = self.builder.AddNamedSystem(name, system)
        self.ports.append(added)
        return added

    def add_twin(self) -> Twin:
        """The SPRK drawing and phantom, posed from the measured platform (added once)."""
        if self.twin is None:
            sprk = add_sprk_and_phantom(self.builder, geometry=self.geometry, scene=self.scene)
            self.builder.Connect(self.platform.servo_angles_measured, sprk.servo_angles_input)
            self.builder.Connect(self.platform.X_BP_measured, sprk.X_BP_input)
            self.twin = Twin(sprk.scene_graph, sprk.plant, dict(sprk.labels))
        return self.twin


# ---------------------------------------------------------------------- master sources


@MTM_SOURCES.adder(ScriptedMtm)
def _add_scripted_mtm(config: ScriptedMtm, parts: StationParts):
    if config.script is not None:
        script = config.script
    elif config.script_file:
        script = MtmScript.load(resolve_path(config.script_file))
    else:
        script = MtmScript()  # a master at rest, pedal released
    return parts.builder.AddNamedSystem("mtm", MtmScriptPlayer(script=script))


@MTM_SOURCES.adder(RosbagMtm)
def _add_rosbag_mtm(config: RosbagMtm, parts: StationParts):
    if not config.bag_file:
        raise ValueError("a RosbagMtm needs bag_file (a ROS 1 .bag or a ROS 2 bag folder)")
    script = read_mtm_bag(
        resolve_path(config.bag_file),
        arm=config.arm,
        pose_topic=config.pose_topic,
        pedal_topic=config.pedal_topic,
    )
    return parts.builder.AddNamedSystem("mtm", MtmScriptPlayer(script=script))


@MTM_SOURCES.adder(MeshcatMtm)
def _add_meshcat_mtm(config: MeshcatMtm, parts: StationParts):
    if parts.meshcat is None:
        raise ValueError("a MeshcatMtm needs Meshcat (visualization: enable_meshcat_creation)")
    held_keys = parts.console.keys if parts.console is not None else None
    return parts.builder.AddNamedSystem(
        "mtm", MeshcatMtmControls(meshcat=parts.meshcat, config=config, held_keys=held_keys)
    )


@MTM_SOURCES.adder(DvrkSocketMtm)
def _add_dvrk_socket_mtm(config: DvrkSocketMtm, parts: StationParts):
    return parts.port_system("mtm", DvrkSocketReceiver(config=config))


# --------------------------------------------------------------------------- platforms


def _add_ik(parts: StationParts, *, period: float) -> StewartPlatformIk:
    return parts.builder.AddNamedSystem(
        "ik", StewartPlatformIk(geometry=parts.geometry, period=period)
    )


@PLATFORMS.adder(SimulatedPlatform)
def _add_simulated_platform(config: SimulatedPlatform, parts: StationParts) -> PlatformPorts:
    if not config.period > 0:
        raise ValueError(f"SimulatedPlatform.period must be > 0 s, got {config.period}")
    builder = parts.builder
    ik = _add_ik(parts, period=config.period)
    servos = builder.AddNamedSystem(
        "servos",
        SimulatedServos(geometry=parts.geometry, config=config.servos, period=config.period),
    )
    # FK runs when its output is read (recording, Meshcat, the twin); its warm start is
    # refreshed every FK_WARM_START_PERIOD, so the loop does not pay for it every step.
    fk = builder.AddNamedSystem(
        "fk", StewartForwardKinematics(geometry=parts.geometry, period=FK_WARM_START_PERIOD)
    )
    builder.Connect(ik.GetOutputPort("servo_angles"), servos.GetInputPort("servo_angles_commanded"))
    builder.Connect(servos.GetOutputPort("servo_angles_measured"), fk.GetInputPort("servo_angles"))
    return PlatformPorts(
        X_BP_commanded=ik.GetInputPort("X_BP_desired"),
        X_BP_measured=fk.GetOutputPort("X_BP"),
        servo_angles_measured=servos.GetOutputPort("servo_angles_measured"),
        servo_angles_commanded=ik.GetOutputPort("servo_angles"),
    )


@PLATFORMS.adder(SprkFirmwareSerial)
def _add_sprk_firmware(config: SprkFirmwareSerial, parts: StationParts) -> PlatformPorts:
    driver = parts.port_system(
        "platform_driver", SprkFirmwareDriver(config=config, geometry=parts.geometry)
    )
    return PlatformPorts(
        X_BP_commanded=driver.GetInputPort("X_BP_commanded"),
        X_BP_measured=driver.GetOutputPort("X_BP_measured"),
        servo_angles_measured=driver.GetOutputPort("servo_angles_measured"),
    )


@PLATFORMS.adder(DynamixelServos)
def _add_dynamixel_servos(config: DynamixelServos, parts: StationParts) -> PlatformPorts:
    ik = _add_ik(parts, period=parts.period)
    servos = parts.port_system("servos", DynamixelDriver(config=config, geometry=parts.geometry))
    parts.builder.Connect(
        ik.GetOutputPort("servo_angles"), servos.GetInputPort("servo_angles_commanded")
    )
    return PlatformPorts(
        X_BP_commanded=ik.GetInputPort("X_BP_desired"),
        X_BP_measured=servos.GetOutputPort("X_BP_measured"),
        servo_angles_measured=servos.GetOutputPort("servo_angles_measured"),
        servo_angles_commanded=ik.GetOutputPort("servo_angles"),
    )


# ----------------------------------------------------------------------------- cameras


@CAMERAS.adder(SimulatedEndoscope)
def _add_simulated_endoscope(config: SimulatedEndoscope, parts: StationParts) -> CameraPorts:
    twin = parts.add_twin()
    camera = config.camera
    endoscope = add_stereo_endoscope(
        parts.builder,
        twin.scene_graph,
        camera=camera,
        X_WC_left=camera.X_WC(parts.plane_height_W),
        lighting=parts.scene.lighting,
        renderer=config.renderer,
        mounting=config.mounting,
        eyes=("left", "right") if config.stereo else ("left",),
    )
    outputs = {f"color_image_{eye}": endoscope.color_output(eye) for eye in endoscope.sensors}
    outputs["label_image_left"] = endoscope.label_output("left")
    view_outputs, view_renderer = {}, None
    console = parts.console.config if parts.console is not None else None
    if console is not None and console.render_process:
        view_renderer = start_view_renderer(
            scene=parts.scene,
            geometry=parts.geometry,
            camera=camera.with_size(*console.view_size),
            renderer=config.renderer,
            mounting=config.mounting,
            eyes=("left", "right") if console.stereo else ("left",),
            max_rate=console.frame_rate,
        )
        parts.ports.append(view_renderer)  # closed with the station
    elif console is not None:
        view = add_stereo_endoscope(
            parts.builder,
            twin.scene_graph,
            camera=camera.with_size(*console.view_size),
            X_WC_left=camera.X_WC(parts.plane_height_W),
            lighting=parts.scene.lighting,
            renderer=config.renderer,
            eyes=("left", "right") if console.stereo else ("left",),
            prefix="view",
            mounting=config.mounting,
        )
        view_outputs = {eye: view.color_output(eye) for eye in view.sensors}
    model = camera_model(
        camera,
        config.calibration_file,
        parts.plane_height_W,
        warn_nominal=not config.mounting.is_nominal,
    )
    return CameraPorts(
        camera=camera,
        model=model,
        outputs=outputs,
        view_outputs=view_outputs,
        view_renderer=view_renderer,
    )


@CAMERAS.adder(VideoCaptureCamera)
def _add_video_capture(config: VideoCaptureCamera, parts: StationParts) -> CameraPorts:
    capture = parts.port_system("video_capture", VideoCaptureReader(config=config))
    outputs = {"color_image_left": capture.GetOutputPort("color_image")}
    if config.stereo_split:
        outputs["color_image_right"] = capture.GetOutputPort("color_image_right")
    outputs["camera_stale"] = capture.GetOutputPort("stale")
    outputs["camera_status"] = capture.GetOutputPort("status")
    model = camera_model(
        config.camera, config.calibration_file, parts.plane_height_W, warn_nominal=True
    )
    if not config.stereo_split:
        model = dataclasses.replace(model, X_WC={"left": model.X_WC["left"]})
    return CameraPorts(camera=config.camera, model=model, outputs=outputs)
