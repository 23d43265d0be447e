"""Builders for the digital twin's scene: the SPRK with the phantom, and the stereo endoscope.

Wiring only; the pieces live in models/ (SDFormat, phantom), systems/ (SprkScenePositions) and
analysis/ (scene, meshes, camera model).

- `add_sprk_and_phantom`: a kinematic MultibodyPlant of the SPRK and the phantom, registered
  with SceneGraph and posed by MultibodyPositionToGeometryPose from SprkScenePositions, whose
  inputs (`servo_angles`, `X_BP`) the caller connects. The plant is not a system of the
  Diagram: nothing is simulated, it only supplies kinematics.
- `add_stereo_endoscope`: one RenderEngineVtk (EGL) with the endoscope light, two RgbdSensors
  fixed in the world at the left and right lenses.
- `build_scene_preview`: both together in a Diagram with exported ports, for tests, benchmarks
  and example images.
"""

import copy
import dataclasses
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.geometry import (
    LightParameter,
    MakeRenderEngineVtk,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import CameraConfig, RgbdSensor

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.camera.lens import LensMounting, render_margin
from dwellcam.analysis.platform.kinematics import StewartGeometry, inverse_kinematics
from dwellcam.analysis.twin.scene import Lighting, PhantomScene
from dwellcam.analysis.twin.sprk_sdf import sprk_sdf
from dwellcam.diagrams.phantom import PhantomHandles, add_phantom
from dwellcam.systems.lens_distortion import LensDistortion
from dwellcam.systems.sprk_scene_positions import SprkScenePositions

EYES = ("left", "right")

RENDERER_NAME = "vtk"
"""SceneGraph's name for the endoscope's RenderEngineVtk (both eyes share it)."""


def default_renderer() -> RenderEngineVtkParams:
    """RenderEngineVtk over EGL (headless) on a black background (only the slab is in view);
    the lights come from the phantom's `Lighting` when `lights` is empty."""
    return RenderEngineVtkParams(backend="EGL", default_clear_color=[0.0, 0.0, 0.0])


def render_engine_params(
    lighting: Lighting, params: RenderEngineVtkParams
) -> RenderEngineVtkParams:
    """The scenario's VTK parameters with the phantom's lights when it names none: the
    endoscope's point light in the camera frame (it moves with whichever eye renders) and the
    optional world-fixed fill light."""
    lighting.validate()
    params = copy.copy(params)
    if params.lights:
        return params
    lights = [
        LightParameter(
            type="point",
            frame="camera",
            position=np.asarray(lighting.position_C, dtype=float),
            intensity=lighting.intensity,
        )
    ]
    if lighting.fill_intensity > 0:
        lights.append(
            LightParameter(
                type="directional",
                frame="world",
                direction=np.asarray(lighting.fill_direction_W, dtype=float),
                intensity=lighting.fill_intensity,
            )
        )
    params.lights = lights
    return params


# ----------------------------------------------------------------------- SPRK and phantom


@dataclasses.dataclass
class SprkSceneHandles:
    plant: MultibodyPlant
    """The kinematic plant (finalized, registered with scene_graph, not in the Diagram)."""
    scene_graph: SceneGraph
    sprk_instance: ModelInstanceIndex
    phantom: PhantomHandles
    scene_positions: SprkScenePositions
    to_pose: MultibodyPositionToGeometryPose
    servo_angles_input: InputPort
    """SprkScenePositions' `servo_angles` (6, rad): connect the measured servo angles."""
    X_BP_input: InputPort
    """SprkScenePositions' `X_BP` (abstract RigidTransform): connect the measured pose."""
    plant_positions_output: OutputPort
    """SprkScenePositions' `plant_positions` (already connected to to_pose)."""

    @property
    def labels(self) -> dict[str, int]:
        """Foreign-body name -> render label."""
        return self.phantom.labels


def add_sprk_and_phantom(
    builder: DiagramBuilder,
    *,
    geometry: StewartGeometry,
    scene: PhantomScene,
    scene_graph: SceneGraph | None = None,
    cache_dir: str | Path | None = None,
    sprk_perception: bool = False,
) -> SprkSceneHandles:
    """Adds the SPRK drawing with the phantom on its top plate (and a SceneGraph if none is
    given); the caller connects `servo_angles_input` and `X_BP_input`.

    The SPRK's own parts are under the slab, out of the endoscope's view, so by default
    (sprk_perception=False) they are drawn for Meshcat only (illustration role): every
    rendered object costs VTK time per frame even when it is off screen (DESIGN.md,
    "Measured figures")."""
    if scene_graph is None:
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = MultibodyPlant(time_step=0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    parser = Parser(plant)
    (sprk_instance,) = parser.AddModelsFromString(
        sprk_sdf(geometry, top_plate_thickness=scene.top_plate_thickness), "sdf"
    )
    R_home, p_home = geometry.home_pose
    X_WP_home = np.eye(4)
    X_WP_home[:3, :3], X_WP_home[:3, 3] = R_home, p_home
    phantom = add_phantom(
        plant,
        scene,
        parent_frame=plant.GetFrameByName("top_plate", sprk_instance),
        cache_dir=cache_dir,
        X_WP_home=X_WP_home,
    )
    plant.Finalize()
    if not sprk_perception:
        for body_index in plant.GetBodyIndices(sprk_instance):
            frame_id = plant.GetBodyFrameIdIfExists(body_index)
            if frame_id is not None:
                scene_graph.RemoveRole(plant.get_source_id(), frame_id, Role.kPerception)
    positions = builder.AddNamedSystem(
        "sprk_scene_positions",
        SprkScenePositions(plant=plant, geometry=geometry, model_instance=sprk_instance),
    )
    to_pose = builder.AddNamedSystem(
        "sprk_to_geometry_pose", MultibodyPositionToGeometryPose(plant)
    )
    builder.Connect(positions.get_output_port(), to_pose.get_input_port())
    builder.Connect(
        to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id())
    )
    return SprkSceneHandles(
        plant=plant,
        scene_graph=scene_graph,
        sprk_instance=sprk_instance,
        phantom=phantom,
        scene_positions=positions,
        to_pose=to_pose,
        servo_angles_input=positions.GetInputPort("servo_angles"),
        X_BP_input=positions.GetInputPort("X_BP"),
        plant_positions_output=positions.GetOutputPort("plant_positions"),
    )


# ------------------------------------------------------------------------ stereo endoscope


@dataclasses.dataclass
class StereoEndoscopeHandles:
    camera: EndoscopeCamera
    sensors: dict[str, RgbdSensor]
    """"left" / "right" -> RgbdSensor."""
    X_WC: dict[str, np.ndarray]
    """Eye -> (4, 4) pose of its optical frame C in W (as rendered: mounted)."""
    distorted: dict[str, OutputPort] = dataclasses.field(default_factory=dict)
    """"<eye>_color" / "<eye>_label" -> the lens-distorted image (a mounting with
    distortion); the sensor's own port otherwise."""

    def color_output(self, eye: str) -> OutputPort:
        """ImageRgba8U, (H, W, 4)."""
        return self.distorted.get(f"{eye}_color") or self.sensors[eye].color_image_output_port()

    def label_output(self, eye: str) -> OutputPort:
        """ImageLabel16I, (H, W, 1): render labels (PhantomHandles.labels)."""
        return self.distorted.get(f"{eye}_label") or self.sensors[eye].label_image_output_port()

    def depth_output(self, eye: str) -> OutputPort:
        """ImageDepth32F, (H, W, 1), m along C's z."""
        return self.sensors[eye].depth_image_32F_output_port()


def right_eye_pose(camera: EndoscopeCamera, X_WC_left: np.ndarray) -> np.ndarray:
    """(4, 4): the right lens, `baseline` along the left lens's x axis, axes parallel."""
    X = np.array(X_WC_left, dtype=float)
    X[:3, 3] = X[:3, 3] + camera.baseline * X[:3, 0]
    return X


def eye_camera_config(
    camera: EndoscopeCamera,
    X_WC: np.ndarray,
    *,
    eye: str,
    prefix: str = "endoscope",
    K: np.ndarray | None = None,
) -> CameraConfig:
    """One lens as Drake's `CameraConfig`: the intrinsics (fx != fy: the paper's 25 x 16 mm
    field of view at 16:9, see analysis/camera/camera_model.py), the clipping range and the
    optical frame's pose in the world (the sensor body B is the optical frame C). `K`: other
    intrinsics than the nominal ones (a mounted lens)."""
    K = camera.intrinsics if K is None else np.asarray(K, dtype=float)
    return CameraConfig(
        width=camera.width_px,
        height=camera.height_px,
        focal=CameraConfig.FocalLength(x=K[0, 0], y=K[1, 1]),
        center_x=K[0, 2],
        center_y=K[1, 2],
        clipping_near=camera.near,
        clipping_far=camera.far,
        z_near=camera.near,
        z_far=camera.far,
        X_PB=Transform(RigidTransform(np.asarray(X_WC, dtype=float))),
        renderer_name=RENDERER_NAME,
        name=f"{prefix}_{eye}",
        rgb=True,
        depth=True,
        label=True,
    )


def add_stereo_endoscope(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    *,
    camera: EndoscopeCamera,
    X_WC_left: np.ndarray,
    lighting: Lighting,
    renderer: RenderEngineVtkParams | None = None,
    eyes: tuple[str, ...] = EYES,
    prefix: str = "endoscope",
    mounting: LensMounting | None = None,
) -> StereoEndoscopeHandles:
    """Adds the renderer (unless scene_graph has one) and an RgbdSensor per eye, fixed in
    the world: left at X_WC_left, right `camera.baseline` along its x axis, named
    `<prefix>_<eye>`. Images are rendered only when a port is evaluated: leave depth and
    label unconnected when they are not needed. `mounting`: an off-nominal lens (rolled,
    tilted, offset, other focal lengths, distortion applied to colour and labels by a
    `LensDistortion` system from a pinhole render widened by `render_margin`, so that the
    corners show the scene as a real lens's do; depth stays the pinhole's of the image's
    size)."""
    camera.validate()
    mounting = mounting or LensMounting()
    K = mounting.K(camera.intrinsics)
    margin = (0, 0, 0, 0)
    if any(mounting.distortion):
        margin = render_margin(
            camera.width_px, camera.height_px, K=K, distortion=mounting.distortion
        )
    X_WC_left = mounting.X_WC(X_WC_left)
    if not scene_graph.HasRenderer(RENDERER_NAME):
        params = render_engine_params(lighting, renderer or default_renderer())
        scene_graph.AddRenderer(RENDERER_NAME, MakeRenderEngineVtk(params))
    poses = {"left": np.asarray(X_WC_left, dtype=float)}
    poses["right"] = right_eye_pose(camera, poses["left"])
    sensors, X_WC = {}, {}
    for eye in eyes:
        if eye not in EYES:
            raise ValueError(f"eyes must be among {EYES}, got {eye!r}")
        config = eye_camera_config(camera, poses[eye], eye=eye, prefix=prefix, K=K)
        _, depth_camera = config.MakeCameras()
        config.width += margin[0] + margin[2]  # colour and labels: the wider pinhole render
        config.height += margin[1] + margin[3]
        config.center_x += margin[0]
        config.center_y += margin[1]
        color_camera, _ = config.MakeCameras()
        sensor = builder.AddNamedSystem(
            config.name,
            RgbdSensor(
                parent_id=scene_graph.world_frame_id(),
                X_PB=config.X_PB.GetDeterministicValue(),
                color_camera=color_camera,
                depth_camera=depth_camera,
            ),
        )
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        sensors[eye], X_WC[eye] = sensor, poses[eye]
    distorted = {}
    if any(mounting.distortion):
        for eye, sensor in sensors.items():
            for kind, port in (
                ("color", sensor.color_image_output_port()),
                ("label", sensor.label_image_output_port()),
            ):
                warp = builder.AddNamedSystem(
                    f"{prefix}_{eye}_{kind}_distortion",
                    LensDistortion(
                        width_px=camera.width_px,
                        height_px=camera.height_px,
                        K=K,
                        distortion=mounting.distortion,
                        labels=kind == "label",
                        margin=margin,
                    ),
                )
                builder.Connect(port, warp.get_input_port())
                distorted[f"{eye}_{kind}"] = warp.get_output_port()
    return StereoEndoscopeHandles(camera=camera, sensors=sensors, X_WC=X_WC, distorted=distorted)


# ---------------------------------------------------------------------------------- preview


@dataclasses.dataclass
class ScenePreview:
    """A Diagram of the SPRK, phantom and endoscope with exported ports: inputs
    `servo_angles`, `X_BP`; outputs `<eye>_color`, `<eye>_label`, `<eye>_depth`."""

    diagram: Diagram
    sprk: SprkSceneHandles
    endoscope: StereoEndoscopeHandles
    scene: PhantomScene
    geometry: StewartGeometry

    def fix_platform_pose(
        self, context, X_BP: np.ndarray | None = None, angles: np.ndarray | None = None
    ) -> np.ndarray:
        """Fixes the inputs for the top plate at X_BP (4, 4; default home) with the servo
        angles from inverse kinematics unless given; returns the angles (rad)."""
        if X_BP is None:
            R, p = self.geometry.home_pose
            X_BP = np.eye(4)
            X_BP[:3, :3], X_BP[:3, 3] = R, p
        X_BP = np.asarray(X_BP, dtype=float)
        if angles is None:
            ik = inverse_kinematics(self.geometry, X_BP[:3, :3], X_BP[:3, 3])
            if not ik.reachable:
                raise ValueError(f"X_BP is not reachable: {', '.join(ik.reasons())}")
            angles = ik.angles
        self.diagram.GetInputPort("servo_angles").FixValue(context, np.asarray(angles))
        self.diagram.GetInputPort("X_BP").FixValue(context, RigidTransform(X_BP))
        return np.asarray(angles)


def build_scene_preview(
    *,
    scene: PhantomScene,
    camera: EndoscopeCamera,
    geometry: StewartGeometry | None = None,
    renderer: RenderEngineVtkParams | None = None,
    eyes: tuple[str, ...] = EYES,
    cache_dir: str | Path | None = None,
    mounting: LensMounting | None = None,
) -> ScenePreview:
    """Builds the preview Diagram; the camera looks at the phantom plane seen at home
    (`mounting`: an off-nominal lens, see `add_stereo_endoscope`)."""
    geometry = geometry or StewartGeometry.sprk()
    builder = DiagramBuilder()
    sprk = add_sprk_and_phantom(builder, geometry=geometry, scene=scene, cache_dir=cache_dir)
    endoscope = add_stereo_endoscope(
        builder,
        sprk.scene_graph,
        camera=camera,
        X_WC_left=camera.X_WC(scene.plane_height_W_at_home(geometry)),
        lighting=scene.lighting,
        renderer=renderer,
        eyes=eyes,
        mounting=mounting,
    )
    builder.ExportInput(sprk.servo_angles_input, "servo_angles")
    builder.ExportInput(sprk.X_BP_input, "X_BP")
    for eye in eyes:
        builder.ExportOutput(endoscope.color_output(eye), f"{eye}_color")
        builder.ExportOutput(endoscope.label_output(eye), f"{eye}_label")
        builder.ExportOutput(endoscope.depth_output(eye), f"{eye}_depth")
    return ScenePreview(
        diagram=builder.Build(), sprk=sprk, endoscope=endoscope, scene=scene, geometry=geometry
    )
