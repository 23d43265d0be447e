"""Every range of scene / demonstration seeds the project uses, in one registry, so that no
seed used to calibrate or design anything is reported as a result.

A seed is the scene generator's (and the scripted expert's) seed of a demonstration; with
the experiment number it decides the scene (analysis/twin/scene_generators.py). Ranges are
half-open [start, stop) and hold for every experiment unless said.

*Design* ranges were looked at while choosing a number: calibrating a preset, tuning the
proposals or the expert, or reading figures during development. Which seeds exactly were
used is not recorded for every step (the `paper` preset's bend shares were fitted on a
dataset whose seeds were not written down; benchmarks/scene_box_accuracy.py defaults to seeds
0-39 and the fitted figures were measured on 100-139; the improved proposals were tuned on that
dataset and on 100-139 and validated on 500-539, the `hard` preset's figures on 700-719;
benchmarks/record.py records 900-999; the reproduction's datasets were 0-55 and its new-scenes
block 100000-100019; `autocam --evaluate` used 200000 on), so the *whole* old range, seeds
0 to 299 999, is declared design, and results are reported on fresh seeds only.

*Report* ranges are fresh: nothing was tuned on them. `check_reportable` refuses seeds in a
design range; the reproduction and `autocam --evaluate` take their seeds from here.
"""

import dataclasses

USES = ("design", "report")


@dataclasses.dataclass(frozen=True)
class SeedRange:
    name: str
    start: int
    stop: int
    use: str
    """"design" (calibrated or designed on: never reported) or "report"."""
    what: str

    def __post_init__(self):
        if self.use not in USES or not 0 <= self.start < self.stop:
            raise ValueError(f"bad seed range {self}")

    def __contains__(self, seed: int) -> bool:
        return self.start <= int(seed) < self.stop

    def seeds(self, count: int, *, offset: int = 0) -> list[int]:
        """The first `count` seeds of the range after `offset`."""
        if offset < 0 or self.start + offset + count > self.stop:
            raise ValueError(f"{count} seeds from offset {offset} do not fit in {self.name}")
        return list(range(self.start + offset, self.start + offset + count))


DESIGN_RANGES = (
    SeedRange(
        "old-range",
        0,
        300_000,
        "design",
        "every seed used before the registry: the paper preset's calibration (seeds not "
        "recorded; 0-39 and 100-139 likely), the improved proposals' tuning (100-139) and "
        "validation (500-539, hard preset 700-719), benchmarks (900-999), the old "
        "reproduction (0-55, new scenes 100000-100019), old autocam evaluations (200000 on)",
    ),
    SeedRange(
        "expert-presets",
        1000,
        1040,
        "design",
        "the person-like expert presets' drift, re-centring and glance values were chosen "
        "looking at their label noise on these seeds (experiments 1-3; label_noise.py)",
    ),
    SeedRange(
        "hard-proposals",
        1000,
        1010,
        "design",
        "the improved proposals' changes for the hard phantoms (non-convex, touching, "
        "border-cut, occluded bodies, chroma texture) were designed and tuned on these seeds "
        "of every family of hard_option_families (analysis/twin/scene_generators.py); so were "
        "the later ones (faint near-slab bodies, joins across a cutting highlight, thin parts "
        "kept unless vessel-thin, no dark highlights; on shapes, near_slab, touching, "
        "instrument, hard_phantoms, vessels_stains, wet_slab)",
    ),
)

REPORT_RANGES = {
    r.name: r
    for r in (
        SeedRange(
            "protocol",
            1_000_000,
            2_000_000,
            "report",
            "dwellcam reproduce: the datasets the protocol splits into training and test",
        ),
        SeedRange(
            "held-out",
            2_000_000,
            3_000_000,
            "report",
            "dwellcam reproduce: the held-out block (new scenes of the task, camera effects on)",
        ),
        SeedRange("autocam", 3_000_000, 4_000_000, "report", "dwellcam autocam --evaluate"),
        SeedRange(
            "proposals",
            5_000_000,
            6_000_000,
            "report",
            "the proposals' box accuracy (benchmarks/scene_box_accuracy.py)",
        ),
        SeedRange(
            "camera-learning",
            6_000_000,
            7_000_000,
            "report",
            "learning through the off-nominal camera against the nominal one (README "
            '"Calibrating the camera"): training demonstrations from the start, test after',
        ),
        SeedRange(
            "label-noise",
            4_000_000,
            5_000_000,
            "report",
            "the expert presets' label noise figures (label_noise.py)",
        ),
    )
}


def design_range_of(seed: int) -> SeedRange | None:
    """The first design range holding a seed, if any."""
    return next((r for r in DESIGN_RANGES if seed in r), None)


def check_reportable(seeds, *, what: str) -> None:
    """Raises ValueError if any seed lies in a design range."""
    for seed in seeds:
        bad = design_range_of(seed)
        if bad is not None:
            raise ValueError(
                f"{what}: seed {seed} lies in the design range {bad.name!r} "
                f"[{bad.start}, {bad.stop}): {bad.what}; report on fresh seeds "
                f"(analysis/learning/seed_ranges.py REPORT_RANGES)"
            )
