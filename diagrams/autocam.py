"""The autocam Diagram: the learned ranker moves the camera.

    endoscope image -> RegionProposer -> ViewpointRanker -> ViewpointPlanner
        -> the station (WorkspaceGuard -> platform, twin, endoscope; diagrams/station.py)
              ^ measured pose ----------------------------------'

For a new scene the planner reads the ranked viewpoints of the first image, centres the best
one (or visits the top N with a dwell each), re-images after each move to correct the pan,
and dwells. The guard keeps every command inside the certified workspace; a viewpoint beyond
it is reported by the planner and the nearest reachable pan is used. Simulation by default;
the hardware variants (video capture camera, SPRK drivers) plug in by scenario, as for
teleoperation, and `run_autocam` runs through the same `run_station` (real-time pacing, the
Stop button, protected close).

Exported ports, besides the station's: candidates, ranked_viewpoints, chosen_viewpoint,
planner_status, X_BP_desired.
"""

import dataclasses
import functools
import logging

import numpy as np
from pydrake.geometry import Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform

from dwellcam.analysis.control.viewpoint_planning import PlannerConfig, TourState
from dwellcam.analysis.learning.annotate import annotate
from dwellcam.analysis.learning.viewpoint_model import ViewpointModel
from dwellcam.analysis.platform.kinematics import StewartGeometry
from dwellcam.analysis.platform.servo_dynamics import ServoDynamics, best_quantised_pan
from dwellcam.analysis.streaming.server import FrameServer
from dwellcam.diagrams.scenario import (
    AutocamScenario,
    DynamixelServos,
    SimulatedEndoscope,
    SimulatedPlatform,
    resolve_path,
)
from dwellcam.diagrams.station import Station, build_station
from dwellcam.diagrams.station_parts import ConsoleOverlay, StationParts
from dwellcam.diagrams.station_run import RunObserver, RunResult, run_station
from dwellcam.systems.camera_effects import CameraEffects
from dwellcam.systems.console_view import OverlayCamera
from dwellcam.systems.region_proposer import RegionProposer
from dwellcam.systems.viewpoint_planner import ViewpointPlanner
from dwellcam.systems.viewpoint_ranker import ViewpointGeometry, ViewpointRanker

_log = logging.getLogger(__name__)


@dataclasses.dataclass
class AutocamStation(Station):
    model: ViewpointModel | None = None


TASK = "autocam: the learned ranker centres the best viewpoint"
"""The task line of a run whose scene is not generated for one of the paper's experiments."""


def build_autocam(
    scenario: AutocamScenario,
    *,
    model: ViewpointModel | None = None,
    meshcat: Meshcat | None = None,
    console: FrameServer | None = None,
) -> AutocamStation:
    """Wires the autocam Diagram (see the module docstring); `console`: the browser
    console's server (the view, with the proposals, scores and choice when the scenario's
    console annotates)."""
    if model is None:
        if not scenario.model_file:
            raise ValueError("autocam needs a model: model_file in the scenario or --model")
        model = ViewpointModel.load(resolve_path(scenario.model_file))
    if scenario.camera is None:
        raise ValueError(
            "autocam needs a camera (camera: !SimulatedEndoscope or !VideoCaptureCamera)"
        )

    def proposer_ranker_planner(parts: StationParts):
        return _add_front(scenario, model, parts)

    station, _ = build_station(
        scenario,
        front=proposer_ranker_planner,
        meshcat=meshcat,
        name="autocam",
        console=console,
        task=TASK,
    )
    return AutocamStation(**vars(station), model=model)


def _add_front(scenario: AutocamScenario, model: ViewpointModel, parts: StationParts):
    """Proposer -> ranker -> planner on the left eye's image; returns X_BP_desired."""
    builder, camera, platform = parts.builder, parts.camera, parts.platform
    lens = camera.model
    plane_height_P = lens.plane_height_W - parts.geometry.home_height
    view = ViewpointGeometry(
        K=lens.K["left"],
        X_WC=lens.X_WC["left"],
        plane_height_P=plane_height_P,
        home_height=parts.geometry.home_height,
        half_range=tuple(scenario.guard.half_range[:2]),
        distortion=tuple(float(v) for v in lens.distortion["left"]),
    )
    video = "camera_status" in camera.outputs
    proposer = builder.AddNamedSystem("proposer", RegionProposer(pipeline=model.pipeline))
    ranker = builder.AddNamedSystem("ranker", ViewpointRanker(model=model, geometry=view))
    planner = builder.AddNamedSystem(
        "planner",
        ViewpointPlanner(
            config=scenario.planner,
            geometry=view,
            max_speed=scenario.guard.max_speed,
            period=parts.period,
            land=_landing(scenario, parts.geometry),
            wait_for_fresh_frame=video,
        ),
    )
    image = camera.outputs["color_image_left"]
    if scenario.image_effects is not None:  # what recorded demonstrations' first images get
        effects = builder.AddNamedSystem(
            "camera_effects",
            CameraEffects(effects=scenario.image_effects, seed=scenario.image_effects_seed),
        )
        builder.Connect(image, effects.GetInputPort("color_image"))
        image = effects.GetOutputPort("color_image")
    if video:
        builder.Connect(camera.outputs["camera_status"], planner.GetInputPort("camera_status"))
        builder.Connect(image, planner.GetInputPort("color_image"))
    builder.Connect(image, proposer.GetInputPort("color_image"))
    builder.Connect(image, ranker.GetInputPort("color_image"))
    builder.Connect(proposer.GetOutputPort("candidates"), ranker.GetInputPort("candidates"))
    builder.Connect(platform.X_BP_measured, ranker.GetInputPort("X_BP"))
    builder.Connect(
        ranker.GetOutputPort("ranked_viewpoints"), planner.GetInputPort("ranked_viewpoints")
    )
    builder.Connect(proposer.GetOutputPort("candidates"), planner.GetInputPort("candidates"))
    builder.Connect(platform.X_BP_measured, planner.GetInputPort("X_BP_measured"))
    builder.ExportOutput(proposer.GetOutputPort("candidates"), "candidates")
    builder.ExportOutput(ranker.GetOutputPort("ranked_viewpoints"), "ranked_viewpoints")
    builder.ExportOutput(ranker.GetOutputPort("chosen_viewpoint"), "chosen_viewpoint")
    builder.ExportOutput(planner.GetOutputPort("status"), "planner_status")
    builder.ExportOutput(planner.GetOutputPort("X_BP_desired"), "X_BP_desired")
    parts.console_overlay = ConsoleOverlay(
        candidates=proposer.GetOutputPort("candidates"),
        ranked_viewpoints=ranker.GetOutputPort("ranked_viewpoints"),
        camera=OverlayCamera(
            K=lens.K["left"], X_WC=lens.X_WC["left"], plane_height_P=plane_height_P
        ),
    )
    return planner.GetOutputPort("X_BP_desired")


def _landing(scenario: AutocamScenario, geometry: StewartGeometry):
    """pan -> pan compensating the servos' tick rounding, when the platform's servos take
    our angles as whole ticks (simulated XL-320s, or direct Dynamixel control); None for the
    stock firmware (it runs its own IK and quantises the pose to 0.01 in)."""
    if not scenario.planner.tick_aware:
        return None
    if isinstance(scenario.platform, SimulatedPlatform):
        servos = scenario.platform.servos
    elif isinstance(scenario.platform, DynamixelServos):
        servos = ServoDynamics(ticks=scenario.platform.model)
    else:
        return None
    return functools.partial(best_quantised_pan, geometry, servos)


@dataclasses.dataclass
class AutocamRun:
    status: TourState
    first_image: np.ndarray | None
    """The image the planner started from (None: it never had a usable one)."""
    annotated: np.ndarray | None
    """The first image with the candidates, their scores and the choice."""
    final_time: float
    final_label_image: np.ndarray | None
    """Simulation: the left eye's render labels at the end (for checking the centring)."""
    result: RunResult


class _AutocamObserver(RunObserver):
    """Reads the first image and the ranking the planner starts from (annotated, and drawn
    in Meshcat): at the start with a simulated camera, when the planner leaves "waiting"
    with a video camera (its first fresh frame after the platform settled). Says once, in
    the log, why the planner waits too long or holds; ends the run when the tour is done
    (and, with `end_on_hold`, when the planner holds); keeps the final labels."""

    def __init__(self, station: AutocamStation, meshcat: Meshcat | None, *, end_on_hold: bool):
        self.station, self.meshcat = station, meshcat
        self.end_on_hold = end_on_hold
        self.final_labels = None
        self.first = self.annotated = None
        self.said = ""

    def _port(self, name: str, context):
        return self.station.diagram.GetOutputPort(name).Eval(context)

    def _read_first(self, context) -> None:
        self.first = np.array(self._port("color_image_left", context).data[..., :3])
        candidates = self._port("candidates", context)
        ranked = self._port("ranked_viewpoints", context).viewpoints
        scores = np.zeros(len(candidates.regions))
        for viewpoint in ranked:
            scores[viewpoint.index] = viewpoint.score
        self.annotated = annotate(
            self.first,
            list(candidates.regions),
            scores,
            choice=ranked[0].index if ranked else None,
            viewpoints_px=[v.centroid_px for v in ranked[:1]],
            title="autocam",
        )
        if self.meshcat is not None:
            _draw_viewpoints(self.meshcat, self.station, ranked, context)

    def initialized(self, context) -> None:
        if "camera_status" not in self.station.output_names:
            self._read_first(context)
        self.status = self._port("planner_status", context)

    def stepped(self, context) -> bool:
        self.status = self._port("planner_status", context)
        if self.first is None and self.status.phase in ("running", "done"):
            self._read_first(context)
        if self.status.phase == "holding" and self.said != self.status.message:
            self.said = self.status.message
            _log.warning("autocam: %s", self.status.message)
        return self.status.phase == "done" or (self.end_on_hold and self.status.phase == "holding")

    def finished(self, context, stopped_by: str) -> None:
        if self.status.phase == "waiting" and self.status.message:
            _log.warning("autocam: stopped (%s) while %s", stopped_by, self.status.message)
        if "label_image_left" in self.station.output_names:
            self.final_labels = np.array(self._port("label_image_left", context).data[..., 0])


def run_autocam(
    station: AutocamStation,
    scenario: AutocamScenario,
    *,
    meshcat: Meshcat | None = None,
    step: float = 0.1,
    end_on_hold: bool = False,
) -> AutocamRun:
    """Runs the station (`run_station`: real-time pacing, Stop button, protected close)
    until the tour is done or the scenario's duration; draws the chosen viewpoints in
    Meshcat; returns the outcome. A planner that holds (no candidate, no usable first
    image) keeps the platform at home until the duration or Stop, or, with `end_on_hold`
    (batch evaluation), ends the run."""
    observer = _AutocamObserver(station, meshcat, end_on_hold=end_on_hold)
    result = run_station(station, scenario, meshcat=meshcat, step=step, observers=[observer])
    return AutocamRun(
        status=observer.status,
        first_image=observer.first,
        annotated=observer.annotated,
        final_time=result.simulated_time,
        final_label_image=observer.final_labels,
        result=result,
    )


def _draw_viewpoints(meshcat: Meshcat, station: AutocamStation, ranked, context) -> None:
    """Spheres at the ranked viewpoints (green: the best) and the planned path of the focal
    point across the phantom, as seen at the start."""
    X_BP = station.diagram.GetOutputPort("X_BP_measured").Eval(context).GetAsMatrix4()
    points = []
    for rank, viewpoint in enumerate(ranked[:5]):
        p_W = X_BP[:3, :3] @ np.asarray(viewpoint.p_P) + X_BP[:3, 3]
        points.append(p_W)
        colour = Rgba(0.1, 0.9, 0.2, 1) if rank == 0 else Rgba(1, 1, 1, 0.8)
        meshcat.SetObject(f"autocam/viewpoint_{rank}", Sphere(0.0006), colour)
        meshcat.SetTransform(f"autocam/viewpoint_{rank}", RigidTransform(p_W))
    if points:
        axis = station.X_WC["left"][:3, 3].copy()
        axis[2] = points[0][2]
        path = np.array([axis, *points]).T
        meshcat.SetLine("autocam/path", path, 2.0, Rgba(0.1, 0.9, 0.2, 1))


# ---------------------------------------------------------------------------- evaluation

CENTRING_TOLERANCE_PX_1080P = 10.0
"""A viewpoint counts as centred when the body's centroid lies this close to the image
centre, in pixels of a 1920-wide image (scaled with the image width)."""


@dataclasses.dataclass(frozen=True)
class AutocamTrial:
    experiment: int
    seed: int
    chosen: str | None
    """The body nearest the image centre after the first stop (None: nothing in view)."""
    is_target: bool
    error_px: float
    """Its centroid's distance to the image centre, px of the evaluation image."""
    centred: bool
    unreachable: int
    chance: float = 0.0
    """Probability that a body picked at random is a target (targets / bodies)."""

    @property
    def success(self) -> bool:
        return self.is_target and self.centred


def evaluate_autocam(
    model: ViewpointModel,
    *,
    experiment: int,
    seeds: list[int],
    camera=None,
    generation=None,
    planner: PlannerConfig | None = None,
    camera_effects: bool = True,
    scenes_in_lens_view: bool = True,
) -> list[AutocamTrial]:
    """Runs the autocam on new scenes (scene generator seeds) of one experiment and judges
    each: the right body chosen first and centred (render labels at the end of the first
    stop's dwell). `camera`: an EndoscopeCamera or a whole SimulatedEndoscope (an off-nominal
    mounting with its calibration_file); default the nominal endoscope.

    As recording does: the scenes are the experiment's held-out kind by default
    (`generalisation_config` of its scene preset: other counts and light) and the proposer
    sees the scene's camera effects (gain, white balance, blur, noise); `camera_effects`
    False leaves the image as rendered. The bodies lie in the view of the lens as mounted
    (an off-nominal one's: the kind of scene the nominal camera is judged on, every body
    whole in the image); `scenes_in_lens_view` False places them in the nominal lens's view,
    which a rolled, tilted or offset lens cuts at its border."""
    from dwellcam.analysis.learning.experiments import EXPERIMENTS
    from dwellcam.analysis.twin.scene_generators import preset
    from dwellcam.analysis.twin.task_scenes import generalisation_config, generate_task_scene

    if generation is None:
        generation = generalisation_config(experiment, preset(EXPERIMENTS[experiment].scenes))
    planner = dataclasses.replace(planner or PlannerConfig(), mode="best")
    if camera is None or isinstance(camera, SimulatedEndoscope):
        camera_config = camera or SimulatedEndoscope()
    else:  # an EndoscopeCamera
        camera_config = SimulatedEndoscope(camera=camera)
    tolerance = CENTRING_TOLERANCE_PX_1080P * camera_config.camera.width_px / 1920.0
    trials = []
    for seed in seeds:
        generated = generate_task_scene(
            experiment,
            seed,
            config=generation,
            camera=camera_config.camera,
            mounting=camera_config.mounting if scenes_in_lens_view else None,
        )
        scenario = AutocamScenario(
            scene=generated.scene,
            camera=camera_config,
            planner=planner,
            image_effects=generated.image_effects if camera_effects else None,
            image_effects_seed=generated.seed,
        )
        station = build_autocam(scenario, model=model)
        run = run_autocam(station, scenario, end_on_hold=True)
        labels = run.final_label_image
        centre = np.array([labels.shape[1], labels.shape[0]]) / 2.0
        best, best_error = None, np.inf
        for name, label in station.labels.items():
            v, u = np.nonzero(labels == label)
            if len(u):
                error = float(np.linalg.norm([u.mean() + 0.5, v.mean() + 0.5] - centre))
                if error < best_error:
                    best, best_error = name, error
        trials.append(
            AutocamTrial(
                experiment=experiment,
                seed=seed,
                chosen=best,
                is_target=best in generated.targets,
                error_px=best_error,
                centred=best_error <= tolerance,
                unreachable=len(run.status.unreachable),
                chance=len(generated.targets) / len(generated.scene.bodies),
            )
        )
    return trials
