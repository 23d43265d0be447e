"""Seeded phantom scenes for the paper's three experiments (section VI), with domain
randomisation.

`generate_scene(experiment, seed)` lays out foreign bodies on the slab and returns a
`GeneratedScene`: the `PhantomScene`, the names of the bodies the expert must centre
(`targets`, in scene order; the visiting order is the expert's business) and the camera's
image-space effects for the demonstration.

- Experiment 1: one blue and 1-2 yellow discs of one size; target: the blue one.
- Experiment 2: 1-4 blue and 1-4 yellow discs of one size; targets: every blue one.
- Experiment 3: one disc and 1-3 rectangles, each of a random colour out of yellow, blue,
  orange (the disc's too); target: the disc.

Placement (random sequential placement: each body uniformly among the free places on a
0.1 mm grid, jittered and checked exactly; the whole layout is retried if one gets stuck;
numpy Generators seeded from (experiment, seed)): bodies keep
`min_gap` apart (footprint to footprint; at least the scene's validation gap), are wholly
inside the left image at home with `image_margin` to spare (the body's rims are projected
through the camera model, so the perspective growth of its raised top counts), and their
centres lie where the guard's certified box can centre them (|x|, |y| <= half range minus
`centring_margin`; a point at (x, y) in P is centred by the pan (-x, -y)).

Highlights, the paper's failure mode: bodies are glossy and have curved tops (a dome gives a
highlight spot, a cylindrical bend a streak that can cut a body in two under a glare mask;
analysis/twin/scene.py). The knobs that set how often bodies split are in `HighlightConfig`:
`cylinder_share` (which bodies get a bend), `cylinder_aligned_share` (which of those are
turned so that their bend axis is square to the view direction at home, which puts the streak
across the body in the first image; a randomly turned, shallow bend shows a streak only in
a small share of placements), `cylinder_share_by_experiment` (the same per experiment), the
bend and dome heights, and the glossiness range in `DomainRandomization`. The ``paper``
preset's figures are in `preset`; benchmarks/scene_box_accuracy.py measures them.

Random streams: layout, appearance (tops, glossiness, colours), lighting and slab, and camera
effects each draw from their own child of one SeedSequence, so changing e.g. the glossiness
range does not move the bodies. Only the aligned flags feed back into the layout (an aligned
rectangle's yaw follows its position).

Harder phantoms (issue 14): `HardPhantoms` (the config's ``hard`` field) holds options that
go beyond the paper's easy world, each off by default and drawn from a stream of its own only
when on (so default scenes are unchanged): the registry's other shapes (analysis/twin/
shapes.py), colours near the slab's, monochrome scenes, bodies touching or overlapping, bodies
cut by the image border, a world-fixed instrument shaft, a wet, curved slab with vessels and
blood stains, a change of working distance. `hard_option_families` gives each alone.

Presets (`preset`): ``clean`` (no randomisation, domes only: a baseline), ``paper`` (the
defaults: aims at the paper's conditions, some bodies split; its bend shares calibrated so
that the paper's method scores about as in the paper), ``hard`` (wider ranges),
``hard_phantoms`` (``hard`` with every `HardPhantoms` option on). Their measured box
accuracies: DESIGN.md, "Measured figures".
"""

import dataclasses
import math
import typing

import numpy as np

from dwellcam.analysis.camera.camera_model import EndoscopeCamera, plane_to_pixels
from dwellcam.analysis.camera.lens import LensMounting
from dwellcam.analysis.common.config import Config, fail, setting
from dwellcam.analysis.common.draws import integers as _integers
from dwellcam.analysis.common.draws import uniform as _uniform
from dwellcam.analysis.control.guard import GuardConfig
from dwellcam.analysis.platform.kinematics import StewartGeometry
from dwellcam.analysis.twin.image_effects import (
    ImageEffectRanges,
    ImageEffects,
    sample_image_effects,
)
from dwellcam.analysis.twin.scene import (
    COLORS,
    NEAR_SLAB_COLORS,
    NOMINAL_LIGHT_INTENSITY,
    ForeignBody,
    Instrument,
    Lighting,
    PhantomScene,
    Slab,
    SlabMarkings,
    body_footprint,
    body_outline_points_P,
    polygon_gap,
)
from dwellcam.analysis.twin.shapes import SHAPES as SHAPE_REGISTRY
from dwellcam.analysis.twin.shapes import half_extents as shape_half_extents
from dwellcam.analysis.twin.shapes import radii as shape_radii
from dwellcam.analysis.twin.shapes import scaled_size

EXPERIMENTS = (1, 2, 3)
TASKS = {1: "centre the blue body", 2: "centre every blue body", 3: "centre the circle"}
"""The expert's task in each experiment (the paper, section VI), as demonstrations record it."""
PRESETS = ("clean", "paper", "hard", "hard_phantoms")


# ---------------------------------------------------------------------------- configuration


@dataclasses.dataclass
class HighlightConfig(Config):
    """Body tops: how many bodies can show a splitting streak (module docstring)."""

    cylinder_share: float = setting(0.3, low=0, high=1)
    """Probability that a body gets a cylindrical bend (a streak) instead of a dome (a spot)."""
    cylinder_share_by_experiment: list[float] = setting([], low=0, high=1)
    """Empty, or 3 values overriding cylinder_share for experiments 1, 2, 3 (calibration)."""
    cylinder_aligned_share: float = setting(0.5, low=0, high=1)
    """Of the bent bodies, the share turned so that the bend axis is square to the view
    direction at home (the streak then crosses the body in the first image)."""
    aligned_jitter: float = setting(math.radians(4.0), low=0, high=math.pi, unit="rad")
    """rad: an aligned body's bend axis is off square by up to this much."""
    cylinder_axis_width_share: float = setting(0.5, low=0, high=1)
    """For bent rectangles, the probability that the bend runs along the width (the streak
    crosses the long side, cutting the body into two short halves) rather than the length."""
    flat_share: float = setting(0.0, low=0, high=1)
    """Probability that a body has a flat top (no highlight off the optical axis)."""
    dome_height: list[float] = setting(
        [0.00015, 0.0003], length=2, ordered=True, low=0, high=0.002, unit="m"
    )
    """m: range of a dome's rise over the side wall."""
    cylinder_height: list[float] = setting(
        [0.0002, 0.0004], length=2, ordered=True, low=0, high=0.002, unit="m"
    )
    """m: range of a bend's rise over the side wall (more rise: a streak for wider views)."""

    def share_for(self, experiment: int) -> float:
        """The cylinder share of an experiment (the override if given)."""
        if self.cylinder_share_by_experiment:
            return self.cylinder_share_by_experiment[EXPERIMENTS.index(experiment)]
        return self.cylinder_share

    def cross_check(self, source: str) -> None:
        super().cross_check(source)
        by_experiment = self.cylinder_share_by_experiment
        if len(by_experiment) not in (0, len(EXPERIMENTS)):
            fail(source, "cylinder_share_by_experiment", "empty or 3 shares", by_experiment)
        if self.flat_share + max([self.cylinder_share, *by_experiment]) > 1 + 1e-12:
            fail(source, "flat_share", "<= 1 - every cylinder share", self.flat_share)


@dataclasses.dataclass
class DomainRandomization(Config):
    """Ranges for the scene's look: light, specular strength, slab, camera (image effects).
    Ranges are [low, high], drawn uniformly; a range with low == high is fixed."""

    light_intensity: list[float] = setting(
        [NOMINAL_LIGHT_INTENSITY, NOMINAL_LIGHT_INTENSITY], length=2, ordered=True, low=0, high=1e3
    )
    """The endoscope's point light (Drake intensity; colours are calibrated for 4)."""
    light_position_jitter: float = setting(0.0, low=0, high=0.1, unit="m")
    """m: the light moves by up to this much from the lens, in C's x-y plane."""
    fill_intensity: list[float] = setting([0.0, 0.0], length=2, ordered=True, low=0, high=1e3)
    """World-fixed directional fill light (room light); 0 = none."""
    fill_direction_jitter: float = setting(0.0, low=0, high=math.pi / 2, unit="rad")
    """rad: the fill light's direction tilts by up to this much from straight down."""
    glossiness: list[float] = setting([0.95, 0.95], length=2, ordered=True, low=0, high=1)
    """Body glossiness (specular strength: roughness 0.9 - 0.8 glossiness)."""
    body_color_jitter: float = setting(0.0, low=0, high=1)
    """Relative per-channel jitter of a body's base colour (0.05: each channel x U(0.95, 1.05))."""
    slab_color_jitter: float = setting(0.0, low=0, high=1)
    """Relative per-channel jitter of the slab's base colour."""
    slab_texture_amplitude: list[float] = setting(
        [0.12, 0.12], length=2, ordered=True, low=0, high=1
    )
    """Peak-to-peak brightness variation of the slab's texture."""
    slab_texture_feature_size: list[float] = setting(
        [0.002, 0.002], length=2, ordered=True, low=1e-5, high=0.1, unit="m"
    )
    """m: blotch size of the slab's texture."""
    slab_texture_pattern: bool = False
    """True: every scene gets its own slab texture pattern (a drawn texture seed); False: the
    slab template's seed."""
    camera: ImageEffectRanges = setting(factory=ImageEffectRanges)
    """Image-space effects (analysis/twin/image_effects.py): gain, white balance, blur, noise."""


@dataclasses.dataclass
class HardPhantoms(Config):
    """Options that make the phantoms harder than the paper's (issue 14), each off by default
    and combinable; with all off, `generate_scene` draws exactly what it drew before they
    existed (they draw from a stream of their own, and only when on). Ranges are [low, high]
    drawn uniformly. The ``hard_phantoms`` preset turns them all on (`preset`)."""

    experiment12_shapes: list[str] = setting([], choices=sorted(SHAPE_REGISTRY))
    """Experiments 1-2: shapes each body is drawn from (empty: discs, the paper's). The task
    stays "the blue body": colour decides, the shapes only vary."""
    experiment3_distractor_shapes: list[str] = setting(
        [], choices=sorted(set(SHAPE_REGISTRY) - {"disc"})
    )
    """Experiment 3: shapes the non-disc bodies are drawn from (empty: rectangles)."""
    body_length: list[float] = setting(
        [0.003, 0.0048], length=2, ordered=True, low=5e-4, high=0.015, unit="m"
    )
    """m: characteristic length (about the longest extent) of a body whose shape is drawn
    from the lists above; discs and rectangles keep their own size ranges."""
    near_slab_share: float = setting(0.0, low=0, high=1)
    """Probability that a distractor (experiment 3: any body, the target too) takes a colour
    close to the slab's (one of `near_slab_colors`)."""
    near_slab_colors: list[str] = setting(list(NEAR_SLAB_COLORS), choices=sorted(COLORS))
    monochrome_share: float = setting(0.0, low=0, high=1)
    """Experiment 3: probability that every body has the disc's colour, so that distractors
    differ from the target only in shape."""
    touching_share: float = setting(0.0, low=0, high=1)
    """Probability that a body is laid against one placed before it, touching or partly
    overlapping it (then the scene allows overlaps)."""
    overlap_depth: list[float] = setting([0.0, 0.0], length=2, ordered=True, low=0, high=0.002)
    """m: how far such a body reaches into the other (0: just touching); the footprints'
    separating-axis penetration."""
    border_cut_share: float = setting(0.0, low=0, high=1)
    """Probability that a distractor is cut by the image border at home."""
    border_cut_depth: list[float] = setting([0.2, 0.6], length=2, ordered=True, low=0.05, high=0.9)
    """Share of such a body's extent (across the border) that lies outside the image."""
    instrument_share: float = setting(0.0, low=0, high=1)
    """Probability that an instrument shaft crosses the view (tip inside the view, shaft
    leaving it); it is world-fixed: still in the image while the platform moves the phantom
    under it during a demonstration (the tool itself does not move)."""
    instrument_radius: list[float] = setting(
        [0.0008, 0.0014], length=2, ordered=True, above=0, high=0.005, unit="m"
    )
    instrument_clearance: list[float] = setting(
        [0.0005, 0.002], length=2, ordered=True, low=0, high=0.02, unit="m"
    )
    """m: gap between the shaft's underside and the tallest body."""
    slab_glossiness: list[float] = setting([0.0, 0.0], length=2, ordered=True, low=0, high=1)
    """The slab's glossiness (0: matte silicone; 0.6-0.9: wet tissue with specular glints)."""
    slab_curvature: list[float] = setting([0.0, 0.0], length=2, ordered=True, low=0, high=4.0)
    """1/m: the slab's bowl curvature (`Slab.curvature`; 0: flat)."""
    vessels: list[int] = setting([0, 0], length=2, ordered=True, low=0, high=30)
    """Count range of vessels painted on the slab (chroma texture)."""
    vessel_width: list[float] = setting(
        [0.0002, 0.0006], length=2, ordered=True, above=0, high=0.003, unit="m"
    )
    stains: list[int] = setting([0, 0], length=2, ordered=True, low=0, high=30)
    """Count range of blood-red stains on the slab."""
    working_distance_scale: list[float] = setting(
        [1.0, 1.0], length=2, ordered=True, low=0.6, high=1.6
    )
    """Change of working distance: the phantom (bodies, heights, textures, the instrument) is
    scaled by s, which images as the nominal phantom seen from working_distance / s (s > 1:
    closer); the gaps, margins and the pan range stay in metres."""

    @property
    def slab_changes(self) -> bool:
        """Whether any slab option is on."""
        return (
            max(self.slab_glossiness) > 0
            or max(self.slab_curvature) > 0
            or max(self.vessels) > 0
            or max(self.stains) > 0
        )


@dataclasses.dataclass
class SceneGenerationConfig(Config):
    """Everything `generate_scene` draws from (SI units); the defaults are the ``paper``
    preset. YAML through Drake's yaml_load_typed / yaml_dump_typed."""

    experiment1_distractors: list[int] = setting([1, 2], length=2, ordered=True, low=0, high=7)
    """Count range of yellow discs beside the one blue disc."""
    experiment2_targets: list[int] = setting([1, 4], length=2, ordered=True, low=1, high=8)
    experiment2_distractors: list[int] = setting([1, 4], length=2, ordered=True, low=0, high=8)
    experiment3_rectangles: list[int] = setting([1, 3], length=2, ordered=True, low=0, high=7)
    experiment3_colors: list[str] = setting(
        ["yellow", "blue", "orange"], choices=sorted(COLORS), min_length=1
    )
    """Colours a body of experiment 3 (the disc as well as the rectangles) is drawn from."""
    target_color: str = setting("blue", choices=sorted(COLORS))
    """Experiments 1 and 2: the colour to centre."""
    distractor_color: str = setting("yellow", choices=sorted(COLORS))
    disc_diameter: list[float] = setting(
        [0.003, 0.0045], length=2, ordered=True, low=1e-4, high=0.02, unit="m"
    )
    """m."""
    rectangle_length: list[float] = setting(
        [0.0042, 0.0048], length=2, ordered=True, low=1e-4, high=0.02, unit="m"
    )
    """m (along the body's x)."""
    rectangle_width: list[float] = setting(
        [0.0027, 0.0033], length=2, ordered=True, low=1e-4, high=0.02, unit="m"
    )
    """m."""
    thickness: list[float] = setting(
        [0.0012, 0.0018], length=2, ordered=True, low=1e-5, high=0.01, unit="m"
    )
    """m: side-wall height above the phantom plane."""
    same_size_discs: bool = True
    """Experiments 1 and 2: all discs of a scene share one diameter and thickness (the paper:
    "of the same size and shape")."""
    min_gap: float = setting(0.001, low=0, high=0.02, unit="m")
    """m: footprint-to-footprint distance between bodies (>= the scene's validation gap)."""
    image_margin: float = setting(0.0005, low=0, high=0.01, unit="m")
    """m on the phantom: every body stays this far inside the left image at home."""
    centring_margin: float = setting(0.001, low=0, high=0.01, unit="m")
    """m: body centres keep |x|, |y| <= guard half range - this."""
    max_attempts: int = setting(200, low=1)
    """Whole-layout retries before giving up."""
    tries_per_body: int = setting(200, low=1)
    """Positions tried for one body before the layout is restarted."""
    highlights: HighlightConfig = setting(
        factory=lambda: HighlightConfig(cylinder_share_by_experiment=[0.25, 0.45, 0.2])
    )
    """Paper preset: per-experiment bend shares fitted so that the paper-faithful proposals'
    box accuracy lands near the paper's 80 / 70.8 / 70.5 % (see `preset`)."""
    randomization: DomainRandomization = setting(
        factory=lambda: DomainRandomization(
            light_intensity=[3.6, 4.4],
            light_position_jitter=0.0005,
            fill_intensity=[0.0, 0.3],
            fill_direction_jitter=math.radians(20.0),
            glossiness=[0.9, 1.0],
            body_color_jitter=0.05,
            slab_color_jitter=0.05,
            slab_texture_amplitude=[0.08, 0.16],
            slab_texture_feature_size=[0.0015, 0.003],
            slab_texture_pattern=True,
            camera=ImageEffectRanges(
                gain=[0.92, 1.08],
                white_balance=[0.96, 1.04],
                blur_sigma_px=[0.5, 1.2],
                noise_sigma=[1.0, 3.0],
            ),
        )
    )
    slab: Slab = setting(factory=Slab)
    """The slab template (size, thickness, colour, texture); randomisation jitters a copy."""
    hard: HardPhantoms = setting(factory=HardPhantoms)
    """Harder phantoms (issue 14): every option off by default."""

    def cross_check(self, source: str) -> None:
        super().cross_check(source)
        if self.target_color == self.distractor_color:
            fail(source, "distractor_color", "different from target_color", self.distractor_color)
        if self.hard.near_slab_share > 0 and self.target_color in self.hard.near_slab_colors:
            fail(
                source,
                "hard.near_slab_colors",
                f"colours other than target_color {self.target_color!r}",
                self.hard.near_slab_colors,
            )


def preset(name: str) -> SceneGenerationConfig:
    """A named configuration, validated: ``clean``, ``paper`` (= the defaults), ``hard``.

    - clean: no randomisation at all (nominal light, no fill, fixed glossiness 0.95, the
      slab template as is, neutral camera) and dome tops only (a highlight spot; no streaks).
    - paper: the defaults (see the field defaults): glossy bodies (0.9-1.0); 25 / 45 / 20 %
      of the bodies bent (experiments 1 / 2 / 3), half of those turned to show their streak
      at home; mild light / slab / camera jitter.
    - hard: wider ranges: more (70 %) and higher bends, dimmer to brighter light with a
      stronger fill, stronger slab texture, more blur, noise and colour casts.
    The paper-faithful proposals' box accuracy on each (benchmarks/scene_box_accuracy.py):
    DESIGN.md, "Measured figures".
    """
    if name == "paper":
        return SceneGenerationConfig().validate(source="preset 'paper'")
    if name == "clean":
        return SceneGenerationConfig(
            highlights=HighlightConfig(
                cylinder_share=0.0,
                cylinder_aligned_share=0.0,
                dome_height=[0.0002, 0.0002],
            ),
            randomization=DomainRandomization(),
        ).validate(source="preset 'clean'")
    if name == "hard":
        return SceneGenerationConfig(
            highlights=HighlightConfig(
                cylinder_share=0.7,
                cylinder_aligned_share=0.6,
                aligned_jitter=math.radians(6.0),
                dome_height=[0.0001, 0.0004],
                cylinder_height=[0.0002, 0.0006],
            ),
            randomization=DomainRandomization(
                light_intensity=[3.0, 5.5],
                light_position_jitter=0.001,
                fill_intensity=[0.0, 0.8],
                fill_direction_jitter=math.radians(35.0),
                glossiness=[0.8, 1.0],
                body_color_jitter=0.12,
                slab_color_jitter=0.12,
                slab_texture_amplitude=[0.05, 0.3],
                slab_texture_feature_size=[0.001, 0.004],
                slab_texture_pattern=True,
                camera=ImageEffectRanges(
                    gain=[0.8, 1.2],
                    white_balance=[0.9, 1.1],
                    blur_sigma_px=[0.5, 2.5],
                    noise_sigma=[2.0, 6.0],
                ),
            ),
        ).validate(source="preset 'hard'")
    if name == "hard_phantoms":
        config = preset("hard")
        config.hard = HARD_PHANTOMS
        return config.validate(source="preset 'hard_phantoms'")
    raise ValueError(f"unknown scene preset {name!r}; expected one of {list(PRESETS)}")


HARD_PHANTOMS = HardPhantoms(
    experiment12_shapes=["disc", "ellipse", "triangle", "star", "blob", "strip"],
    experiment3_distractor_shapes=["rectangle", "ellipse", "triangle", "star", "blob", "strip"],
    near_slab_share=0.3,
    monochrome_share=0.4,
    touching_share=0.3,
    overlap_depth=[0.0, 0.0006],
    border_cut_share=0.3,
    instrument_share=0.5,
    slab_glossiness=[0.0, 0.8],
    slab_curvature=[0.0, 3.0],
    vessels=[0, 6],
    stains=[0, 3],
    working_distance_scale=[0.8, 1.25],
)
"""Every hard-phantom option on at once (the ``hard_phantoms`` preset's `hard`)."""


def hard_option_families() -> dict[str, SceneGenerationConfig]:
    """One configuration per hard-phantom option, each alone on top of the ``paper`` preset,
    at the strength `HARD_PHANTOMS` has it (always on where it is a share), plus
    ``hard_phantoms`` (all of them, on the ``hard`` preset): the families the proposals'
    box accuracy is measured on (benchmarks/scene_box_accuracy.py)."""
    h = HARD_PHANTOMS
    options = {
        "shapes": dict(
            experiment12_shapes=h.experiment12_shapes,
            experiment3_distractor_shapes=h.experiment3_distractor_shapes,
        ),
        "near_slab": dict(near_slab_share=1.0),
        "monochrome": dict(monochrome_share=1.0),
        "touching": dict(touching_share=0.6, overlap_depth=h.overlap_depth),
        "border_cut": dict(border_cut_share=1.0),
        "instrument": dict(instrument_share=1.0),
        "wet_slab": dict(slab_glossiness=[0.6, 0.9]),
        "vessels_stains": dict(vessels=[3, 6], stains=[1, 3]),
        "curved_slab": dict(slab_curvature=[2.0, 4.0]),
        "working_distance": dict(working_distance_scale=h.working_distance_scale),
    }
    families = {
        name: dataclasses.replace(SceneGenerationConfig(), hard=HardPhantoms(**fields)).validate(
            source=f"family {name!r}"
        )
        for name, fields in options.items()
    }
    families["hard_phantoms"] = preset("hard_phantoms")
    return families


# ---------------------------------------------------------------------------------- result


@dataclasses.dataclass
class GeneratedScene:
    """A generated phantom and what the expert is to do with it. YAML-able."""

    scene: PhantomScene = dataclasses.field(default_factory=PhantomScene)
    targets: list[str] = dataclasses.field(default_factory=list)
    """Names of the bodies to centre, in scene order (the expert picks the visiting order)."""
    experiment: int = 1
    seed: int = 0
    image_effects: ImageEffects = dataclasses.field(default_factory=ImageEffects)
    """The camera's image-space effects for this demonstration (apply with
    analysis/twin/image_effects.py `apply_camera_effects`)."""

    @property
    def task(self) -> str:
        """The task line of this scene's experiment (`TASKS`)."""
        return TASKS[self.experiment]

    @property
    def distractors(self) -> list[str]:
        return [b.name for b in self.scene.bodies if b.name not in self.targets]


# ------------------------------------------------------------------------------ generation


@dataclasses.dataclass
class _Spec:
    color: str
    shape: str
    target: bool
    size: list[float]
    thickness: float
    top: str = "dome"
    rise: float = 0.0
    cylinder_axis: str = "length"
    aligned: bool = False
    aligned_offset: float = 0.0
    glossiness: float = 0.95
    color_rgb: list[float | None] = None
    outline_seed: int | None = None
    border_cut: bool = False
    """Placed across the image border (`_Placer.place_border_cut`)."""
    touching: bool = False
    """Placed against a body placed before it (`_Placer.place_touching`)."""


def _body_specs(
    experiment: int, config: SceneGenerationConfig, rng, hard_rng: np.random.Generator
) -> list[_Spec]:
    """Colours, shapes, target flags and sizes, in a random order. The hard-phantom options
    (shapes, near-slab colours, monochrome scenes) draw from hard_rng, only when on."""
    hard = config.hard

    def disc_size() -> tuple[list[float], float]:
        return [_uniform(rng, config.disc_diameter)], _uniform(rng, config.thickness)

    def rectangle_size() -> tuple[list[float], float]:
        length = _uniform(rng, config.rectangle_length)
        width = _uniform(rng, config.rectangle_width)
        return [max(length, width), min(length, width)], _uniform(rng, config.thickness)

    def drawn_shape(shapes: list[str]) -> str:
        return shapes[min(int(hard_rng.uniform() * len(shapes)), len(shapes) - 1)]

    def registry_size(shape: str, length: float) -> tuple[list[float], float]:
        size = SHAPE_REGISTRY[shape].draw_size(hard_rng, length)
        return size, _uniform(rng, config.thickness)

    specs: list[_Spec] = []
    if experiment in (1, 2):
        if experiment == 1:
            n_targets, n_distractors = 1, _integers(rng, config.experiment1_distractors)
        else:
            n_targets = _integers(rng, config.experiment2_targets)
            n_distractors = _integers(rng, config.experiment2_distractors)
        shared = disc_size()
        shared_length = _uniform(hard_rng, hard.body_length) if hard.experiment12_shapes else 0
        for k in range(n_targets + n_distractors):
            size, thickness = shared if config.same_size_discs else disc_size()
            shape = "disc"
            if hard.experiment12_shapes:
                shape = drawn_shape(hard.experiment12_shapes)
                if shape != "disc":
                    length = (
                        shared_length
                        if config.same_size_discs
                        else _uniform(hard_rng, hard.body_length)
                    )
                    size = SHAPE_REGISTRY[shape].draw_size(hard_rng, length)
            color = config.target_color if k < n_targets else config.distractor_color
            specs.append(_Spec(color, shape, k < n_targets, list(size), thickness))
    elif experiment == 3:
        n_rectangles = _integers(rng, config.experiment3_rectangles)
        colors = config.experiment3_colors
        for k in range(1 + n_rectangles):
            color = colors[min(int(rng.uniform() * len(colors)), len(colors) - 1)]
            shape = "disc" if k == 0 else "rectangle"
            if k > 0 and hard.experiment3_distractor_shapes:
                shape = drawn_shape(hard.experiment3_distractor_shapes)
            if shape == "disc":
                size, thickness = disc_size()
            elif shape == "rectangle":
                size, thickness = rectangle_size()
            else:
                size, thickness = registry_size(shape, _uniform(hard_rng, hard.body_length))
            specs.append(_Spec(color, shape, k == 0, size, thickness))
        if hard.monochrome_share > 0 and hard_rng.uniform() < hard.monochrome_share:
            for spec in specs:
                spec.color = specs[0].color
    else:
        raise ValueError(
            f"generate_scene: experiment must be one of {EXPERIMENTS}, got {experiment!r}"
        )
    if hard.near_slab_share > 0:
        near = hard.near_slab_colors
        for spec in specs:
            u, v = hard_rng.uniform(size=2)
            if (experiment == 3 or not spec.target) and u < hard.near_slab_share:
                spec.color = near[min(int(v * len(near)), len(near) - 1)]
    for spec in specs:
        if SHAPE_REGISTRY[spec.shape].needs_outline_seed:
            spec.outline_seed = int(hard_rng.integers(0, _TEXTURE_SEEDS))
    order = rng.permutation(len(specs))
    return [specs[i] for i in order]


def _appearance(specs: list[_Spec], config: SceneGenerationConfig, experiment: int, rng) -> None:
    """Tops, bend axes, aligned flags, glossiness and colour jitter (fixed count of draws per
    body, so a change of one share does not reshuffle the others)."""
    hl = config.highlights
    dr = config.randomization
    cylinder_share = hl.share_for(experiment)
    for spec in specs:
        u_top, u_aligned, u_axis, u_offset = rng.uniform(size=4)
        rise_dome = _uniform(rng, hl.dome_height)
        rise_bend = _uniform(rng, hl.cylinder_height)
        spec.glossiness = _uniform(rng, dr.glossiness)
        jitter = 1.0 + dr.body_color_jitter * (2.0 * rng.uniform(size=3) - 1.0)
        if u_top < cylinder_share:
            spec.top, spec.rise = "cylinder", rise_bend
            spec.aligned = bool(u_aligned < hl.cylinder_aligned_share)
            spec.aligned_offset = float((2.0 * u_offset - 1.0) * hl.aligned_jitter)
            wide = spec.shape == "rectangle" and u_axis < hl.cylinder_axis_width_share
            spec.cylinder_axis = "width" if wide else "length"
        elif u_top < cylinder_share + hl.flat_share:
            spec.top, spec.rise = "flat", 0.0
        else:
            spec.top, spec.rise = "dome", rise_dome
        spec.rise = min(spec.rise, min(shape_half_extents(spec)))
        if dr.body_color_jitter > 0:
            base = np.asarray(COLORS[spec.color]) * jitter
            spec.color_rgb = np.clip(base, 0.0, 1.0).tolist()


def _yaw_for(spec: _Spec, position: np.ndarray, focal_xy: np.ndarray, u: float) -> float:
    """A body's yaw: uniform, or for an aligned bend, the bend axis square to the direction
    from the optical axis to the body (so that the lens light finds a normal facing it)."""
    if not spec.aligned:
        return float(u * math.pi)  # both shapes have a half-turn symmetry
    radial = position - focal_xy
    phi = math.atan2(radial[1], radial[0]) if np.linalg.norm(radial) > _ON_AXIS else u * math.pi
    axis_angle = phi + math.pi / 2 + spec.aligned_offset  # the bend axis, tangential
    # Axis "length" runs along F's x (= yaw); "width" along F's y (= yaw + pi / 2).
    return float(axis_angle if spec.cylinder_axis == "length" else axis_angle - math.pi / 2)


def _make_body(spec: _Spec, name: str, position, yaw: float) -> ForeignBody:
    return ForeignBody(
        name=name,
        shape=spec.shape,
        size=list(spec.size),
        thickness=spec.thickness,
        color=spec.color,
        color_rgb=spec.color_rgb,
        position=[float(position[0]), float(position[1])],
        yaw=float(math.remainder(yaw, 2 * math.pi)),
        glossiness=spec.glossiness,
        top=spec.top,
        dome_height=spec.rise,
        cylinder_axis=spec.cylinder_axis,
        outline_seed=spec.outline_seed,
    )


_GRID = 1.0e-4
"""m: spacing of the candidate centres the layout draws from (then jittered within a cell)."""

_RIM_SEGMENTS = 48
"""Points per rim of a body's outline (`body_outline_points_P`) that the image-bounds test
projects; chosen by hand."""

_ROUND_OFF = 1e-12
"""m: allowance for floating-point round-off in length comparisons (the last grid line of
the centre box, the gap between two candidates)."""

_MIN_SLOPE = 1e-12
"""pixels per metre: a centre shift along a world axis that moves an image coordinate by less
than this (that image axis is square to it) sets no bound on the centres."""

_ON_AXIS = 1e-6
"""m: a body closer than this to the optical axis has no radial direction; an aligned bend
is then turned at random."""


def _moved(body: ForeignBody, centre: np.ndarray) -> ForeignBody:
    """A copy of the body centred at (x, y) in P."""
    return dataclasses.replace(body, position=[float(centre[0]), float(centre[1])])


_BORDER_CUT_TOLERANCE = 0.05
"""A border-cut body's share outside the image is border_cut_depth +- this (of its extent)."""

_TOUCHING_TRIES = 20
"""Directions tried for a body laid against another before it is placed as any other."""

_BISECTION_STEPS = 30
"""Bisection steps for the distance at which two footprints reach the wanted overlap
(0.1 mm / 2^30: far below a pixel)."""


@dataclasses.dataclass
class _Placed:
    body: ForeignBody
    centre: np.ndarray
    footprint: np.ndarray
    outer: float
    """m: circumradius of the footprint (a disc: its radius)."""
    inner: float
    """m: inradius (a disc: its radius)."""


def _radii(body: ForeignBody) -> tuple[float, float]:
    return shape_radii(body)


class _Placer:
    """Draws body positions uniformly among the places that keep a body inside the image at
    home, centrable, and min_gap away from the bodies placed so far (random sequential
    placement over a fine grid of candidates, each checked exactly before it is taken)."""

    def __init__(
        self,
        *,
        camera: EndoscopeCamera,
        X_WC: np.ndarray,
        home_height: float,
        plane_height_P: float,
        margin_px: np.ndarray,
        box_low: np.ndarray,
        box_high: np.ndarray,
        min_gap: float,
        focal_xy: np.ndarray,
        half_view: np.ndarray,
        tries: int,
        K: np.ndarray | None = None,
    ):
        self.K = camera.intrinsics if K is None else np.asarray(K, dtype=float)
        self.X_WC = X_WC
        self.p_WP = np.array([0.0, 0.0, home_height])
        self.plane_height_P = plane_height_P
        self.low_px = margin_px
        self.image_px = np.array([camera.width_px, camera.height_px], dtype=float)
        self.high_px = self.image_px - margin_px
        self.min_gap = min_gap
        self.focal_xy = focal_xy
        self.half_view = half_view
        """m: half the view on the plane at home, less the image margin (x, y)."""
        self.tries = tries
        xs = np.arange(box_low[0], box_high[0] + _ROUND_OFF, _GRID)
        ys = np.arange(box_low[1], box_high[1] + _ROUND_OFF, _GRID)
        self.grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        self.box_low, self.box_high = box_low, box_high

    def _uv(self, body: ForeignBody) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixels and (N,) depths of the body's rims at home."""
        points_P = body_outline_points_P(body, self.plane_height_P, segments=_RIM_SEGMENTS)
        points_W = points_P + self.p_WP
        depth = ((points_W - self.X_WC[:3, 3]) @ self.X_WC[:3, :3])[:, 2]
        return plane_to_pixels(points_W, K=self.K, X_WC=self.X_WC), depth

    def inside(self, body: ForeignBody) -> bool:
        """The whole body (rims, perspective included) is inside the image's margins."""
        uv, _ = self._uv(body)
        return bool(np.all(uv >= self.low_px) and np.all(uv <= self.high_px))

    def centre_interval(
        self, body: ForeignBody, bounds_px: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the centres (x, y in P at home) that keep this body, turned as it
        is, inside the image (or inside bounds_px = (low, high) pixels): a shift c on the
        plane moves pixel k by f c / depth_k along the camera's axes (the optical axis is
        square to the plane at home)."""
        low_px, high_px = bounds_px if bounds_px is not None else (self.low_px, self.high_px)
        uv, depth = self._uv(dataclasses.replace(body, position=[0.0, 0.0]))
        R = self.X_WC[:3, :3]
        low, high = np.full(2, -np.inf), np.full(2, np.inf)
        for axis, f in ((0, self.K[0, 0]), (1, self.K[1, 1])):
            # d(pixel axis)/d(c_x, c_y) = f / depth * R[:2, axis] (C's axis in W's x, y).
            for j in (0, 1):
                slope = f * R[j, axis] / depth
                if np.all(np.abs(slope) < _MIN_SLOPE):
                    continue
                a = (low_px[axis] - uv[:, axis]) / slope
                b = (high_px[axis] - uv[:, axis]) / slope
                lo, hi = np.minimum(a, b), np.maximum(a, b)
                low[j], high[j] = max(low[j], lo.max()), min(high[j], hi.min())
        return low, high

    def place(
        self, spec: "_Spec", name: str, placed: list[_Placed], rng: np.random.Generator
    ) -> _Placed | None:
        """A new body clear of `placed`, or None when no candidate is left."""
        u_yaw = rng.uniform()
        probe = _make_body(
            spec, name, self.focal_xy, _yaw_for(spec, self.focal_xy, self.focal_xy, u_yaw)
        )
        outer, inner = _radii(probe)
        if spec.aligned and spec.shape != "disc":  # the turn follows the position
            probe = ForeignBody(
                shape="disc",
                size=[2 * inner],
                thickness=probe.thickness,
                top=probe.top,
                dome_height=min(probe.dome_height, inner),
            )
        low, high = self.centre_interval(probe)
        ok = np.all((self.grid >= low) & (self.grid <= high), axis=1)
        candidates = self.grid[ok]
        for other in placed:
            distance = np.linalg.norm(candidates - other.centre, axis=1)
            candidates = candidates[distance >= inner + other.inner + self.min_gap - _ROUND_OFF]
        half_cell = _GRID / 2
        for _try in range(self.tries):
            if len(candidates) == 0:
                return None
            k = min(int(rng.uniform() * len(candidates)), len(candidates) - 1)
            jitter = (2.0 * rng.uniform(size=2) - 1.0) * half_cell
            position = np.clip(candidates[k] + jitter, self.box_low, self.box_high)
            body = _make_body(spec, name, position, _yaw_for(spec, position, self.focal_xy, u_yaw))
            if self.inside(body) and self._clear(body, position, outer, placed):
                footprint = body_footprint(body)
                return _Placed(body, position, footprint, outer, inner)
            candidates = np.delete(candidates, k, axis=0)
        return None

    def place_border_cut(
        self,
        spec: "_Spec",
        name: str,
        placed: list[_Placed],
        rng: np.random.Generator,
        hard: HardPhantoms,
    ) -> _Placed | None:
        """A body across one image border (a random side) with border_cut_depth of its extent
        outside the image, clear of `placed`; None when no try succeeds."""
        yaw = float(rng.uniform() * 2 * math.pi)
        probe = _make_body(spec, name, [0.0, 0.0], yaw)
        uv, _ = self._uv(probe)
        extent = uv.max(0) - uv.min(0)
        side = min(int(rng.uniform() * 4), 3)
        axis, at_high = side // 2, side % 2 == 1
        depth = _uniform(rng, hard.border_cut_depth)
        image = self.image_px
        low, high = self.low_px.copy(), self.high_px.copy()
        tolerance = _BORDER_CUT_TOLERANCE * extent[axis]
        if at_high:  # the body's far edge at image + depth * extent
            low[axis] = image[axis] + depth * extent[axis] - extent[axis] - tolerance
            high[axis] = image[axis] + depth * extent[axis] + tolerance
        else:
            low[axis] = -depth * extent[axis] - tolerance
            high[axis] = -depth * extent[axis] + extent[axis] + tolerance
        c_low, c_high = self.centre_interval(probe, (low, high))
        if np.any(c_high < c_low):
            return None
        outer, inner = _radii(probe)
        for _try in range(self.tries):
            position = c_low + (c_high - c_low) * rng.uniform(size=2)
            body = dataclasses.replace(probe, position=[float(position[0]), float(position[1])])
            if self._clear(body, position, outer, placed):
                return _Placed(body, position, body_footprint(body), outer, inner)
        return None

    def place_touching(
        self,
        spec: "_Spec",
        name: str,
        placed: list[_Placed],
        rng: np.random.Generator,
        hard: HardPhantoms,
    ) -> _Placed | None:
        """A body against one of `placed` (random), reaching overlap_depth into it (0:
        touching), inside the image and, if a target, centrable; clear of the others. None
        when no try succeeds."""
        partner = placed[min(int(rng.uniform() * len(placed)), len(placed) - 1)]
        depth = _uniform(rng, hard.overlap_depth)
        for _try in range(_TOUCHING_TRIES):
            yaw, angle = rng.uniform(0, math.pi), rng.uniform(0, 2 * math.pi)
            direction = np.array([math.cos(angle), math.sin(angle)])
            probe = _make_body(spec, name, [0.0, 0.0], float(yaw))
            outer, inner = _radii(probe)

            low, high = 0.0, outer + partner.outer + _ROUND_OFF + 1e-4
            for _step in range(_BISECTION_STEPS):  # the gap grows with the distance
                middle = (low + high) / 2
                body = _moved(probe, partner.centre + middle * direction)
                gap = polygon_gap(body_footprint(body), partner.footprint)
                low, high = (middle, high) if gap < -depth else (low, middle)
            body = _moved(probe, partner.centre + high * direction)
            centre = np.asarray(body.position)
            centrable = np.all(centre >= self.box_low) and np.all(centre <= self.box_high)
            others = [p for p in placed if p is not partner]
            if (
                self.inside(body)
                and (centrable or not spec.target)
                and self._clear(body, centre, outer, others)
            ):
                return _Placed(body, centre, body_footprint(body), outer, inner)
        return None

    def _clear(self, body: ForeignBody, centre: np.ndarray, outer: float, placed) -> bool:
        footprint = None
        for other in placed:
            distance = float(np.linalg.norm(centre - other.centre))
            if distance >= outer + other.outer + self.min_gap:
                continue
            if body.shape == "disc" and other.body.shape == "disc":
                gap = distance - outer - other.outer  # true circles: <= the polygons' gap
            else:
                footprint = body_footprint(body) if footprint is None else footprint
                gap = polygon_gap(footprint, other.footprint)
            if gap < self.min_gap:
                return False
        return True


def generate_scene(
    experiment: int,
    seed: int,
    *,
    config: SceneGenerationConfig | None = None,
    camera: EndoscopeCamera | None = None,
    geometry: StewartGeometry | None = None,
    guard: GuardConfig | None = None,
    mounting: LensMounting | None = None,
) -> GeneratedScene:
    """A random scene of one of the paper's experiments (module docstring); the same
    (experiment, seed, config) always gives the same scene.

    config: default the ``paper`` preset (`SceneGenerationConfig()`); camera, geometry, guard:
    defaults `EndoscopeCamera()`, `StewartGeometry.sprk()`, `GuardConfig()` (they set the
    image bounds and the centrable range). `mounting`: keep the bodies in the view of this
    off-nominal lens (rolled, tilted, offset, its focal lengths; checked as a pinhole, which a
    barrel lens's image only widens) instead of the nominal one's. Raises ValueError when
    the bodies cannot be placed.
    """
    _check_experiment_and_seed(experiment, seed)
    config = (config if config is not None else SceneGenerationConfig()).validate()
    camera = (camera or EndoscopeCamera()).validate()
    geometry = geometry or StewartGeometry.sprk()
    guard = (guard or GuardConfig()).validate()
    where = f"generate_scene(experiment={experiment}, seed={seed})"

    streams = _Streams.of(experiment, seed)
    hard = config.hard
    scale = _uniform(streams.hard, hard.working_distance_scale) if _varies(hard) else 1.0
    specs = _body_specs(experiment, config, streams.specs, streams.hard)
    _appearance(specs, config, experiment, streams.appearance)
    _scale_and_flag(specs, hard, scale, streams.hard)
    placer = _placer_at_home(
        config, camera=camera, geometry=geometry, guard=guard, where=where, mounting=mounting
    )
    names = _names(specs)
    _check_room(specs, names, placer, image_margin=config.image_margin, where=where)
    placed = _lay_out(
        specs, names, placer, streams.layout, config=config, where=where, hard_rng=streams.hard
    )
    bodies = [p.body for p in placed]

    slab = _jittered_slab(config, streams.lighting)
    scene = PhantomScene(
        slab=_hard_slab(slab, hard, scale, streams.hard) if hard.slab_changes else slab,
        bodies=bodies,
        lighting=_lighting(config.randomization, streams.lighting),
        allow_overlap=True if hard.touching_share > 0 else None,
        instrument=_instrument(hard, bodies, placer, scale, streams.hard),
    )
    scene.validate(source=where)
    effects = sample_image_effects(config.randomization, streams.effects)
    targets = [b.name for b, s in zip(bodies, specs, strict=True) if s.target]
    return GeneratedScene(
        scene=scene,
        targets=targets,
        experiment=int(experiment),
        seed=int(seed),
        image_effects=effects,
    )


def _varies(hard: HardPhantoms) -> bool:
    """Whether the working distance changes (its range is not [1, 1])."""
    return list(hard.working_distance_scale) != [1.0, 1.0]


def _scale_and_flag(
    specs: list[_Spec], hard: HardPhantoms, scale: float, rng: np.random.Generator
) -> None:
    """Scales the bodies for a change of working distance (when it is not 1) and draws which
    are laid touching another (not the first) and which are cut by the border (distractors)."""
    for k, spec in enumerate(specs):
        if scale != 1.0:
            spec.size = scaled_size(spec.shape, spec.size, scale)
            spec.thickness *= scale
            spec.rise *= scale
        if hard.touching_share > 0:
            spec.touching = bool(rng.uniform() < hard.touching_share) and k > 0
        if hard.border_cut_share > 0:
            spec.border_cut = bool(rng.uniform() < hard.border_cut_share) and not spec.target


def _hard_slab(slab: Slab, hard: HardPhantoms, scale: float, rng: np.random.Generator) -> Slab:
    """The slab with the hard options drawn: glossiness (wet), bowl curvature, vessels and
    stains (their sizes, and the texture's blotches, scaled with the working distance)."""
    slab = dataclasses.replace(slab)
    slab.glossiness = _uniform(rng, hard.slab_glossiness)
    curvature = _uniform(rng, hard.slab_curvature) / scale
    slab.curvature = curvature if curvature > 0 else None
    vessels, stains = _integers(rng, hard.vessels), _integers(rng, hard.stains)
    width = _uniform(rng, hard.vessel_width) * scale
    marks_seed = int(rng.integers(0, _TEXTURE_SEEDS))
    if vessels or stains:
        template = SlabMarkings()
        slab.markings = SlabMarkings(
            vessels=vessels,
            vessel_width=width,
            stains=stains,
            stain_radius=[r * scale for r in template.stain_radius],
            spread=template.spread * scale,
            seed=marks_seed,
        )
    if slab.texture is not None and scale != 1.0:
        slab.texture = dataclasses.replace(
            slab.texture, feature_size=slab.texture.feature_size * scale
        )
    return slab


_INSTRUMENT_TIP_SPREAD = 0.7
"""The instrument's tip lies within this share of the half view from the optical axis."""


def _instrument(
    hard: HardPhantoms,
    bodies: list[ForeignBody],
    placer: "_Placer",
    scale: float,
    rng: np.random.Generator,
) -> Instrument | None:
    """An instrument shaft (with probability instrument_share): tip in the middle of the view,
    any direction, above the tallest body by the drawn clearance; None otherwise."""
    if hard.instrument_share <= 0:
        return None
    u, yaw = rng.uniform(), rng.uniform(0, 2 * math.pi)
    radius = _uniform(rng, hard.instrument_radius) * scale
    clearance = _uniform(rng, hard.instrument_clearance) * scale
    tip = placer.focal_xy + _INSTRUMENT_TIP_SPREAD * placer.half_view * rng.uniform(-1, 1, 2)
    if u >= hard.instrument_share:
        return None
    tallest = max((b.max_height for b in bodies), default=0.0)
    return Instrument(
        tip=[float(tip[0]), float(tip[1])],
        yaw=float(yaw),
        radius=radius,
        height=tallest + clearance + radius,
    )


def _check_experiment_and_seed(experiment: int, seed: int) -> None:
    """Raises ValueError unless experiment is one of EXPERIMENTS and seed an integer >= 0."""
    if experiment not in EXPERIMENTS:
        raise ValueError(
            f"generate_scene: experiment must be one of {EXPERIMENTS}, got {experiment!r}"
        )
    if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"generate_scene: seed must be an integer >= 0, got {seed!r}")


class _Streams(typing.NamedTuple):
    """A scene's random streams (module docstring), each a child of one SeedSequence of
    (experiment, seed), so that changing what one draws leaves the others alone."""

    specs: np.random.Generator
    """Body counts, colours, shapes and sizes (`_body_specs`)."""
    appearance: np.random.Generator
    """Tops, bend axes, glossiness and colour jitter (`_appearance`)."""
    layout: np.random.Generator
    """Body positions and turns (`_Placer`)."""
    lighting: np.random.Generator
    """The slab's jitter and texture, then the light (`_jittered_slab`, `_lighting`)."""
    effects: np.random.Generator
    """The camera's image effects."""
    hard: np.random.Generator
    """The hard-phantom options (`HardPhantoms`), drawn only when on (the last child, so the
    others are the same children as before it existed)."""

    @staticmethod
    def of(experiment: int, seed: int) -> "_Streams":
        children = np.random.SeedSequence([int(experiment), int(seed)]).spawn(len(_Streams._fields))
        return _Streams(*(np.random.default_rng(child) for child in children))


def _placer_at_home(
    config: SceneGenerationConfig,
    *,
    camera: EndoscopeCamera,
    geometry: StewartGeometry,
    guard: GuardConfig,
    where: str,
    mounting: LensMounting | None = None,
) -> _Placer:
    """The placer for a scene: the left image's bounds at home (with image_margin to spare),
    the centres the guard can centre, and the gap bodies keep (at least the scene's)."""
    base = PhantomScene(slab=dataclasses.replace(config.slab))  # for the plane heights and gap
    plane_height_W = base.plane_height_W_at_home(geometry)
    X_WC = camera.X_WC(plane_height_W)
    mx, my = camera.metres_per_pixel
    half_view = np.array([camera.fov_width, camera.fov_height]) / 2 - config.image_margin
    K = None
    if mounting is not None:  # the view of the lens as mounted: its box on the plane bounds it
        X_WC, K = mounting.X_WC(X_WC), mounting.K(camera.intrinsics)
        scale = camera.intrinsics[[0, 1], [0, 1]] / K[[0, 1], [0, 1]]
        half_view = np.abs(X_WC[:2, :2]) @ (half_view * scale)
    origin, axis = X_WC[:3, 3], X_WC[:3, 2]
    # where the left lens's axis meets the plane, in W (= P at home)
    focal_xy = (origin + (plane_height_W - origin[2]) / axis[2] * axis)[:2]
    box_low, box_high = _centrable_box(
        config, guard, focal_xy=focal_xy, half_view=half_view, where=where
    )
    return _Placer(
        camera=camera,
        X_WC=X_WC,
        home_height=geometry.home_height,
        plane_height_P=base.plane_height_P,
        margin_px=np.array([config.image_margin / mx, config.image_margin / my]),
        box_low=box_low,
        box_high=box_high,
        min_gap=max(config.min_gap, base.min_gap),
        focal_xy=focal_xy,
        half_view=half_view,
        tries=config.tries_per_body,
        K=K,
    )


def _centrable_box(
    config: SceneGenerationConfig,
    guard: GuardConfig,
    *,
    focal_xy: np.ndarray,
    half_view: np.ndarray,
    where: str,
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) m: the box of body centres (x, y in P at home) to draw from: centres the
    guard can bring onto the axis (pan = focal - centre inside its box, less centring_margin),
    on the slab, and in the view less image_margin (half_view; a necessary condition, the
    exact test projects the rims). Raises ValueError when that leaves nothing."""
    reach = np.asarray(guard.half_range[:2], dtype=float) - config.centring_margin
    if np.any(reach < 0):
        raise ValueError(
            f"{where}: the guard's half range {guard.half_range[:2]} leaves no room for "
            f"centring_margin = {config.centring_margin} m"
        )
    box_low = np.maximum(focal_xy - reach, -np.asarray(config.slab.size) / 2)
    box_high = np.minimum(focal_xy + reach, np.asarray(config.slab.size) / 2)
    box_low = np.maximum(box_low, focal_xy - half_view)
    box_high = np.minimum(box_high, focal_xy + half_view)
    if np.any(box_high < box_low):
        raise ValueError(f"{where}: no place in the view is both visible and centrable")
    return box_low, box_high


def _check_room(
    specs: list[_Spec], names: list[str], placer: _Placer, *, image_margin: float, where: str
) -> None:
    """Fails fast on impossible scenes: raises ValueError if a body does not fit inside the
    view on its own, or the bodies' footprints (grown by the gap) need more area than the
    view has."""
    needed = 0.0
    for spec, name in zip(specs, names, strict=True):
        if not placer.inside(_make_body(spec, name, placer.focal_xy, 0.0)):
            raise ValueError(
                f"{where}: body {name} ({spec.shape}, size {np.round(spec.size, 5).tolist()} m) "
                f"does not fit inside the view with image_margin = {image_margin} m"
            )
        grown = 2 * np.asarray(shape_half_extents(spec)) + placer.min_gap  # its box's sides
        needed += math.pi / 4 * grown[0] ** 2 if spec.shape == "disc" else float(np.prod(grown))
    available = float(np.prod(2 * placer.half_view + placer.min_gap))
    if needed > available:
        raise ValueError(
            f"{where}: {len(specs)} bodies with min_gap = {placer.min_gap} m need "
            f"{needed * 1e6:.0f} mm^2, more than the {available * 1e6:.0f} mm^2 of the view; "
            f"reduce the body sizes, counts or margins"
        )


def _lay_out(
    specs: list[_Spec],
    names: list[str],
    placer: _Placer,
    rng: np.random.Generator,
    *,
    config: SceneGenerationConfig,
    where: str,
    hard_rng: np.random.Generator,
) -> list[_Placed]:
    """The bodies placed one after the other in scene order; the whole layout starts again
    when one gets stuck, up to max_attempts times (then ValueError). A body flagged to be cut
    by the border or to touch another is placed so (from hard_rng), or as any other when that
    fails."""
    for _attempt in range(config.max_attempts):
        placed: list[_Placed] = []
        for spec, name in zip(specs, names, strict=True):
            new = None
            if spec.border_cut:
                new = placer.place_border_cut(spec, name, placed, hard_rng, config.hard)
            elif spec.touching and placed:
                new = placer.place_touching(spec, name, placed, hard_rng, config.hard)
            if new is None:
                new = placer.place(spec, name, placed, rng)
            if new is None:
                break
            placed.append(new)
        if len(placed) == len(specs):
            return placed
    raise ValueError(
        f"{where}: could not place {len(specs)} bodies ({[s.shape for s in specs]}) "
        f"inside the view with min_gap = {placer.min_gap} m and image_margin = "
        f"{config.image_margin} m in {config.max_attempts} attempts; reduce the body "
        f"sizes, counts or margins"
    )


def _names(specs: list[_Spec]) -> list[str]:
    return [f"{s.color}_{s.shape}_{i}" for i, s in enumerate(specs)]


_TEXTURE_SEEDS = 2**31 - 1
"""A drawn slab texture seed is an integer in [0, this): the non-negative int32 range, less
its largest value."""


def _jittered_slab(config: SceneGenerationConfig, rng: np.random.Generator) -> Slab:
    """A copy of the slab template with its colour jittered and, if it has a texture, the
    texture's amplitude and feature size drawn (and its seed, with slab_texture_pattern); the
    same draws either way, so the stream stays aligned."""
    dr = config.randomization
    slab = dataclasses.replace(config.slab)
    jitter = 1.0 + dr.slab_color_jitter * (2.0 * rng.uniform(size=3) - 1.0)
    amplitude = _uniform(rng, dr.slab_texture_amplitude)
    feature = _uniform(rng, dr.slab_texture_feature_size)
    texture_seed = int(rng.integers(0, _TEXTURE_SEEDS))
    slab.color_rgb = np.clip(np.asarray(config.slab.color_rgb) * jitter, 0.0, 1.0).tolist()
    if config.slab.texture is not None:
        slab.texture = dataclasses.replace(
            config.slab.texture,
            amplitude=amplitude,
            feature_size=feature,
            seed=texture_seed if dr.slab_texture_pattern else config.slab.texture.seed,
        )
    return slab


def _lighting(dr: DomainRandomization, rng: np.random.Generator) -> Lighting:
    """The drawn light, with the jitter already applied (the scene's jitter fields are 0)."""
    intensity = _uniform(rng, dr.light_intensity)
    fill = _uniform(rng, dr.fill_intensity)
    drawn = Lighting(
        intensity=intensity,
        position_jitter=dr.light_position_jitter,
        fill_intensity=fill,
        direction_jitter=dr.fill_direction_jitter,
    ).jittered(rng)
    return dataclasses.replace(drawn, position_jitter=0.0, direction_jitter=0.0)
