"""Scenes for the experiments beyond the paper's three: tasks that need learning.

`generate_task_scene(experiment, seed)` gives a `GeneratedScene` for every experiment number:
1-3 are the paper's (analysis/twin/scene_generators.py `generate_scene`); the others are
derived from a generated scene of the paper's kind, changing only bodies' colour, shape
class and size *inside their footprint* (a body is only ever shrunk or replaced by a disc
that fits inside it), so every placement guarantee of the generator (gaps, in view,
centrable) still holds and the generator's options (presets, randomisation) apply as they
are:

- 4, **conjunction** ("centre the blue disc"): one blue disc (the target) among blue
  rectangles and yellow or orange discs, at least one of each. Every disc of the scene has
  one diameter, so neither colour (blue rectangles share it), nor shape (the other discs share
  it), nor size tells the target apart: only the conjunction of colour and shape does.
  Derived from experiment 3's scenes with 2-4 rectangles.
- 5, **size** ("centre the largest disc"): discs of one colour (drawn per scene from blue,
  yellow, orange) that differ only in size: the target keeps its diameter, every distractor
  is shrunk to 60-80 % of it. Derived from experiment 1's scenes with 1-3 distractors.
- 6: the conjunction task's scenes again (its own seed stream), for the experiment with the
  person-like expert (analysis/learning/experiments.py `EXPERIMENTS` says which expert and
  which scene preset each experiment uses).

The derived scenes draw from their own stream (a SeedSequence of the experiment and seed),
and keep the base scene's image effects, light and slab.
"""

import dataclasses

import numpy as np

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.camera.lens import LensMounting
from dwellcam.analysis.common.draws import uniform as _uniform
from dwellcam.analysis.control.guard import GuardConfig
from dwellcam.analysis.platform.kinematics import StewartGeometry
from dwellcam.analysis.twin.scene import COLORS, ForeignBody
from dwellcam.analysis.twin.scene_generators import (
    TASKS,
    GeneratedScene,
    SceneGenerationConfig,
    generate_scene,
)

TASK_EXPERIMENTS = {
    4: "centre the blue disc",
    5: "centre the largest disc",
    6: "centre the blue disc",
}
"""The derived experiments' task lines (the paper's: scene_generators.TASKS)."""
ALL_EXPERIMENTS = (*TASKS, *TASK_EXPERIMENTS)

CONJUNCTION_RECTANGLES = [2, 4]
"""Rectangles of the base scene of a conjunction scene (each becomes a blue rectangle or a
yellow / orange disc)."""
OTHER_DISC_COLORS = ("yellow", "orange")
SIZE_DISTRACTORS = [1, 3]
"""Distractors of a size scene."""
SIZE_SHRINK = [0.6, 0.8]
"""A size scene's distractor diameter / the target's."""
SIZE_COLORS = ("blue", "yellow", "orange")

_BASE = {4: 3, 5: 1, 6: 3}
"""The paper's experiment each derived one starts from."""
_STREAM = 0x5441534B
"""Mixed into a derived scene's SeedSequence (its stream differs from the base scene's)."""


@dataclasses.dataclass
class TaskScene(GeneratedScene):
    """A generated scene of any experiment (its task line from `TASK_EXPERIMENTS` or the
    paper's `TASKS`)."""

    @property
    def task(self) -> str:
        return TASK_EXPERIMENTS.get(self.experiment) or TASKS[self.experiment]


def task_of(experiment: int) -> str:
    """The task line of an experiment."""
    if experiment not in ALL_EXPERIMENTS:
        raise ValueError(f"experiment must be one of {ALL_EXPERIMENTS}, got {experiment!r}")
    return TASK_EXPERIMENTS.get(experiment) or TASKS[experiment]


def generate_task_scene(
    experiment: int,
    seed: int,
    *,
    config: SceneGenerationConfig | None = None,
    camera: EndoscopeCamera | None = None,
    geometry: StewartGeometry | None = None,
    guard: GuardConfig | None = None,
    mounting: LensMounting | None = None,
) -> GeneratedScene:
    """The scene of (experiment, seed) under a generator configuration (module docstring);
    `mounting`: bodies in an off-nominal lens's view (`generate_scene`)."""
    task_of(experiment)
    config = config or SceneGenerationConfig()
    kwargs = dict(camera=camera, geometry=geometry, guard=guard, mounting=mounting)
    if experiment in TASKS:
        return generate_scene(experiment, seed, config=config, **kwargs)
    base_config = dataclasses.replace(config)
    if _BASE[experiment] == 3:
        base_config.experiment3_rectangles = list(CONJUNCTION_RECTANGLES)
        # The task decides shapes and colours: the hard phantoms' shape and colour options
        # would take the rectangles it recolours away (touching, border-cut, instrument,
        # slab and working-distance options stay).
        base_config.hard = dataclasses.replace(
            config.hard, experiment3_distractor_shapes=[], near_slab_share=0.0, monochrome_share=0.0
        )
    else:
        base_config.experiment1_distractors = list(SIZE_DISTRACTORS)
        base_config.same_size_discs = True
    base_config = base_config.validate(source=f"base scenes of experiment {experiment}")
    # The base scene's own stream: the experiment number in the seed keeps experiment 6's
    # scenes apart from experiment 4's.
    base = generate_scene(_BASE[experiment], seed * 8 + experiment, config=base_config, **kwargs)
    rng = np.random.default_rng([_STREAM, int(experiment), int(seed)])
    if _BASE[experiment] == 3:
        bodies, targets = _conjunction(base, rng)
    else:
        bodies, targets = _size(base, rng)
    scene = dataclasses.replace(base.scene, bodies=bodies).validate(
        source=f"scene of experiment {experiment}, seed {seed}"
    )
    return TaskScene(
        scene=scene,
        targets=targets,
        experiment=int(experiment),
        seed=int(seed),
        image_effects=base.image_effects,
    )


def _recoloured(body: ForeignBody, color: str) -> list[float] | None:
    """The body's jittered colour moved to another named colour (the same jitter)."""
    if body.color_rgb is None:
        return None
    ratio = np.asarray(body.color_rgb) / np.maximum(np.asarray(COLORS[body.color]), 1e-6)
    return np.clip(np.asarray(COLORS[color]) * ratio, 0.0, 1.0).tolist()


def _as(body: ForeignBody, *, color: str, shape: str, size: list[float]) -> ForeignBody:
    rise = min(body.dome_height, min(size) / 2) if body.top != "flat" else 0.0
    return dataclasses.replace(
        body,
        color=color,
        color_rgb=_recoloured(body, color),
        shape=shape,
        size=list(size),
        dome_height=rise,
        cylinder_axis="length" if shape == "disc" else body.cylinder_axis,
    )


def _renamed(bodies: list[ForeignBody], old_targets: list[str]):
    """Names colour_shape_index again (the targets follow)."""
    out, targets = [], []
    for k, body in enumerate(bodies):
        name = f"{body.color}_{body.shape}_{k}"
        if body.name in old_targets:
            targets.append(name)
        out.append(dataclasses.replace(body, name=name))
    return out, targets


def _conjunction(base: GeneratedScene, rng) -> tuple[list[ForeignBody], list[str]]:
    """Blue disc target; each rectangle a blue rectangle or a yellow / orange disc of the
    scene's one disc diameter (at least one of each)."""
    (target,) = base.targets
    rectangles = [b for b in base.scene.bodies if b.shape == "rectangle"]
    order = rng.permutation(len(rectangles))
    as_disc = np.zeros(len(rectangles), dtype=bool)
    as_disc[order[0]] = True  # one of each kind, the rest by a coin each
    coins = rng.uniform(size=len(rectangles))
    for k in order[2:]:
        as_disc[k] = coins[k] < 0.5
    disc_colours = rng.uniform(size=len(rectangles))
    target_body = base.scene.body(target)
    widths = [r.size[1] for r, d in zip(rectangles, as_disc, strict=True) if d]
    diameter = min([target_body.size[0], *widths])
    bodies = []
    for body in base.scene.bodies:
        if body.name == target:
            bodies.append(_as(body, color="blue", shape="disc", size=[diameter]))
        elif body.shape == "rectangle":
            k = rectangles.index(body)
            if as_disc[k]:
                colour = OTHER_DISC_COLORS[int(disc_colours[k] * len(OTHER_DISC_COLORS))]
                bodies.append(_as(body, color=colour, shape="disc", size=[diameter]))
            else:
                bodies.append(_as(body, color="blue", shape="rectangle", size=list(body.size)))
        else:
            bodies.append(body)
    return _renamed(bodies, [target])


def _size(base: GeneratedScene, rng) -> tuple[list[ForeignBody], list[str]]:
    """Discs of one colour; the distractors shrunk to SIZE_SHRINK of the target's diameter."""
    (target,) = base.targets
    colour = SIZE_COLORS[min(int(rng.uniform() * len(SIZE_COLORS)), len(SIZE_COLORS) - 1)]
    diameter = base.scene.body(target).size[0]
    bodies = []
    for body in base.scene.bodies:
        shrink = _uniform(rng, SIZE_SHRINK)
        size = [diameter] if body.name == target else [diameter * shrink]
        bodies.append(_as(body, color=colour, shape="disc", size=size))
    return _renamed(bodies, [target])


def generalisation_config(experiment: int, base: SceneGenerationConfig) -> SceneGenerationConfig:
    """New scenes of the same task: other counts, and a brighter / dimmer light with more
    room light than the training scenes (placements differ by seed anyway). Experiments 4-6
    fix their counts themselves (analysis/twin/task_scenes.py): only the light changes.
    The camera effects are the preset's (on: gain, white balance, blur, noise)."""
    config = dataclasses.replace(base)
    if experiment == 1:
        config.experiment1_distractors = [3, 4]
    elif experiment == 2:
        config.experiment2_targets = [2, 5]
        config.experiment2_distractors = [2, 3]
    elif experiment == 3:
        config.experiment3_rectangles = [3, 4]
    randomization = dataclasses.replace(base.randomization)
    randomization.light_intensity = [3.2, 5.0]
    randomization.fill_intensity = [0.2, 0.6]
    config.randomization = randomization
    return config.validate(source=f"generalisation scenes of experiment {experiment}")
