"""The teleoperation Diagram: master -> camera clutch -> workspace guard -> platform, with the
digital twin's scene, the endoscope and Meshcat, wired from a `Scenario` (YAML).

Alternatives are YAML-tagged union members, as in Drake's hardware_sim:

  mtm:      !ScriptedMtm {script_file: motion.csv} | !MeshcatMtm {} | !DvrkSocketMtm {...}
  platform: !SimulatedPlatform {} | !SprkFirmwareSerial {port: ...} | !DynamixelServos {...}
  camera:   !SimulatedEndoscope {} | !VideoCaptureCamera {source: ...} | null

Every alternative has the same ports, so nothing else changes when a simulated part is
swapped for a hardware one, and the WorkspaceGuard always sits between the clutch and the
platform driver.

Exported ports of the built Diagram (the "station"):
  X_MwM, camera_pedal, valid              the master source's outputs
  X_BP_desired, engaged                   the clutch's outputs
  X_BP_commanded, limited                 the guard's outputs (what the platform is sent)
  X_BP_measured, servo_angles_measured    the platform's outputs
  servo_angles_commanded                  when our IK drives the servos (simulation, Dynamixel)
  color_image_left, color_image_right     the endoscope (simulated: both eyes; video capture:
                                          left, and right with a stereo split)
  label_image_left                        the simulated left eye's render labels
  X_WC_left                               the left lens's optical frame in W (RigidTransform)
"""

import dataclasses
import typing
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Rgba, Role
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from dwellcam.analysis.camera_model import EndoscopeCamera, frustum_segments
from dwellcam.analysis.clutch import ClutchConfig
from dwellcam.analysis.guard import GuardConfig
from dwellcam.analysis.kinematics import StewartGeometry
from dwellcam.analysis.mtm_script import MtmScript
from dwellcam.analysis.scene import PhantomScene
from dwellcam.analysis.servo_model import ServoModelConfig
from dwellcam.diagrams.scene import RendererConfig, add_sprk_and_phantom, add_stereo_endoscope
from dwellcam.systems import dvrk_socket_mtm as dvrk_socket_mtm_system
from dwellcam.systems import dynamixel_servos as dynamixel_servos_system
from dwellcam.systems import meshcat_mtm as meshcat_mtm_system
from dwellcam.systems import scripted_mtm as scripted_mtm_system
from dwellcam.systems import sprk_firmware_serial as sprk_firmware_serial_system
from dwellcam.systems import video_capture_camera as video_capture_camera_system
from dwellcam.systems.camera_clutch import CameraClutch
from dwellcam.systems.simulated_servos import SimulatedServos
from dwellcam.systems.stewart_forward_kinematics import StewartForwardKinematics
from dwellcam.systems.stewart_platform import StewartPlatformIk
from dwellcam.systems.workspace_guard import WorkspaceGuard

# ------------------------------------------------------------------ scenario dataclasses
# The class names are the YAML tags.


@dataclasses.dataclass
class ScriptedMtm:
    """A master that plays a script: `script_file` (CSV or YAML, see analysis/mtm_script.py;
    relative to the scenario file, or package://dwellcam/...) or an inline `script`; with
    neither, a master at rest with the pedal released."""

    script_file: str = ""
    script: typing.Optional[MtmScript] = None  # noqa: UP045 (Drake's yaml needs Optional)


@dataclasses.dataclass
class MeshcatMtm(meshcat_mtm_system.MeshcatMtmConfig):
    """A virtual master driven from the Meshcat page (sliders, arrow keys, gamepad)."""


@dataclasses.dataclass
class DvrkSocketMtm(dvrk_socket_mtm_system.DvrkSocketMtmConfig):
    """The dVRK's right master and camera pedal over UDP (sawSocketStreamer JSON)."""


@dataclasses.dataclass
class SimulatedPlatform:
    """The SPRK in simulation: our IK, six simulated XL-320s, FK of their readings."""

    servos: ServoModelConfig = dataclasses.field(default_factory=ServoModelConfig)


@dataclasses.dataclass
class SprkFirmwareSerial(sprk_firmware_serial_system.SprkFirmwareSerialConfig):
    """The real SPRK with its stock firmware over a serial port (the firmware does its IK)."""


@dataclasses.dataclass
class DynamixelServos(dynamixel_servos_system.DynamixelServosConfig):
    """The real SPRK's servos driven directly (Dynamixel Protocol 2.0) from our IK."""


@dataclasses.dataclass
class SimulatedEndoscope:
    """The stereo endoscope rendered by Drake (VTK over EGL) above the simulated phantom."""

    camera: EndoscopeCamera = dataclasses.field(default_factory=EndoscopeCamera)
    renderer: RendererConfig = dataclasses.field(default_factory=RendererConfig)


@dataclasses.dataclass
class VideoCaptureCamera(video_capture_camera_system.VideoCaptureCameraConfig):
    """The real endoscope's video (device index, stream URL or file) through OpenCV."""

    camera: EndoscopeCamera = dataclasses.field(default_factory=EndoscopeCamera)
    """Intrinsics of the real endoscope (for the learning code and the frustum)."""


MtmVariant = typing.Union[ScriptedMtm, MeshcatMtm, DvrkSocketMtm]  # noqa: UP007 (Drake yaml)
PlatformVariant = typing.Union[SimulatedPlatform, SprkFirmwareSerial, DynamixelServos]  # noqa: UP007
CameraVariant = typing.Optional[typing.Union[SimulatedEndoscope, VideoCaptureCamera]]  # noqa: UP007, UP045


@dataclasses.dataclass
class Visualization:
    meshcat: bool = True
    """Show the rig in Meshcat (a URL is printed); off for batch runs."""
    publish_period: float = 1.0 / 30.0


@dataclasses.dataclass
class Scenario:
    """Everything a teleoperation run needs; see models/scenarios/*.yaml."""

    geometry_file: str = "package://dwellcam/sprk_geometry.yaml"
    mtm: MtmVariant = dataclasses.field(default_factory=ScriptedMtm)
    clutch: ClutchConfig = dataclasses.field(default_factory=ClutchConfig)
    guard: GuardConfig = dataclasses.field(default_factory=GuardConfig)
    platform: PlatformVariant = dataclasses.field(default_factory=SimulatedPlatform)
    camera: CameraVariant = None
    scene_file: str = "package://dwellcam/scenes/experiment1_example.yaml"
    """The phantom on the platform (analysis/scene.py); `scene` inline takes precedence."""
    scene: typing.Optional[PhantomScene] = None  # noqa: UP045
    visualization: Visualization = dataclasses.field(default_factory=Visualization)
    control_period: float = 0.005
    """s: the clutch, guard, IK and servo update period (200 Hz)."""
    duration: float = 10.0
    """s of simulated time; .inf runs until Ctrl-C or the Meshcat stop button."""
    realtime_rate: float = 0.0
    """Simulator target realtime rate; 0 runs as fast as possible (1.0 for hardware)."""

    @property
    def uses_hardware(self) -> bool:
        return (
            isinstance(self.mtm, DvrkSocketMtm)
            or isinstance(self.platform, (SprkFirmwareSerial, DynamixelServos))
            or isinstance(self.camera, VideoCaptureCamera)
        )


def resolve_path(text: str) -> Path:
    """A path from a scenario: package://dwellcam/... or a file path."""
    prefix = "package://dwellcam/"
    if text.startswith(prefix):
        from dwellcam.models import model_path

        return model_path(text[len(prefix) :])
    path = Path(text)
    if not path.exists():
        raise FileNotFoundError(f"scenario refers to '{text}', which does not exist ({path})")
    return path


def load_scenario(path: str | Path) -> Scenario:
    """Loads a scenario YAML file; relative paths inside it are relative to the file."""
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except Exception as error:
        raise ValueError(f"{path}: not a valid teleop scenario: {error}") from error
    return _absolutise_paths(scenario, base_dir=path.parent)


def _absolutise_paths(scenario: Scenario, *, base_dir: Path) -> Scenario:
    """Makes the scenario's relative file references absolute (relative to base_dir)."""

    def fix(text: str) -> str:
        if not text or text.startswith("package://") or Path(text).is_absolute():
            return text
        return str((base_dir / text).resolve())

    scenario.geometry_file = fix(scenario.geometry_file)
    scenario.scene_file = fix(scenario.scene_file)
    if isinstance(scenario.mtm, ScriptedMtm):
        scenario.mtm.script_file = fix(scenario.mtm.script_file)
    return scenario


def scenario_scene(scenario: Scenario) -> PhantomScene:
    """The scenario's phantom (inline, or loaded from scene_file)."""
    if scenario.scene is not None:
        return scenario.scene.validate()
    return PhantomScene.load(resolve_path(scenario.scene_file))


# ----------------------------------------------------------------------------- builder


@dataclasses.dataclass
class TeleopStation:
    """The built Diagram and handles to its parts."""

    diagram: Diagram
    geometry: StewartGeometry
    scene: PhantomScene | None
    camera: EndoscopeCamera | None
    X_WC: dict[str, np.ndarray]
    """Eye -> (4, 4) pose of the lens's optical frame in W (empty without a camera)."""
    plane_height_W: float | None
    """z of the phantom plane in W at home (None without a scene)."""
    visualizer: MeshcatVisualizer | None
    labels: dict[str, int] = dataclasses.field(default_factory=dict)
    """Foreign-body name -> render label in the label image (simulated camera)."""
    ports: list = dataclasses.field(default_factory=list)
    """Hardware port systems (closed by `close`)."""

    def close(self) -> None:
        """Closes the hardware ports (drivers home the platform first when configured)."""
        for system in self.ports:
            system.close()
        self.ports.clear()

    def __enter__(self) -> "TeleopStation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _add_mtm(builder: DiagramBuilder, scenario: Scenario, meshcat: Meshcat | None, ports: list):
    config = scenario.mtm
    if isinstance(config, ScriptedMtm):
        if config.script is not None:
            script = config.script
        elif config.script_file:
            script = MtmScript.load(resolve_path(config.script_file))
        else:
            script = MtmScript()  # a master at rest, pedal released
        return builder.AddNamedSystem("mtm", scripted_mtm_system.ScriptedMtm(script=script))
    if isinstance(config, MeshcatMtm):
        if meshcat is None:
            raise ValueError("a MeshcatMtm needs Meshcat (visualization.meshcat: true)")
        return builder.AddNamedSystem(
            "mtm", meshcat_mtm_system.MeshcatMtm(meshcat=meshcat, config=config)
        )
    if isinstance(config, DvrkSocketMtm):
        system = builder.AddNamedSystem("mtm", dvrk_socket_mtm_system.DvrkSocketMtm(config=config))
        ports.append(system)
        return system
    raise TypeError(f"unknown mtm variant {type(config).__name__}")


def _add_platform(
    builder: DiagramBuilder, scenario: Scenario, geometry: StewartGeometry, ports: list
) -> dict:
    """Adds the platform; returns its interface {name: port}: input X_BP_commanded; outputs
    X_BP_measured, servo_angles_measured and (with our IK) servo_angles_commanded."""
    config = scenario.platform
    period = scenario.control_period
    if isinstance(config, SprkFirmwareSerial):
        driver = builder.AddNamedSystem(
            "platform_driver",
            sprk_firmware_serial_system.SprkFirmwareSerial(config=config, geometry=geometry),
        )
        ports.append(driver)
        return {
            "X_BP_commanded": driver.GetInputPort("X_BP_commanded"),
            "X_BP_measured": driver.GetOutputPort("X_BP_measured"),
            "servo_angles_measured": driver.GetOutputPort("servo_angles_measured"),
        }
    ik = builder.AddNamedSystem("ik", StewartPlatformIk(geometry=geometry, period=period))
    if isinstance(config, SimulatedPlatform):
        servos = builder.AddNamedSystem(
            "servos", SimulatedServos(geometry=geometry, config=config.servos, period=period)
        )
        fk = builder.AddNamedSystem(
            # FK runs when its output is read (logging, Meshcat); its warm start is refreshed
            # at 100 Hz at most, so a 1 kHz control loop does not pay for it every step.
            "fk",
            StewartForwardKinematics(geometry=geometry, period=max(period, 0.01)),
        )
        builder.Connect(
            servos.GetOutputPort("servo_angles_measured"), fk.GetInputPort("servo_angles")
        )
        X_BP_measured = fk.GetOutputPort("X_BP")
    elif isinstance(config, DynamixelServos):
        servos = builder.AddNamedSystem(
            "servos", dynamixel_servos_system.DynamixelServos(config=config, geometry=geometry)
        )
        ports.append(servos)
        X_BP_measured = servos.GetOutputPort("X_BP_measured")
    else:
        raise TypeError(f"unknown platform variant {type(config).__name__}")
    builder.Connect(ik.GetOutputPort("servo_angles"), servos.GetInputPort("servo_angles_commanded"))
    return {
        "X_BP_commanded": ik.GetInputPort("X_BP_desired"),
        "X_BP_measured": X_BP_measured,
        "servo_angles_measured": servos.GetOutputPort("servo_angles_measured"),
        "servo_angles_commanded": ik.GetOutputPort("servo_angles"),
    }


def build_teleop(scenario: Scenario, *, meshcat: Meshcat | None = None) -> TeleopStation:
    """Wires the teleoperation Diagram of a scenario (see the module docstring for ports).

    The digital twin's scene (SPRK drawing and phantom) is added when something needs it: a
    simulated camera, or Meshcat (which then shows the measured platform, also on hardware).
    """
    geometry = StewartGeometry.load(resolve_path(scenario.geometry_file))
    builder = DiagramBuilder()
    period = scenario.control_period
    ports: list = []
    mtm = _add_mtm(builder, scenario, meshcat, ports)
    clutch = builder.AddNamedSystem(
        "clutch", CameraClutch(config=scenario.clutch, geometry=geometry, period=period)
    )
    guard = builder.AddNamedSystem(
        "guard", WorkspaceGuard(geometry=geometry, config=scenario.guard, period=period)
    )
    for name in ("X_MwM", "camera_pedal", "valid"):
        builder.Connect(mtm.GetOutputPort(name), clutch.GetInputPort(name))
    builder.Connect(clutch.GetOutputPort("X_BP_desired"), guard.GetInputPort("X_BP_desired"))
    platform = _add_platform(builder, scenario, geometry, ports)
    builder.Connect(guard.GetOutputPort("X_BP_commanded"), platform["X_BP_commanded"])

    for name in ("X_MwM", "camera_pedal", "valid"):
        builder.ExportOutput(mtm.GetOutputPort(name), name)
    builder.ExportOutput(clutch.GetOutputPort("X_BP_desired"), "X_BP_desired")
    builder.ExportOutput(clutch.GetOutputPort("engaged"), "engaged")
    builder.ExportOutput(guard.GetOutputPort("X_BP_commanded"), "X_BP_commanded")
    builder.ExportOutput(guard.GetOutputPort("limited"), "limited")
    for name in ("X_BP_measured", "servo_angles_measured", "servo_angles_commanded"):
        if name in platform:
            builder.ExportOutput(platform[name], name)

    show = scenario.visualization.meshcat and meshcat is not None
    needs_scene = show or isinstance(scenario.camera, SimulatedEndoscope)
    scene = scenario_scene(scenario) if needs_scene else None
    plane_height_W = None
    scene_graph = None
    labels = {}
    if scene is not None:
        sprk = add_sprk_and_phantom(builder, geometry=geometry, scene=scene)
        builder.Connect(platform["servo_angles_measured"], sprk.servo_angles_input)
        builder.Connect(platform["X_BP_measured"], sprk.X_BP_input)
        scene_graph = sprk.scene_graph
        labels = dict(sprk.labels)
        plane_height_W = scene.plane_height_W_at_home(geometry)

    camera_model, X_WC = None, {}
    if isinstance(scenario.camera, SimulatedEndoscope):
        camera_model = scenario.camera.camera
        endoscope = add_stereo_endoscope(
            builder,
            scene_graph,
            camera=camera_model,
            X_WC_left=camera_model.X_WC(plane_height_W),
            lighting=scene.lighting,
            renderer=scenario.camera.renderer,
        )
        X_WC = endoscope.X_WC
        for eye in ("left", "right"):
            builder.ExportOutput(endoscope.color_output(eye), f"color_image_{eye}")
        builder.ExportOutput(endoscope.label_output("left"), "label_image_left")
    elif isinstance(scenario.camera, VideoCaptureCamera):
        camera_model = scenario.camera.camera
        capture = builder.AddNamedSystem(
            "video_capture", video_capture_camera_system.VideoCaptureCamera(config=scenario.camera)
        )
        ports.append(capture)
        builder.ExportOutput(capture.GetOutputPort("color_image"), "color_image_left")
        if scenario.camera.stereo_split:
            builder.ExportOutput(capture.GetOutputPort("color_image_right"), "color_image_right")
        builder.ExportOutput(capture.GetOutputPort("stale"), "camera_stale")
        if plane_height_W is not None:
            X_WC = {"left": camera_model.X_WC(plane_height_W)}
    if "left" in X_WC:
        source = builder.AddNamedSystem(
            "X_WC_left", ConstantValueSource(AbstractValue.Make(RigidTransform(X_WC["left"])))
        )
        builder.ExportOutput(source.get_output_port(), "X_WC_left")

    visualizer = None
    if show and scene_graph is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder,
            scene_graph,
            meshcat,
            MeshcatVisualizerParams(
                role=Role.kIllustration, publish_period=scenario.visualization.publish_period
            ),
        )
        if camera_model is not None and "left" in X_WC:
            segments = frustum_segments(
                camera_model, X_WC["left"], depth=camera_model.working_distance
            )
            meshcat.SetLineSegments(
                "endoscope/frustum",
                segments[:, 0::2],
                segments[:, 1::2],
                1.0,
                Rgba(0.1, 0.8, 0.9, 1),
            )

    diagram = builder.Build()
    diagram.set_name("teleop")
    return TeleopStation(
        diagram=diagram,
        geometry=geometry,
        scene=scene,
        camera=camera_model,
        X_WC=X_WC,
        plane_height_W=plane_height_W,
        visualizer=visualizer,
        labels=labels,
        ports=ports,
    )
