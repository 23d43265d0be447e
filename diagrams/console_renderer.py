"""The console's view of a simulated endoscope, rendered in a process of its own
(analysis/streaming/render_process.py): the same SPRK, phantom, lens and renderer as the
station's twin, in a small scene-preview Diagram (diagrams/twin.py) at the view's size,
posed by the platform pose the station's ConsoleView hands over.

Wiring only: `start_view_renderer` starts the process; `make_view_render` (in the child)
builds the preview and returns its render function. A request is systems/console_view's
`view_request`: the platform's X_BP and the six servo angles, what the twin's
SprkScenePositions reads in the station.
"""

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import RenderEngineVtkParams
from pydrake.math import RigidTransform

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.camera.lens import LensMounting
from dwellcam.analysis.platform.kinematics import StewartGeometry
from dwellcam.analysis.streaming.render_process import RenderProcess
from dwellcam.analysis.twin.scene import PhantomScene
from dwellcam.diagrams.twin import build_scene_preview
from dwellcam.systems.console_view import VIEW_REQUEST_SIZE, split_view_request


def start_view_renderer(
    *,
    scene: PhantomScene,
    geometry: StewartGeometry,
    camera: EndoscopeCamera,
    renderer: RenderEngineVtkParams,
    mounting: LensMounting,
    eyes: tuple[str, ...],
    max_rate: float,
) -> RenderProcess:
    """Starts the view's renderer: `camera` at the view's size, these `eyes`, at most
    `max_rate` frames per wall second. The renderer's parameters cross as YAML (Drake's
    parameter structs do not pickle)."""
    return RenderProcess(
        factory=make_view_render,
        factory_kwargs=dict(
            scene=scene,
            geometry=geometry,
            camera=camera,
            renderer_yaml=yaml_dump_typed(renderer),
            mounting=mounting,
            eyes=tuple(eyes),
        ),
        request_size=VIEW_REQUEST_SIZE,
        max_rate=max_rate,
        name="console-view-renderer",
    )


def make_view_render(*, scene, geometry, camera, renderer_yaml, mounting, eyes):
    """(In the renderer's process) the preview Diagram and its render(request) -> one (H, W,
    3) uint8 RGB image per eye, warmed up (rendered once at home)."""
    renderer = yaml_load_typed(schema=RenderEngineVtkParams, data=renderer_yaml)
    preview = build_scene_preview(
        scene=scene,
        camera=camera,
        geometry=geometry,
        renderer=renderer,
        eyes=eyes,
        mounting=mounting,
    )
    context = preview.diagram.CreateDefaultContext()
    outputs = [preview.diagram.GetOutputPort(f"{eye}_color") for eye in eyes]
    X_BP_port = preview.diagram.GetInputPort("X_BP")
    angles_port = preview.diagram.GetInputPort("servo_angles")

    def render(request: np.ndarray) -> list[np.ndarray]:
        X_BP, angles = split_view_request(request)
        X_BP_port.FixValue(context, RigidTransform(X_BP))
        angles_port.FixValue(context, angles)
        return [np.array(port.Eval(context).data[..., :3]) for port in outputs]

    R_home, p_home = geometry.home_pose
    X_BP_home = np.eye(4)
    X_BP_home[:3, :3], X_BP_home[:3, 3] = R_home, p_home
    preview.fix_platform_pose(context, X_BP_home)
    outputs[0].Eval(context)  # the first render uploads the meshes: before the first request
    return render
