"""A station: the part of the rig every Diagram that moves the platform shares (wiring only).

    front (teleoperation: master -> CameraClutch; autocam: proposals -> ranker -> planner)
        --X_BP_desired--> WorkspaceGuard --X_BP_commanded--> platform
    platform --X_BP_measured, servo_angles_measured--> digital twin --> endoscope, Meshcat

`build_station` wires the guard, the platform, the digital twin (when the simulated camera
or Meshcat needs it), the camera, Meshcat and the browser console's view (ConsoleView, when
given a console server and the scenario has a camera) from a `StationScenario`, then asks the
caller's `front` for the pose the guard is given. The WorkspaceGuard always sits between the
front and the platform driver.

Exported ports (besides the front's own):
  X_BP_commanded, limited                 the guard's outputs (what the platform is sent)
  X_BP_measured, servo_angles_measured    the platform's outputs
  servo_angles_commanded                  when our IK drives the servos (simulation, Dynamixel)
  color_image_left, color_image_right     the endoscope (simulated: both eyes; video capture:
                                          left, and right with a stereo split)
  label_image_left                        the simulated left eye's render labels
  camera_stale, camera_status             video capture: no fresh frame; the reader's status
  X_WC_left                               the left lens's optical frame in W (RigidTransform)
"""

import dataclasses
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, Rgba
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import ConstantValueSource
from pydrake.visualization import ApplyVisualizationConfig

from dwellcam.analysis.camera.calibration import CameraModel
from dwellcam.analysis.camera.camera_model import EndoscopeCamera, frustum_segments
from dwellcam.analysis.platform.kinematics import StewartGeometry
from dwellcam.analysis.streaming.server import FrameServer
from dwellcam.analysis.twin.scene import PhantomScene
from dwellcam.analysis.twin.scene_generators import GeneratedScene
from dwellcam.diagrams.scenario import (
    CAMERAS,
    PLATFORMS,
    StationScenario,
    generate_experiment_scene,
    load_scene,
    resolve_path,
)
from dwellcam.diagrams.station_parts import StationParts
from dwellcam.systems.console_view import ConsoleView
from dwellcam.systems.workspace_guard import WorkspaceGuard

MESHCAT_CAMERA_OFFSET = np.array([0.12, -0.2, 0.12])
"""m: Meshcat's camera from the phantom at home, in W (the whole SPRK in view)."""

Front = typing.Callable[[StationParts], OutputPort]
"""Adds the station's front to parts.builder and returns its X_BP_desired output port."""


@dataclasses.dataclass
class Station:
    """A built station: its Diagram and handles to its parts; closes its hardware ports (as
    a context manager too; drivers home the platform when they close, when configured so)."""

    diagram: Diagram
    geometry: StewartGeometry
    scene: PhantomScene
    camera: EndoscopeCamera | None
    X_WC: dict[str, np.ndarray]
    """Eye -> (4, 4) pose of the lens's optical frame in W as the pixel mapping knows it
    (calibrated, else nominal; empty without a camera)."""
    plane_height_W: float
    """z of the phantom plane in W at home (calibrated, when there is a calibration)."""
    visualizer: MeshcatVisualizer | None
    labels: dict[str, int] = dataclasses.field(default_factory=dict)
    """Foreign-body name -> render label in the label image (simulated camera)."""
    ports: list = dataclasses.field(default_factory=list)
    """Systems holding outside resources: hardware ports, the console's view (closed by
    `close`; the console's server with it)."""
    task: str = ""
    """The task line (the generated scene's experiment task, else the front's)."""
    generated: GeneratedScene | None = None
    """The generated scene (experiment, seed, targets) when the scenario asked for one."""
    console: FrameServer | None = None
    """The browser console's server, when the station publishes its view."""
    camera_model: CameraModel | None = None
    """What maps pixels to the platform (diagrams/station_parts `camera_model`)."""

    @property
    def output_names(self) -> set[str]:
        diagram = self.diagram
        return {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}

    def close(self) -> None:
        for system in self.ports:
            system.close()
        self.ports.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def build_station(
    scenario: StationScenario,
    *,
    front: Front,
    meshcat: Meshcat | None,
    name: str,
    console: FrameServer | None = None,
    task: str = "",
) -> tuple[Station, StationParts]:
    """Wires a station (module docstring); `meshcat` None: no visualisation; `console` None:
    no browser view (the station closes a console it is given, with its ports). `task`: the
    task line when the scenario's scene is not generated for an experiment. Returns the
    built station and the parts it was wired from (for the caller's own handles)."""
    geometry = StewartGeometry.load(resolve_path(scenario.geometry_file))
    generated = generate_experiment_scene(scenario)
    builder = DiagramBuilder()
    parts = StationParts(
        builder=builder,
        geometry=geometry,
        scene=generated.scene if generated is not None else load_scene(scenario),
        period=scenario.control_period,
        meshcat=meshcat,
        console=console if scenario.camera is not None else None,
    )
    try:
        station = _wire(scenario, parts, front)
    except BaseException:
        for system in parts.ports:  # release the ports opened so far
            system.close()
        if console is not None:
            console.close()
        raise
    station.diagram.set_name(name)
    station.generated = generated
    station.task = generated.task if generated is not None else task
    if parts.console is not None:
        station.console = parts.console
        parts.console.describe(
            task=station.task, meshcat_url=meshcat.web_url() if meshcat is not None else ""
        )
    elif console is not None:
        console.close()  # no camera: nothing to show
    return station, parts


def _wire(scenario: StationScenario, parts: StationParts, front: Front) -> Station:
    builder = parts.builder
    guard = builder.AddNamedSystem(
        "guard",
        WorkspaceGuard(geometry=parts.geometry, config=scenario.guard, period=parts.period),
    )
    parts.platform = PLATFORMS.add(scenario.platform, parts)
    builder.Connect(guard.GetOutputPort("X_BP_commanded"), parts.platform.X_BP_commanded)
    if meshcat_shown := parts.meshcat is not None:
        parts.add_twin()  # Meshcat draws the measured platform, also on hardware
    if scenario.camera is not None:
        parts.camera = CAMERAS.add(scenario.camera, parts)
    camera = parts.camera
    parts.console_status["limited"] = guard.GetOutputPort("limited")
    builder.Connect(front(parts), guard.GetInputPort("X_BP_desired"))
    if parts.console is not None:
        _add_console_view(scenario, parts)

    builder.ExportOutput(guard.GetOutputPort("X_BP_commanded"), "X_BP_commanded")
    builder.ExportOutput(guard.GetOutputPort("limited"), "limited")
    platform = parts.platform
    builder.ExportOutput(platform.X_BP_measured, "X_BP_measured")
    builder.ExportOutput(platform.servo_angles_measured, "servo_angles_measured")
    if platform.servo_angles_commanded is not None:
        builder.ExportOutput(platform.servo_angles_commanded, "servo_angles_commanded")
    X_WC = {}
    if camera is not None:
        X_WC = camera.X_WC
        for port_name, port in camera.outputs.items():
            builder.ExportOutput(port, port_name)
        source = builder.AddNamedSystem(
            "X_WC_left", ConstantValueSource(AbstractValue.Make(RigidTransform(X_WC["left"])))
        )
        builder.ExportOutput(source.get_output_port(), "X_WC_left")

    visualizer = None
    if meshcat_shown:
        visualizer = _add_meshcat(scenario, parts, camera)
    return Station(
        diagram=builder.Build(),
        geometry=parts.geometry,
        scene=parts.scene,
        camera=None if camera is None else camera.camera,
        X_WC=X_WC,
        plane_height_W=parts.plane_height_W if camera is None else camera.model.plane_height_W,
        visualizer=visualizer,
        labels=dict(parts.twin.labels) if parts.twin is not None else {},
        ports=parts.ports,
        camera_model=None if camera is None else camera.model,
    )


def _add_console_view(scenario: StationScenario, parts: StationParts) -> None:
    """The ConsoleView on the camera's view renderer (posed by the platform), else its
    view-sized images (else its own), the platform's pose, the front's status ports and,
    when asked, its overlay."""
    config, camera, builder = scenario.console, parts.camera, parts.builder
    overlay = parts.console_overlay if config.annotate else None
    view = parts.port_system(
        "console_view",
        ConsoleView(
            server=parts.console,
            config=config,
            home_position=parts.geometry.home_pose[1],
            status_names=tuple(parts.console_status),
            overlay=overlay.camera if overlay is not None else None,
            real_time=scenario.simulator.target_realtime_rate > 0,
            renderer=camera.view_renderer,
        ),
    )
    if camera.view_renderer is not None:
        builder.Connect(parts.platform.servo_angles_measured, view.GetInputPort("servo_angles"))
    else:
        eyes = camera.view_outputs or {
            eye: camera.outputs[f"color_image_{eye}"]
            for eye in ("left", "right")
            if f"color_image_{eye}" in camera.outputs
        }
        builder.Connect(eyes["left"], view.GetInputPort("color_image"))
        if config.stereo and "right" in eyes:
            builder.Connect(eyes["right"], view.GetInputPort("color_image_right"))
    builder.Connect(parts.platform.X_BP_measured, view.GetInputPort("X_BP_measured"))
    for name, port in parts.console_status.items():
        builder.Connect(port, view.GetInputPort(name))
    if overlay is not None:
        builder.Connect(overlay.candidates, view.GetInputPort("candidates"))
        builder.Connect(overlay.ranked_viewpoints, view.GetInputPort("ranked_viewpoints"))


def _add_meshcat(scenario: StationScenario, parts: StationParts, camera) -> MeshcatVisualizer:
    """Meshcat per the scenario's VisualizationConfig (no LCM traffic: an in-memory LCM),
    with the endoscope's viewing frustum; returns the illustration visualizer."""
    meshcat, twin = parts.meshcat, parts.twin
    ApplyVisualizationConfig(
        scenario.visualization,
        parts.builder,
        plant=twin.plant,
        scene_graph=twin.scene_graph,
        meshcat=meshcat,
        lcm=DrakeLcm("memq://null"),
    )
    # Look at the rig (the default view, from metres away, shows the SPRK as a dot).
    target = np.array([0.0, 0.0, parts.plane_height_W])
    meshcat.SetCameraPose(target + MESHCAT_CAMERA_OFFSET, target)
    if camera is not None:
        segments = frustum_segments(
            camera.camera, camera.X_WC["left"], depth=camera.camera.working_distance
        )
        meshcat.SetLineSegments(
            "endoscope/frustum", segments[:, 0::2], segments[:, 1::2], 1.0, Rgba(0.1, 0.8, 0.9, 1)
        )
    return next(s for s in parts.builder.GetSystems() if isinstance(s, MeshcatVisualizer))
