"""Recording demonstrations: the scripted expert drives the whole teleoperation Diagram
(master -> clutch -> guard -> IK -> servos -> FK, rendered stereo endoscope) and the run is
saved in the dataset format of analysis/demonstrations/dataset.py.

A demonstration is a pure function of (RecordingConfig, experiment, seed): the scene
generator, the expert, the domain randomisation and the camera effects all draw from
generators seeded by the seed, so `render_demonstration` can run in any worker process (or
on a cluster's worker) and give the same files, which it returns as bytes. `record_dataset`
runs one task per demonstration (in this process, or on a Dask cluster: diagrams/cluster.py)
and writes each result atomically itself, with the dataset's index: workers need no shared
file system, a failed task is retried and then reported, and an interrupted recording
leaves only whole demonstrations.
"""

import contextlib
import dataclasses
import math
import uuid
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.camera.lens import LensMounting
from dwellcam.analysis.control.clutch import ClutchConfig
from dwellcam.analysis.control.guard import GuardConfig
from dwellcam.analysis.demonstrations.dataset import (
    DatasetWriter,
    EncodedDemonstration,
    encode_demonstration,
    write_encoded,
)
from dwellcam.analysis.demonstrations.expert import ExpertConfig, plan_demonstration
from dwellcam.analysis.platform.kinematics import StewartGeometry
from dwellcam.analysis.platform.servo_dynamics import ServoDynamics
from dwellcam.analysis.twin.image_effects import apply_camera_effects
from dwellcam.analysis.twin.scene import ground_truth, ground_truth_from_labels
from dwellcam.analysis.twin.scene_generators import GeneratedScene, SceneGenerationConfig, preset
from dwellcam.analysis.twin.task_scenes import generate_task_scene
from dwellcam.diagrams.cluster import LOCAL, connect
from dwellcam.diagrams.scenario import (
    ScriptedMtm,
    SimulatedEndoscope,
    SimulatedPlatform,
    TeleopScenario,
)
from dwellcam.diagrams.teleop import build_teleop

SAMPLED_PORTS = {
    # dataset array -> station output port
    "X_BP": "X_BP_measured",
    "X_BP_commanded": "X_BP_commanded",
    "servo_angles": "servo_angles_measured",
    "X_MwM": "X_MwM",
    "pedal": "camera_pedal",
    "engaged": "engaged",
}


@dataclasses.dataclass
class RecordingConfig:
    """Everything but the seed that decides a recorded demonstration."""

    generation: SceneGenerationConfig = dataclasses.field(default_factory=lambda: preset("paper"))
    expert: ExpertConfig = dataclasses.field(default_factory=ExpertConfig)
    camera: EndoscopeCamera = dataclasses.field(default_factory=EndoscopeCamera)
    clutch: ClutchConfig = dataclasses.field(default_factory=ClutchConfig)
    guard: GuardConfig = dataclasses.field(default_factory=GuardConfig)
    servos: ServoDynamics = dataclasses.field(default_factory=ServoDynamics)
    control_period: float = 0.01
    """s, the master's stream, clutch and guard period (100 Hz, the dVRK stream's rate)."""
    platform_period: float = 0.01
    """s, the simulated platform's IK and servo period (100 Hz, the SPRK's command rate)."""
    sample_period: float = 0.02
    """s between recorded samples (50 Hz; the dwell filter needs far less)."""
    stereo: bool = False
    """Also render and save the right eye (nothing in the learning pipeline reads it: it
    costs a render, its camera effects and a PNG per demonstration)."""
    mounting: LensMounting = dataclasses.field(default_factory=LensMounting)
    """The rendered lens as it really is (SimulatedEndoscope.mounting: an off-nominal
    endoscope); the expert centres what this lens sees and the masks come from its render
    labels."""
    calibration_file: str = ""
    """The camera's calibration (SimulatedEndoscope.calibration_file): the recording's
    camera record, hence its scoring; empty: the nominal camera."""

    def with_image_size(self, width_px: int, height_px: int) -> "RecordingConfig":
        return dataclasses.replace(self, camera=self.camera.with_size(width_px, height_px))


def demonstration_name(experiment: int, seed: int) -> str:
    return f"exp{experiment}_s{seed:06d}"


def _rgb(image) -> np.ndarray:
    return np.array(image.data[..., :3], dtype=np.uint8)


class TrajectorySampler:
    """Collects a station's ports (SAMPLED_PORTS) into the dataset's trajectory arrays."""

    def __init__(self):
        self._samples = {key: [] for key in ("t", *SAMPLED_PORTS)}

    def __len__(self) -> int:
        return len(self._samples["t"])

    def sample(self, diagram, context) -> None:
        self._samples["t"].append(context.get_time())
        for key, port in SAMPLED_PORTS.items():
            value = diagram.GetOutputPort(port).Eval(context)
            self._samples[key].append(
                value.GetAsMatrix4() if hasattr(value, "GetAsMatrix4") else np.array(value)
            )

    def arrays(self) -> dict[str, np.ndarray]:
        trajectory = {
            key: np.asarray(values, dtype=float).reshape(len(values), *np.shape(values[0]))
            for key, values in self._samples.items()
        }
        for key in ("pedal", "engaged"):
            trajectory[key] = trajectory[key].reshape(-1)
        return trajectory


def first_images(
    generated: GeneratedScene, *, left: np.ndarray, right: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """The first rendered images as the learner sees them: with the generated scene's
    image-space camera effects, drawn from its seed (a scripted and a human demonstration of
    one scene get the same)."""
    rng = np.random.default_rng([generated.seed, 7])
    left = apply_camera_effects(left, generated.image_effects, rng)
    if right is not None:
        right = apply_camera_effects(right, generated.image_effects, rng)
    return left, right


def camera_meta(station, *, image_size: tuple[int, int] | None = None) -> dict:
    """The dataset's camera record of a station (intrinsics, lens poses, plane height).
    image_size (width, height): the images' actual size, when a capture device delivers
    another size than the camera model's (the field of view is kept, K rescaled)."""
    camera = station.camera
    if image_size is not None and tuple(image_size) != (camera.width_px, camera.height_px):
        camera = camera.with_size(*image_size)
    model = station.camera_model
    K = camera.intrinsics if model is None else np.array(model.K["left"], dtype=float)
    if image_size is not None and model is not None:
        K = K.copy()  # the calibration's intrinsics rescaled to the delivered size
        K[0] *= image_size[0] / station.camera.width_px
        K[1] *= image_size[1] / station.camera.height_px
    meta = {
        "width_px": camera.width_px,
        "height_px": camera.height_px,
        "K": K.tolist(),
        "X_WC_left": station.X_WC["left"].tolist(),
        "plane_height_W": station.plane_height_W,
        "fov_m": [camera.fov_width, camera.fov_height],
        "calibrated": bool(model is not None and model.calibrated),
        "calibration": "" if model is None else model.source,
    }
    if model is not None:
        meta["distortion_left"] = [float(v) for v in model.distortion["left"]]
    if "right" in station.X_WC:
        meta["X_WC_right"] = station.X_WC["right"].tolist()
    return meta


def ground_truth_bodies(
    scene, camera, X_WC, X_WP, *, targets, label_image=None, labels=None, pinhole=True
) -> tuple[list[dict], dict]:
    """The dataset's body records and masks: the analytic ground truth of analysis/twin/scene,
    or, where bodies can hide each other (overlapping bodies, an instrument shaft) and a
    rendered `label_image` with its body -> label map is given, the label image's masks and
    boxes (the analytic centres kept). `pinhole` False (an off-nominal lens: rolled,
    tilted, distorting, which the analytic pinhole of `camera` at X_WC does not image): all
    from the label image, centres the masks' centroids."""
    truths = ground_truth(scene, camera, X_WC, X_WP)
    hidden = bool(scene.allow_overlap) or scene.instrument is not None or not pinhole
    if hidden and label_image is not None:
        centres = {t.name: t.center_px for t in truths} if pinhole else None
        by_name = {
            t.name: t for t in ground_truth_from_labels(label_image, labels, centers_px=centres)
        }
        truths = [by_name[body.name] for body in scene.bodies]
    elif not pinhole:
        raise ValueError("ground_truth_bodies: an off-nominal lens needs the label image")
    bodies, masks = [], {}
    for body, truth in zip(scene.bodies, truths, strict=True):
        if truth.box_xywh_px is None:
            continue  # not in view at all (the generator keeps bodies in view)
        bodies.append(
            {
                "name": body.name,
                "color": body.color,
                "shape": body.shape,
                "is_target": body.name in set(targets),
                "box": [int(v) for v in truth.box_xywh_px],
                "center_px": [float(v) for v in truth.center_px],
                "mask_file": f"masks/{body.name}.png",
            }
        )
        masks[body.name] = truth.mask
    return bodies, masks


def record_demonstration(
    config: RecordingConfig, experiment: int, seed: int, root: str | Path
) -> str:
    """Records one demonstration into the dataset folder `root` (written atomically, not
    indexed: see `record_dataset`); returns its folder name."""
    encoded = render_demonstration(config, experiment, seed)
    write_encoded(root, encoded)
    return encoded.name


def render_demonstration(
    config: RecordingConfig, experiment: int, seed: int
) -> EncodedDemonstration:
    """Records one demonstration through the full Diagram and returns its folder's files as
    bytes (a task that runs anywhere: it reads and writes no files)."""
    name = demonstration_name(experiment, seed)
    geometry = StewartGeometry.sprk()
    generated = generate_task_scene(
        experiment,
        seed,
        config=config.generation,
        camera=config.camera,
        geometry=geometry,
        guard=config.guard,
    )
    plan = plan_demonstration(
        generated,
        config=config.expert,
        seed=seed,
        clutch=config.clutch,
        guard=config.guard,
        camera=config.camera,
        geometry=geometry,
        mounting=config.mounting,
    )
    scenario = TeleopScenario(
        mtm=ScriptedMtm(script=plan.script),
        clutch=config.clutch,
        guard=config.guard,
        platform=SimulatedPlatform(servos=config.servos, period=config.platform_period),
        camera=SimulatedEndoscope(
            camera=config.camera,
            stereo=config.stereo,
            mounting=config.mounting,
            calibration_file=config.calibration_file,
        ),
        scene=generated.scene,
        control_period=config.control_period,
        duration=plan.duration,
    )
    station = build_teleop(scenario)
    diagram = station.diagram
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()

    left, right = first_images(
        generated,
        left=_rgb(diagram.GetOutputPort("color_image_left").Eval(context)),
        right=_rgb(diagram.GetOutputPort("color_image_right").Eval(context))
        if config.stereo
        else None,
    )
    X_WP = diagram.GetOutputPort("X_BP_measured").Eval(context).GetAsMatrix4()
    scene = generated.scene
    pinhole = config.mounting.is_nominal
    hidden = bool(scene.allow_overlap) or scene.instrument is not None or not pinhole
    bodies, masks = ground_truth_bodies(
        scene,
        config.camera,
        station.X_WC["left"],
        X_WP,
        targets=generated.targets,
        label_image=np.array(diagram.GetOutputPort("label_image_left").Eval(context).data)
        if hidden
        else None,
        labels=station.labels,
        pinhole=pinhole,
    )
    sampler = TrajectorySampler()
    steps = math.floor(plan.duration / config.sample_period + 1e-9) + 1
    for k in range(steps):
        simulator.AdvanceTo(k * config.sample_period)
        sampler.sample(diagram, context)
    meta = {
        "source": "simulation",
        "experiment": experiment,
        "seed": seed,
        "task": generated.task,
        "camera": camera_meta(station),
        "scene_yaml": generated.scene.dumps(),
        "expert": {
            "tour": plan.tour,
            "segments": [dataclasses.asdict(s) for s in plan.segments],
            "pans": plan.pans,
        },
        "bodies": bodies,
    }
    return encode_demonstration(
        name, meta=meta, left=left, right=right, trajectory=sampler.arrays(), masks=masks
    )


class RecordingError(RuntimeError):
    """Some demonstrations could not be recorded, even after their retries (the others are
    written and indexed)."""

    def __init__(self, failures: dict[str, str]):
        self.failures = dict(failures)
        listed = "; ".join(f"{name}: {error}" for name, error in sorted(failures.items()))
        super().__init__(f"{len(failures)} demonstration(s) failed after retries: {listed}")


Task = Callable[[RecordingConfig, int, int], EncodedDemonstration]
"""Records one demonstration (config, experiment, seed) -> its files; `render_demonstration`
unless a test injects faults."""


def record_dataset(
    config: RecordingConfig,
    *,
    experiment: int,
    seeds: list[int],
    out: str | Path,
    workers: int = 1,
    client=None,
    resume: bool = True,
    progress: bool = True,
    retries: int = 2,
    task: Task | None = None,
) -> list[str]:
    """Records the demonstrations of these seeds into `out`, skipping those already complete
    when `resume`; returns all their names.

    Where the tasks run: on `client` (a `distributed.Client`, diagrams/cluster.py) when
    given; else in this process when workers is 1, else on a LocalCluster of `workers`
    processes started for this call. Each result is written here, atomically, as it
    arrives, and indexed. On a cluster a task that raises is retried `retries` times (one on
    a worker that died is rescheduled by Dask); those that still fail are reported by
    RecordingError after the others are written. An interrupt (Ctrl-C) cancels the rest and
    leaves only whole demonstrations (`resume` continues)."""
    writer = DatasetWriter(out)
    names = [demonstration_name(experiment, s) for s in seeds]
    if resume:
        for name in names:  # folders finished after the last index update
            if writer.is_complete(name):
                writer.add(name)
    todo = [s for s, n in zip(seeds, names, strict=True) if not (resume and writer.has(n))]
    if not todo:
        return names
    from tqdm import tqdm

    task = task or render_demonstration
    bar = tqdm(total=len(todo), desc=f"experiment {experiment}", unit="demo", disable=not progress)
    with bar, contextlib.ExitStack() as stack:
        if client is None and workers == 1:
            for seed in todo:
                _store(writer, task(config, experiment, seed))
                bar.update(1)
            return names
        if client is None:
            client = stack.enter_context(connect(LOCAL, workers=workers))
        failures = _record_on_cluster(
            client, task, config, experiment, todo, writer, bar=bar, retries=retries
        )
    if failures:
        raise RecordingError(failures)
    return names


def _store(writer: DatasetWriter, encoded: EncodedDemonstration) -> None:
    write_encoded(writer.root, encoded)
    writer.add(encoded.name)


def _record_on_cluster(client, task, config, experiment, seeds, writer, *, bar, retries):
    """Submits one task per seed, writes each result as it completes; returns the failures
    (name -> error)."""
    from distributed import as_completed

    run = uuid.uuid4().hex[:8]
    futures = {}
    for seed in seeds:
        name = demonstration_name(experiment, seed)
        future = client.submit(
            task, config, experiment, seed, key=f"record-{name}-{run}", retries=retries, pure=False
        )
        futures[future] = name
    failures = {}
    try:
        for future in as_completed(list(futures)):
            name = futures.pop(future)
            if future.status == "error":
                failures[name] = f"{type(future.exception()).__name__}: {future.exception()}"
                bar.write(f"{name} failed after {retries} retries: {failures[name]}")
            else:
                _store(writer, future.result())
            future.release()
            bar.update(1)
    except BaseException:
        client.cancel(list(futures))
        raise
    return failures
