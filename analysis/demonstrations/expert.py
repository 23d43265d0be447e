"""The scripted expert: a simulated surgeon who centres the camera on the targets of a
generated scene with the master and the camera pedal, as the paper's demonstrators did.

`plan_demonstration` turns a `GeneratedScene` into an `ExpertPlan`: an `MtmScript` (master
tip poses and the camera pedal, sampled at 100 Hz like the dVRK's stream) and annotations
(`PlannedSegment`: dwell, glance, reach, reclutch). Behaviour, with every number in
`ExpertConfig`:

- a reaction delay at the start (pedal released, hand resting near the middle of its range);
- reaches as minimum-jerk hand strokes (Flash and Hogan's profile 10 s^3 - 15 s^4 + 6 s^5):
  a primary movement that under- or overshoots the target along the way and errs sideways,
  then one or more corrective sub-movements, the last of which ends exactly on the target;
- physiological tremor on the hand (8-12 Hz, 0.1-0.3 mm; the platform jitters by the clutch
  scale times that, tens of microns, below the scoring's 0.2 mm dwell stillness radius);
- re-clutching: when a stroke would take the hand out of its comfortable range, the expert
  releases the pedal, brings the hand back toward the middle, presses again and goes on (a
  long reach is split into several strokes); during a dwell or glance, when the pedal is
  released anyway, the hand is repositioned for the next stroke then;
- a dwell of `dwell_time` (>= the paper's k = 5 s) on each target, counted from when the
  platform has settled (`settle_time` after the last sub-movement: the servos lag with
  tau = 0.2 s), with the pedal released or held still;
- brief glances (< k) at some distractors (`glance_probability`), inserted into the tour
  where they cost the least detour;
- the targets in nearest-neighbour order from the current view (or random order).

That is the `ideal` preset (`expert_preset`): it guarantees that the dwell filter finds exactly
the dwells on targets, and it ends exactly on each target, so its labels are clean. The
person-like presets `expert` and `novice` (`strict_timing` off) add what a person does
(sources of each value in `expert_preset`): dwells drawn from a log-normal distribution that
sometimes falls under k (the dwell is then lost to the filter), longer exploratory dwells on
distractors that sometimes exceed k (the filter takes them for dwells), a centring error of
tenths of a millimetre on every target, a slow drift of the hand while the pedal is held
during a dwell, a re-centring correction in the middle of some dwells (which can split a
dwell into two spells shorter than k), and an occasional wrong first choice (a distractor
held like a target first). All of these draw from the plan's stream only when enabled, so the
ideal plans are unchanged.

Mapping (analysis/control/clutch.py): while the pedal is held, the platform offset changes by
``scale R_SwMw d`` for a hand displacement d (x, y in Mw); with the paper's 180 deg about z,
platform dx = -scale * hand dx. The pan that centres a body at (x, y) in P is offsets
``(f_x - x, f_y - y)``, f the point where the left lens's optical axis meets the plane at
home (the world origin for the default camera), so the hand must travel
``R_SwMw^-1 (pan - current pan) / scale`` while engaged. The hand's orientation is held
constant, so the clutch's press-frame composition reduces to exactly this map.

Speed: strokes are timed so that the commanded platform speed (stroke plus tremor) stays
under `max_speed_fraction` of the guard's limit; the guard then never rewrites the command
and the plan is what the platform does (up to the servo lag). Every platform waypoint is
kept `guard_margin` inside the guard's box.

`predict_platform` replays a script through the real clutch and guard logic and a
first-order servo-lag model (fast, pure numpy) for planning checks and quick tests; the
acceptance test runs the teleop Diagram itself.
"""

import dataclasses
import math

import numpy as np

from dwellcam.analysis.camera.camera_model import EndoscopeCamera
from dwellcam.analysis.camera.lens import LensMounting
from dwellcam.analysis.common.config import Config, fail, setting
from dwellcam.analysis.common.draws import integers as _integers
from dwellcam.analysis.common.draws import uniform as _uniform
from dwellcam.analysis.control.clutch import ClutchConfig, PackedClutch
from dwellcam.analysis.control.guard import GuardConfig, WorkspaceGuardLogic
from dwellcam.analysis.control.minimum_jerk import MINIMUM_JERK_PEAK_SPEED, minimum_jerk
from dwellcam.analysis.demonstrations.mtm_script import MtmScript
from dwellcam.analysis.platform.kinematics import StewartGeometry, rpy_to_rotation
from dwellcam.analysis.twin.scene_generators import GeneratedScene

SEGMENT_KINDS = ("dwell", "glance", "reach", "reclutch")
VISITING_ORDERS = ("nearest", "random")


@dataclasses.dataclass
class ExpertConfig(Config):
    """The scripted expert's behaviour (SI units; ranges [low, high] are drawn uniformly)."""

    min_dwell: float = setting(5.0, low=0, high=600, unit="s")
    """s: the paper's k; dwells last at least this, glances and every other still spell
    less (`max_still_time`)."""
    dwell_time: list[float] = setting([5.5, 9.0], length=2, ordered=True, low=0, high=600, unit="s")
    """s: hold on a target, counted from when the platform has settled (>= min_dwell)."""
    settle_time: float = setting(1.0, low=0, high=10, unit="s")
    """s: after the last sub-movement, before a dwell or glance counts (5 servo tau)."""
    release_during_dwell: float = setting(0.7, low=0, high=1)
    """Probability that the expert lifts the foot off the pedal while dwelling (else the
    hand is held still, with tremor, on the engaged pedal)."""
    glance_probability: float = setting(0.3, low=0, high=1)
    """Probability that a distractor gets a glance."""
    glance_time: list[float] = setting(
        [1.0, 2.5], length=2, ordered=True, low=0, high=600, unit="s"
    )
    """s: hold on a glanced distractor, counted from settling."""
    glance_corrections: list[int] = setting([0, 1], length=2, ordered=True, low=0, high=5)
    """Count of corrective sub-movements of a glance (it need not end exactly centred)."""
    max_still_time: float = setting(4.5, low=0, high=600, unit="s")
    """s: no still spell outside a dwell (reaction, glance, re-clutch) may reach this;
    must be < min_dwell so that the dwell filter never takes a glance for a dwell."""
    reaction_delay: list[float] = setting(
        [0.4, 1.2], length=2, ordered=True, low=0, high=60, unit="s"
    )
    """s: from the start until the first pedal press."""
    pedal_lead: list[float] = setting([0.15, 0.35], length=2, ordered=True, low=0, high=5, unit="s")
    """s: the pedal goes down this long before a stroke starts."""
    pedal_lag: list[float] = setting([0.15, 0.4], length=2, ordered=True, low=0, high=5, unit="s")
    """s: the pedal comes up this long after the hand stops."""
    visiting_order: str = setting("nearest", choices=VISITING_ORDERS)
    """"nearest": nearest-neighbour tour from the current view; "random"."""
    mean_speed: list[float] = setting(
        [0.008, 0.018], length=2, ordered=True, low=1e-6, high=10, unit="m/s"
    )
    """m/s of the platform: average speed of a primary stroke."""
    min_stroke_time: float = setting(0.35, low=0.01, high=60, unit="s")
    """s: shortest stroke."""
    max_speed_fraction: float = setting(0.8, low=0.01, high=1)
    """Strokes plus tremor keep the commanded platform speed under this share of the guard's
    speed limit."""
    primary_gain: list[float] = setting([0.85, 1.12], length=2, ordered=True, low=0, high=3)
    """Primary movement length / needed length (< 1 undershoot, > 1 overshoot)."""
    primary_lateral: float = setting(0.05, low=0, high=1)
    """Sideways error of a primary movement, standard deviation as a share of its length."""
    primary_error_floor: float = setting(0.0003, low=0, high=0.01, unit="m")
    """m (platform): standard deviation of an extra error of every primary movement, so that
    short reaches need correcting too."""
    corrections: list[int] = setting([1, 2], length=2, ordered=True, low=1, high=10)
    """Count of corrective sub-movements of a reach to a target (>= 1; the last is exact)."""
    correction_residual: list[float] = setting([0.15, 0.4], length=2, ordered=True, low=0, high=1)
    """An intermediate correction leaves this share of the error (turned by up to 30 deg)."""
    correction_time: list[float] = setting(
        [0.3, 0.55], length=2, ordered=True, low=0.01, high=10, unit="s"
    )
    """s: duration of a corrective sub-movement."""
    correction_pause: list[float] = setting(
        [0.05, 0.25], length=2, ordered=True, low=0, high=10, unit="s"
    )
    """s: the hand's pause before a corrective sub-movement."""
    tremor_frequency: list[float] = setting(
        [8.0, 12.0], length=2, ordered=True, low=0, high=50, unit="Hz"
    )
    """Hz: physiological tremor, one frequency per demonstration (+-5 % wander)."""
    tremor_amplitude: list[float] = setting(
        [0.0001, 0.0003], length=2, ordered=True, low=0, high=0.005, unit="m"
    )
    """m at the hand: per-axis amplitude, one per demonstration."""
    comfortable_half_range: list[float] = setting([0.04, 0.04], length=2, above=0, unit="m")
    """m: the hand stays within centre +- this in x and y (tremor included)."""
    hand_centre: list[float] = setting([0.0, 0.0, 0.0], length=3, unit="m")
    """m: the middle of the comfortable range in Mw (x, y, z)."""
    hand_rpy: list[float] = setting([0.0, 0.0, 0.0], length=3, unit="rad")
    """rad: the hand's (constant) orientation in Mw."""
    start_spread: float = setting(0.01, low=0, high=1, unit="m")
    """m: the hand starts up to this far from the centre in x and y."""
    reclutch_time: list[float] = setting(
        [0.45, 0.8], length=2, ordered=True, low=0.01, high=10, unit="s"
    )
    """s: the hand's movement back while the pedal is released."""
    reclutch_return: list[float] = setting([0.3, 0.6], length=2, ordered=True, low=0, high=1)
    """Where a re-clutch takes the hand: centre - u * (the next stroke), u drawn from this
    (0.5 centres the stroke on the middle), clipped so the stroke fits."""
    guard_margin: float = setting(0.0005, low=0, high=0.1, unit="m")
    """m: platform waypoints stay this far inside the guard's box."""
    final_hold: float = setting(0.5, low=0, high=60, unit="s")
    """s: the script goes on this long after the last dwell."""
    sample_period: float = setting(0.01, low=1e-4, high=1, unit="s")
    """s: script sample period (the dVRK streams at 100 Hz)."""
    # ------------------------------------------------ person-like behaviour (off: the ideal)
    strict_timing: bool = True
    """The ideal's guarantees are checked: dwells >= min_dwell, every other still spell
    < max_still_time < min_dwell. The person-like presets turn this off."""
    dwell_median: float = setting(0.0, low=0, high=600, unit="s")
    """s: 0: a dwell is uniform in `dwell_time`; > 0: log-normal with this median and
    `dwell_log_sigma`, clipped to `dwell_time`."""
    dwell_log_sigma: float = setting(0.0, low=0, high=3)
    """Standard deviation of the log of a dwell's length (about its coefficient of variation)."""
    glance_median: float = setting(0.0, low=0, high=600, unit="s")
    """s: as `dwell_median`, for the exploratory dwells on distractors (`glance_time`)."""
    glance_log_sigma: float = setting(0.0, low=0, high=3)
    centring_error: float = setting(0.0, low=0, high=0.01, unit="m")
    """m (platform, per axis): standard deviation of where the last correction of a reach to
    a target (and a re-centring) ends around the pan that centres it (0: exactly on it)."""
    drift_speed: list[float] = setting([0.0, 0.0], length=2, ordered=True, low=0, high=0.01,
                                       unit="m/s")  # fmt: skip
    """m/s (platform): the hand's slow drift while the pedal is held during a dwell, one
    speed and direction per dwell."""
    recentre_probability: float = setting(0.0, low=0, high=1)
    """Probability that a dwell on a target is interrupted by a re-centring correction (at
    35-75 % of its length), which ends with a new centring error."""
    wrong_first_probability: float = setting(0.0, low=0, high=1)
    """Probability that the first body visited is a distractor, held like a target for
    `wrong_first_hold` of a dwell's drawn length, then left for the targets."""
    wrong_first_hold: list[float] = setting([0.4, 1.0], length=2, ordered=True, low=0, high=1)
    """Share of a dwell's drawn length that a wrong first choice is held."""

    def cross_check(self, source: str) -> None:
        super().cross_check(source)
        if self.strict_timing and (self.dwell_median > 0 or self.glance_median > 0):
            fail(source, "strict_timing", "False with log-normal dwells or glances",
                 self.strict_timing)  # fmt: skip
        if self.strict_timing:
            self._check_strict_timing(source)
        # The start (reaction, maybe a first hand placement) must not look like a dwell.
        if self.reaction_delay[1] + self.reclutch_time[1] + self.pedal_lead[1] >= (
            self.max_still_time
        ):
            fail(
                source,
                "reaction_delay",
                "short enough that its high end + reclutch_time + pedal_lead (highs) < "
                "max_still_time",
                self.reaction_delay,
            )
        # A re-clutch inside the shortest glance must fit before the glance ends.
        longest_reclutch = self.pedal_lag[1] + self.reclutch_time[1] + self.pedal_lead[1]
        if longest_reclutch > self.max_still_time - self.settle_time:
            fail(
                source,
                "reclutch_time",
                "short enough that pedal_lag + reclutch_time + pedal_lead (highs) + "
                "settle_time < max_still_time",
                self.reclutch_time,
            )
        if not all(v > 4 * self.tremor_amplitude[1] for v in self.comfortable_half_range):
            fail(
                source,
                "comfortable_half_range",
                "2 lengths (m) larger than 4 x the tremor amplitude",
                self.comfortable_half_range,
            )
        if self.start_spread > min(self.comfortable_half_range) - 2 * self.tremor_amplitude[1]:
            fail(source, "start_spread", "inside the comfortable range", self.start_spread)

    def _check_strict_timing(self, source: str) -> None:
        if self.dwell_time[0] < self.min_dwell:
            fail(source, "dwell_time", f"a range starting at >= min_dwell = {self.min_dwell}",
                 self.dwell_time)  # fmt: skip
        if self.max_still_time >= self.min_dwell:
            fail(source, "max_still_time", f"< min_dwell = {self.min_dwell}", self.max_still_time)
        if self.settle_time + self.glance_time[1] >= self.max_still_time:
            fail(
                source,
                "glance_time",
                f"a range whose high end + settle_time ({self.settle_time}) is below "
                f"max_still_time ({self.max_still_time})",
                self.glance_time,
            )


EXPERT_PRESETS = ("ideal", "expert", "novice")


def expert_preset(name: str) -> ExpertConfig:
    """A named, validated `ExpertConfig`: ``ideal`` (the defaults: clean labels by
    construction), ``expert`` and ``novice`` (person-like; the novice worse in every respect).

    Where the person-like values come from (a value marked *guess* has no measured source;
    a range of the platform is the hand's times the clutch scale 0.2):

    - dwell length, log-normal: interval timing in humans is scalar, its standard deviation a
      roughly constant share of the interval (Gibbon's scalar expectancy theory; Rakitin et
      al. 1998, J Exp Psychol Anim Behav Process 24:15, peak-interval timing of 8-21 s), and
      that share (the coefficient of variation) falls slowly with the interval, to about 0.1-0.3
      for intervals of seconds (Lewis & Miall 2009, Phil Trans R Soc B 364:1897). Hence log
      sigma 0.2 (expert) and 0.35 (novice, less practised). The median 6.5 s for an
      instruction "hold at least k = 5 s": *guess*; with it 9 % (expert) and 23 % (novice)
      of the dwells fall under k.
    - exploration: novices cover 1.7 times the space with the laparoscope and take 3 times as
      long on a camera-navigation task (Lindstrom Haughey et al. 2025, Surg Endosc,
      "Quantitative assessment of laparoscopic camera navigation skill": 205 vs 121 cm^2,
      497 vs 163 s), so the novice looks at distractors more often (0.7 vs 0.4) and longer
      (median 2.0 vs 1.5 s); the ideal's 0.3 and the log sigmas 0.5 / 0.6 are *guesses*.
      The platform is still for longer than the hold (the servos settle before it, the
      pedal and a re-clutch come after it): about 1-1.5 s more, so 15-25 % of the
      exploratory dwells reach k and the filter takes them for dwells (`label_noise`).
    - centring error: Fitts' law's effective target width is 4.133 standard deviations of the
      end points (MacKenzie 1992; ISO 9241-9), so a person who accepts a body as centred when
      its middle is within a tolerance W ends with a standard deviation of about W / 4.133.
      W = a body's radius (1.5-2.2 mm) for the expert gives 0.4 mm, W = its diameter for the
      novice 0.8 mm (the tolerance each accepts: *guess*; a line-bisection error of a few
      tenths of a degree at the eye, McCourt's tachistoscopic bisection data, is of the same
      order at an endoscope monitor's viewing distance).
    - drift: without visual feedback of the hand, limb position drifts by centimetres over a
      minute of movement (Brown et al. 2003; Smeets et al. 2006, PNAS 103:18781); here the
      camera image shows the drift, so it is much slower: 0.1-0.3 mm/s at the hand (expert),
      0.2-0.6 mm/s (novice), i.e. 0.02-0.06 and 0.04-0.12 mm/s of the platform (*guess*
      within that bound); the dwell filter's 0.4 mm diameter is left after 7-20 s of the
      expert's drift, 3.3-10 s of the novice's. (Twice these speeds made 60-80 % of the
      novice's labels rank a distractor first: a preset no one could learn from.)
    - re-centring (0.15 / 0.3 of the dwells; it splits a dwell, and the two spells are often
      both shorter than k), wrong first choice (0.05 / 0.1), pedal released
      during a dwell (0.6 / 0.5, the ideal's 0.7): *guesses*; experts make fewer corrections
      and idle less (Lindstrom Haughey et al. 2025: idle time and jerk separate the groups).
    - the novice's primary movements err more (gain 0.75-1.25, 1-3 corrections): *guess*, in
      the direction of the path-length and smoothness differences between experts and
      novices in laparoscopic tasks (e.g. Chmarra et al. 2007, Surg Endosc, TrEndo).
    """
    if name not in EXPERT_PRESETS:
        raise ValueError(f"unknown expert preset {name!r}; expected one of {list(EXPERT_PRESETS)}")
    if name == "ideal":
        return ExpertConfig().validate(source="expert preset 'ideal'")
    person = dict(
        strict_timing=False,
        dwell_time=[1.5, 20.0],
        glance_time=[0.5, 12.0],
    )
    if name == "expert":
        config = ExpertConfig(
            **person,
            dwell_median=6.5,
            dwell_log_sigma=0.2,
            glance_probability=0.4,
            glance_median=1.5,
            glance_log_sigma=0.5,
            centring_error=0.0004,
            drift_speed=[0.00002, 0.00006],
            recentre_probability=0.15,
            wrong_first_probability=0.05,
            release_during_dwell=0.6,
        )
    else:
        config = ExpertConfig(
            **person,
            dwell_median=6.5,
            dwell_log_sigma=0.35,
            glance_probability=0.7,
            glance_median=2.0,
            glance_log_sigma=0.6,
            centring_error=0.0008,
            drift_speed=[0.00004, 0.00012],
            recentre_probability=0.3,
            wrong_first_probability=0.1,
            release_during_dwell=0.5,
            primary_gain=[0.75, 1.25],
            corrections=[1, 3],
        )
    return config.validate(source=f"expert preset {name!r}")


@dataclasses.dataclass
class PlannedSegment:
    """One annotated interval of a plan.

    - reach: from the first stroke toward a body until the last sub-movement ends;
    - dwell / glance: from when the platform has settled on the body until the next stroke
      starts (the last dwell: until the script ends);
    - reclutch: pedal released to pedal pressed again (body None); may lie inside a reach,
      a dwell or a glance.
    """

    kind: str = "dwell"
    body: str | None = None
    t_start: float = 0.0
    t_end: float = 0.0

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start


@dataclasses.dataclass
class ExpertPlan:
    """A planned demonstration: what the scripted master plays and what it means."""

    script: MtmScript = dataclasses.field(default_factory=MtmScript)
    segments: list[PlannedSegment] = dataclasses.field(default_factory=list)
    tour: list[str] = dataclasses.field(default_factory=list)
    """Bodies in the order they are visited (targets and glanced distractors)."""
    targets: list[str] = dataclasses.field(default_factory=list)
    wrong_first: str | None = None
    """The distractor visited first by mistake (person-like presets), if any; its hold is
    annotated as a glance."""
    pans: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    """Body name -> the platform offsets (x, y, m) that centre it."""
    seed: int = 0
    reaction_delay: float = 0.0
    tremor_frequency: float = 0.0
    tremor_amplitude: float = 0.0

    @property
    def duration(self) -> float:
        return self.script.duration

    def of_kind(self, kind: str) -> list[PlannedSegment]:
        if kind not in SEGMENT_KINDS:
            raise ValueError(f"segment kind must be one of {SEGMENT_KINDS}, got {kind!r}")
        return [s for s in self.segments if s.kind == kind]

    @property
    def dwells(self) -> list[PlannedSegment]:
        return self.of_kind("dwell")

    @property
    def glances(self) -> list[PlannedSegment]:
        return self.of_kind("glance")

    @property
    def reclutches(self) -> list[PlannedSegment]:
        return self.of_kind("reclutch")


# ----------------------------------------------------------------------------- constants
# The expert's fixed numbers that are not ExpertConfig fields; chosen by hand unless said
# otherwise (the code records no other origin).

_TREMOR_WANDER = 0.05
"""Relative wander of the tremor frequency (+-5 %)."""

_TREMOR_WANDER_HZ = 0.3
"""Hz: how fast the tremor frequency wanders (it is modulated sinusoidally at this rate)."""

_HAND_RANGE_SLACK = 1e-5
"""m: the hand's base path keeps this much inside the comfortable range, beyond the room it
leaves for the tremor."""

_CENTRED_RETURN = 0.5
"""The re-clutch return (`reclutch_return`'s u) that centres the coming stroke on the middle
of the range: what `should_reclutch` compares against."""

_RECLUTCH_WORTH = 0.6
"""A re-clutch is made when, without it, the hand could go less than this share of the way
a (centred) re-clutch allows (that is, a re-clutch lets it go 1 / 0.6 times as far), or when
the re-clutch lets it go the whole way."""

_MAX_STROKES = 100
"""Strokes one engaged movement (`pan_to`) may take before planning gives up: a bug, since a
pan needs a few."""

_EDGE_BACKOFF = 1e-6
"""Share of a stroke cut at the edge of the comfortable range by which it stops short of the
edge, so that the hand stays strictly inside."""

_MIN_EDGE_STROKE = 1e-7
"""m at the hand: a stroke shorter than this at the edge of the range is not made; the hand
re-clutches instead."""

_CORRECTION_MAX_TURN = math.radians(30.0)
"""rad: an intermediate correction leaves its share of the error turned by up to this much
(uniform in +-30 deg)."""

_RELEASE_DURING_GLANCE = 0.5
"""Probability that the expert lifts the foot off the pedal while glancing at a distractor
(`ExpertConfig.release_during_dwell` is the same for a dwell)."""

_ON_SAMPLE = 1e-9
"""Periods (script samples, control steps): a time within this of a sample instant counts as
on it (floating-point round-off of time / period)."""

_ROUND_OFF = 1e-12
"""m (hand or platform): allowance for floating-point round-off in length comparisons (in the
range or the guard's box, a stroke done, a tour's cost)."""

_STILL = 1e-15
"""m at the hand: a stroke component smaller than this does not move the hand along that axis
(it cannot take the hand out of the range)."""

_ABOUT_Z = 1e-9
"""The clutch's T_sw,mw counts as a rotation about z when its last row is within this of
(0, 0, 1) (round-off of a rotation built from degrees)."""

_STROKE_SHARE_ROUND_OFF = 1e-9
"""Shares of a stroke: a re-clutch must let the hand go at least this much further to count
as letting it go further (floating-point round-off)."""


# ----------------------------------------------------------------------------- planning


@dataclasses.dataclass
class _Stroke:
    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray


class _Planner:
    """Builds the hand path (strokes), the pedal events and the segments in time order.

    Invariants: `t` is the time the hand is next free; `hand` its (base, tremor-free) x, y;
    `pan` the platform offsets the clutch commands (tremor frozen at pedal events included);
    `pressed` the pedal.
    """

    def __init__(self, *, config: ExpertConfig, rng, clutch: ClutchConfig, guard: GuardConfig):
        self.c = config
        self.rng = rng
        R = clutch.R_SwMw
        if not np.allclose(R[2], [0.0, 0.0, 1.0], atol=_ABOUT_Z) or not {"x", "y"} <= set(
            clutch.enabled
        ):
            raise ValueError(
                "plan_demonstration needs a clutch that pans x and y with T_sw_mw a rotation "
                f"about z; got R_SwMw_rpy_deg = {clutch.R_SwMw_rpy_deg}, enabled = "
                f"{clutch.enabled}"
            )
        self.to_platform = clutch.scale * R[:2, :2]
        """(2, 2): platform offset change per hand displacement while engaged."""
        self.to_hand = np.linalg.inv(self.to_platform)
        self.centre = np.asarray(config.hand_centre[:2], dtype=float)
        self.tremor_amplitude = _uniform(rng, config.tremor_amplitude)
        self.tremor_frequency = _uniform(rng, config.tremor_frequency)
        self.tremor_phases = rng.uniform(0, 2 * math.pi, size=3)
        self.tremor_wander_phase = float(rng.uniform(0, 2 * math.pi))
        # The base path leaves room for the tremor on top of it, and for the compensation
        # of the tremor frozen by pedal events (see `pan`), up to one more amplitude.
        self.half = (
            np.asarray(config.comfortable_half_range)
            - 2 * self.tremor_amplitude
            - _HAND_RANGE_SLACK
        )
        self.guard_high = np.asarray(guard.half_range[:2], dtype=float) - config.guard_margin
        # Peak platform speed of the tremor: 2 pi f A per axis (f at its highest), x and y
        # together at most sqrt(2) times that.
        tremor_speed = (
            clutch.scale
            * 2
            * math.pi
            * self.tremor_frequency
            * (1 + _TREMOR_WANDER)
            * self.tremor_amplitude
            * math.sqrt(2.0)
        )
        self.max_platform_speed = config.max_speed_fraction * guard.max_speed - tremor_speed
        if self.max_platform_speed <= 0:
            raise ValueError(
                f"the tremor alone ({tremor_speed:.4f} m/s on the platform) exceeds "
                f"max_speed_fraction x the guard's speed limit ({guard.max_speed} m/s)"
            )
        start = self.centre + (2 * rng.uniform(size=2) - 1) * config.start_spread
        self.hand = np.clip(start, self.centre - self.half, self.centre + self.half)
        self.hand0 = self.hand.copy()
        self.t = 0.0
        self.pan = np.zeros(2)
        """The platform's offsets as the clutch commands them: while released, the value
        frozen at the release; while engaged, the middle the tremor oscillates about."""
        self.pressed = False
        self.strokes: list[_Stroke] = []
        self.pedal_events: list[tuple[float, bool]] = []
        self.segments: list[PlannedSegment] = []
        self._open_reclutch: PlannedSegment | None = None

    # ------------------------------------------------------------- pedal and hand primitives
    def on_grid(self, time: float) -> float:
        """The first script sample at or after a time (pedal events happen on samples)."""
        dt = self.c.sample_period
        return math.ceil(time / dt - _ON_SAMPLE) * dt

    def tremor(self, t) -> np.ndarray:
        """(..., 3) m: the hand's tremor at times t (frequency wandering by +-5 %)."""
        t = np.asarray(t, dtype=float)
        w = 2 * math.pi * _TREMOR_WANDER_HZ
        p = self.tremor_wander_phase
        phase = (
            2
            * math.pi
            * self.tremor_frequency
            * (t + _TREMOR_WANDER / w * (np.sin(w * t + p) - math.sin(p)))
        )
        return self.tremor_amplitude * np.sin(phase[..., None] + self.tremor_phases)

    def press(self, at: float) -> None:
        """Pedal down at a time (on the sample grid). The clutch takes the hand's pose then
        as its reference, tremor included: the platform's middle moves by -tremor."""
        at = self.on_grid(at)
        if not self.pressed:
            self.pedal_events.append((at, True))
            self.pressed = True
            self.pan = self.pan - self.to_platform @ self.tremor(at)[:2]
            if self._open_reclutch is not None:
                self._open_reclutch.t_end = at
                self._open_reclutch = None

    def release(self) -> None:
        if self.pressed:
            self.t = self.on_grid(self.t + _uniform(self.rng, self.c.pedal_lag))
            self.pedal_events.append((self.t, False))
            self.pressed = False
            self.pan = self.pan + self.to_platform @ self.tremor(self.t)[:2]  # frozen

    def move_hand(self, target: np.ndarray, duration: float) -> None:
        self.strokes.append(_Stroke(self.t, self.t + duration, self.hand.copy(), target.copy()))
        if self.pressed:
            self.pan = self.pan + self.to_platform @ (target - self.hand)
        self.t += duration
        self.hand = target.copy()

    # ------------------------------------------------------- the comfortable box and re-clutching
    def inside(self, hand: np.ndarray) -> bool:
        return bool(np.all(np.abs(hand - self.centre) <= self.half + _ROUND_OFF))

    def max_fraction(self, hand: np.ndarray, d: np.ndarray) -> float:
        """Largest s in [0, 1] with hand + s d inside the box (hand inside)."""
        s = 1.0
        for i in range(2):
            if d[i] > _STILL:
                s = min(s, (self.centre[i] + self.half[i] - hand[i]) / d[i])
            elif d[i] < -_STILL:
                s = min(s, (self.centre[i] - self.half[i] - hand[i]) / d[i])
        return max(0.0, s)

    def reclutch_start(self, d: np.ndarray, u: float) -> np.ndarray:
        """Where a re-clutch puts the hand for a coming stroke d: centre - u d, clipped so
        that the stroke fits; along an axis where it cannot, at the back edge."""
        start = self.centre - u * d
        low = self.centre - self.half - np.minimum(d, 0.0)
        high = self.centre + self.half - np.maximum(d, 0.0)
        for i in range(2):
            if low[i] <= high[i]:
                start[i] = min(max(start[i], low[i]), high[i])
            else:
                start[i] = self.centre[i] - math.copysign(self.half[i], d[i])
        return start

    def should_reclutch(self, d: np.ndarray) -> bool:
        """The stroke d would take the hand out of its range, and a re-clutch lets it go a
        good deal further (the whole way, or at least 1 / _RECLUTCH_WORTH times as far)."""
        if self.inside(self.hand + d):
            return False
        here = self.max_fraction(self.hand, d)
        there = self.max_fraction(self.reclutch_start(d, _CENTRED_RETURN), d)
        return there > here + _STROKE_SHARE_ROUND_OFF and (
            there >= 1.0 or here < _RECLUTCH_WORTH * there
        )

    def reclutch(self, d: np.ndarray) -> None:
        """Pedal up, hand back toward the middle for the coming stroke d (pressed again by
        the next stroke)."""
        self.release()
        segment = PlannedSegment("reclutch", None, self.t, math.nan)
        self.segments.append(segment)
        self._open_reclutch = segment
        u = _uniform(self.rng, self.c.reclutch_return)
        self.move_hand(self.reclutch_start(d, u), _uniform(self.rng, self.c.reclutch_time))

    # ---------------------------------------------------------------------- engaged strokes
    def stroke_time(self, distance: float, nominal: float) -> float:
        """A stroke's duration: nominal, but not shorter than the speed cap allows."""
        return max(
            nominal,
            self.c.min_stroke_time,
            MINIMUM_JERK_PEAK_SPEED * distance / self.max_platform_speed,
        )

    def engaged_stroke(self, d_hand: np.ndarray, duration: float, not_before: float) -> float:
        """Presses the pedal (pedal_lead ahead) if needed and moves the hand so that the
        platform moves by to_platform d_hand from where it was before the press (the stroke
        makes up for the tremor the press took as reference), starting at not_before at the
        earliest; returns the start."""
        lead = 0.0 if self.pressed else _uniform(self.rng, self.c.pedal_lead)
        start = max(self.t + lead, not_before)
        before = self.pan
        self.press(start - lead)
        d_hand = d_hand + self.to_hand @ (before - self.pan)
        self.t = start
        self.move_hand(self.hand + d_hand, duration)
        return start

    def pan_to(self, goal: np.ndarray, nominal, not_before: float) -> float:
        """Engaged movement of the platform from the present pan to `goal`, split into
        strokes with re-clutches between them when the hand would leave its range.
        `nominal(distance)` gives a stroke's unconstrained duration. Returns the start of
        the first stroke."""
        first = math.nan
        remaining = self.to_hand @ (goal - self.pan)
        for _ in range(_MAX_STROKES):
            if np.linalg.norm(remaining) <= _ROUND_OFF:
                break
            if self.should_reclutch(remaining):
                self.reclutch(remaining)
            s = self.max_fraction(self.hand, remaining)
            part = remaining if s >= 1.0 else remaining * (s * (1 - _EDGE_BACKOFF))
            if np.linalg.norm(part) < _MIN_EDGE_STROKE:  # at the edge: no way but to re-clutch
                self.reclutch(remaining)
                continue
            distance = float(np.linalg.norm(self.to_platform @ part))
            start = self.engaged_stroke(
                part, self.stroke_time(distance, nominal(distance)), not_before
            )
            first = start if math.isnan(first) else first
            remaining = self.to_hand @ (goal - self.pan)
        else:
            raise RuntimeError("pan_to: the stroke did not converge (bug)")
        return self.t if math.isnan(first) else first

    def prepare(self, d_next: np.ndarray, release: bool) -> None:
        """While holding still: optionally lift the pedal, and set the hand up for the next
        stroke d_next if it would not fit (a re-clutch, done now rather than later)."""
        if self.should_reclutch(d_next):
            self.reclutch(d_next)
        elif release:
            self.release()

    def execute_reach(self, body: str, waypoints: list[np.ndarray], not_before: float) -> float:
        """Primary movement to waypoints[0], then the corrective sub-movements; returns the
        time the last sub-movement ends."""
        c, rng = self.c, self.rng
        mean_speed = _uniform(rng, c.mean_speed)
        start = self.pan_to(waypoints[0], lambda d: d / mean_speed, not_before)
        for waypoint in waypoints[1:]:
            pause = _uniform(rng, c.correction_pause)
            duration = _uniform(rng, c.correction_time)
            self.pan_to(waypoint, lambda d, duration=duration: duration, self.t + pause)
        self.segments.append(PlannedSegment("reach", body, start, self.t))
        return self.t

    # ------------------------------------------------------------------------------ script
    def script(self, duration: float) -> MtmScript:
        c = self.c
        dt = c.sample_period
        n = math.ceil(duration / dt - _ON_SAMPLE) + 1
        t = np.arange(n) * dt
        hand = np.tile(self.hand0, (n, 1))
        for stroke in self.strokes:
            active = t >= stroke.t0
            s = (t[active] - stroke.t0) / (stroke.t1 - stroke.t0)
            hand[active] = stroke.p0 + minimum_jerk(s)[:, None] * (stroke.p1 - stroke.p0)
        tremor = self.tremor(t)
        pose = np.zeros((n, 6))
        pose[:, :2] = hand + tremor[:, :2]
        pose[:, 2] = c.hand_centre[2] + tremor[:, 2]
        pose[:, 3:] = np.asarray(c.hand_rpy)
        pedal = np.zeros(n)
        for time, state in self.pedal_events:
            k = math.ceil(time / dt - _ON_SAMPLE)  # from the first sample at or after it
            pedal[k:] = 1.0 if state else 0.0
        return MtmScript.from_arrays(t, pose, pedal)


def _tour(
    targets: list[str], pans: dict[str, np.ndarray], glanced: list[str], order: str, rng
) -> list[str]:
    """Targets by nearest neighbour from the home view (or random); glanced distractors are
    inserted where they lengthen the tour least (before some target)."""
    if order == "random":
        tour = [targets[i] for i in rng.permutation(len(targets))]
    else:
        tour, here, left = [], np.zeros(2), list(targets)
        while left:
            nearest = min(left, key=lambda name: float(np.linalg.norm(pans[name] - here)))
            tour.append(nearest)
            left.remove(nearest)
            here = pans[nearest]
    for name in glanced:
        best, best_cost = 0, math.inf
        for k in range(len(tour)):  # insert before tour[k]
            before = np.zeros(2) if k == 0 else pans[tour[k - 1]]
            after = pans[tour[k]]
            cost = float(
                np.linalg.norm(pans[name] - before)
                + np.linalg.norm(after - pans[name])
                - np.linalg.norm(after - before)
            )
            if cost < best_cost - _ROUND_OFF:
                best, best_cost = k, cost
        tour.insert(best, name)
    return tour


def _waypoints(
    config: ExpertConfig,
    rng,
    start: np.ndarray,
    goal: np.ndarray,
    *,
    exact: bool,
    corrections: int,
    guard_high: np.ndarray,
) -> list[np.ndarray]:
    """Platform waypoints of one reach: the primary movement's end (gain along the way, a
    sideways error, a floor error), then the corrections (each leaving a residual share of
    the error, turned; the last one on the goal when exact)."""
    needed = goal - start
    distance = float(np.linalg.norm(needed))
    along = needed / distance if distance > _ROUND_OFF else np.array([1.0, 0.0])
    side = np.array([-along[1], along[0]])
    gain = _uniform(rng, config.primary_gain)
    lateral = config.primary_lateral * distance * rng.standard_normal()
    floor = config.primary_error_floor * rng.standard_normal(2)
    primary = start + gain * needed + lateral * side + floor
    waypoints = [np.clip(primary, -guard_high, guard_high)]
    for k in range(corrections):
        if exact and k == corrections - 1:
            waypoints.append(_centred(config, rng, goal, guard_high))
            continue
        residual = _uniform(rng, config.correction_residual)
        angle = _CORRECTION_MAX_TURN * (2 * rng.uniform() - 1)
        turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        corrected = goal + residual * (turn @ (waypoints[-1] - goal))
        waypoints.append(np.clip(corrected, -guard_high, guard_high))
    return waypoints


def _centred(config: ExpertConfig, rng, goal: np.ndarray, guard_high: np.ndarray) -> np.ndarray:
    """Where a centring movement ends: on the goal, or off it by the centring error (drawn
    only when there is one, so that the ideal's stream is unchanged)."""
    if config.centring_error <= 0:
        return goal.copy()
    end = goal + config.centring_error * rng.standard_normal(2)
    return np.clip(end, -guard_high, guard_high)


def _hold_length(rng, span: list[float], median: float, log_sigma: float) -> float:
    """A dwell's or glance's length: uniform in span, or log-normal (median, log_sigma)
    clipped to span when a median is given."""
    if median <= 0:
        return _uniform(rng, span)
    return float(np.clip(median * math.exp(log_sigma * rng.standard_normal()), *span))


def _restless_hold(
    planner: "_Planner",
    rng,
    *,
    goal: np.ndarray,
    start: float,
    hold: float,
    release: bool,
    guard_high: np.ndarray,
) -> None:
    """A person's dwell on a target from `start` for `hold` s: with the pedal held, the hand
    drifts slowly; with probability `recentre_probability` a re-centring correction at 35-75 %
    of the dwell ends with a new centring error (pedal pressed for it, released again after
    when the expert releases during dwells). Leaves the pedal as the ideal's hold would find
    it (released when `release`)."""
    c = planner.c
    end = start + hold
    recentre_at = end
    if c.recentre_probability > 0 and rng.uniform() < c.recentre_probability:
        recentre_at = start + hold * _uniform(rng, _RECENTRE_AT)
    drift = 0.0
    if c.drift_speed[1] > 0:
        speed = _uniform(rng, c.drift_speed)
        angle = rng.uniform(0, 2 * math.pi)
        drift = speed * np.array([math.cos(angle), math.sin(angle)])

    def drift_until(t_end: float) -> None:
        if release or not np.any(drift) or t_end <= planner.t + c.min_stroke_time:
            return
        duration = t_end - planner.t
        target = np.clip(planner.pan + drift * duration, -guard_high, guard_high)
        planner.pan_to(target, lambda d: duration, planner.t)

    if release:
        planner.release()
    drift_until(recentre_at)
    if recentre_at < end:
        duration = _uniform(rng, c.correction_time)
        planner.pan_to(
            _centred(c, rng, goal, guard_high), lambda d: duration, max(recentre_at, planner.t)
        )
        if release:
            planner.release()
        drift_until(end)


_RECENTRE_AT = (0.35, 0.75)
"""Where in a dwell a re-centring correction starts (shares of its length)."""


def centring_pans(
    generated: GeneratedScene,
    *,
    camera: EndoscopeCamera | None = None,
    geometry: StewartGeometry | None = None,
    mounting: LensMounting | None = None,
) -> dict[str, np.ndarray]:
    """Body name -> the platform offsets (x, y, m) that put its centre on the left lens's
    optical axis: f - p, with f where the axis meets the plane at home and p the body's
    (x, y) in P. `mounting`: the lens as it really is (tilted, offset): the expert centres
    what it sees, whatever the pixel mapping believes."""
    camera = camera or EndoscopeCamera()
    geometry = geometry or StewartGeometry.sprk()
    plane_height_W = generated.scene.plane_height_W_at_home(geometry)
    X_WC = camera.X_WC(plane_height_W)
    if mounting is not None:
        X_WC = mounting.X_WC(X_WC)
    origin, axis = X_WC[:3, 3], X_WC[:3, 2]
    focal = (origin + (plane_height_W - origin[2]) / axis[2] * axis)[:2]
    return {b.name: focal - np.asarray(b.position, dtype=float) for b in generated.scene.bodies}


def plan_demonstration(
    generated: GeneratedScene,
    *,
    config: ExpertConfig,
    seed: int,
    clutch: ClutchConfig,
    guard: GuardConfig,
    camera: EndoscopeCamera | None = None,
    geometry: StewartGeometry | None = None,
    mounting: LensMounting | None = None,
) -> ExpertPlan:
    """The scripted expert's demonstration of a generated scene (module docstring). The same
    inputs and seed give the same plan. camera, geometry: defaults `EndoscopeCamera()`,
    `StewartGeometry.sprk()` (they place the optical axis); mounting: an off-nominal lens
    (`centring_pans`)."""
    config = config.validate()
    clutch = clutch.validate()
    guard = guard.validate()
    if not generated.targets:
        raise ValueError("plan_demonstration: the scene has no targets")
    names = [b.name for b in generated.scene.bodies]
    missing = [t for t in generated.targets if t not in names]
    if missing:
        raise ValueError(f"plan_demonstration: targets {missing} are not bodies of the scene")
    rng = np.random.default_rng([int(seed), _PLAN_STREAM])
    pans = centring_pans(generated, camera=camera, geometry=geometry, mounting=mounting)
    high = np.asarray(guard.half_range[:2], dtype=float) - config.guard_margin
    for name in generated.targets:
        if np.any(np.abs(pans[name]) > high + _ROUND_OFF):
            raise ValueError(
                f"plan_demonstration: target {name!r} needs the pan "
                f"{np.round(pans[name], 5).tolist()} m, outside the guard's box less "
                f"guard_margin (+-{np.round(high, 5).tolist()} m)"
            )
    planner = _Planner(config=config, rng=rng, clutch=clutch, guard=guard)
    targets = list(generated.targets)
    distractors = [n for n in names if n not in targets]
    draws = rng.uniform(size=len(distractors))
    glanced = [
        d
        for d, u in zip(distractors, draws, strict=True)
        if u < config.glance_probability and np.all(np.abs(pans[d]) <= high + _ROUND_OFF)
    ]
    tour = _tour(targets, pans, glanced, config.visiting_order, rng)
    reachable = [d for d in distractors if np.all(np.abs(pans[d]) <= high + _ROUND_OFF)]
    wrong_first = None
    mistaken = config.wrong_first_probability > 0 and bool(reachable)
    if mistaken and rng.uniform() < config.wrong_first_probability:  # drawn only if enabled
        wrong_first = reachable[min(int(rng.uniform() * len(reachable)), len(reachable) - 1)]
        tour.insert(0, wrong_first)

    # Every reach's waypoints first, so that a hold can set the hand up for the next one.
    reaches = []
    pan = np.zeros(2)
    for k, name in enumerate(tour):
        is_target = name in targets and not (wrong_first is not None and k == 0)
        count = _integers(rng, config.corrections if is_target else config.glance_corrections)
        waypoints = _waypoints(
            config, rng, pan, pans[name], exact=is_target, corrections=count, guard_high=high
        )
        reaches.append((name, is_target, waypoints))
        pan = waypoints[-1]

    reaction = _uniform(rng, config.reaction_delay)
    planner.prepare(planner.to_hand @ reaches[0][2][0], release=False)  # hand set at the start
    not_before = reaction
    for k, (name, is_target, waypoints) in enumerate(reaches):
        arrived = planner.execute_reach(name, waypoints, not_before)
        kind = "dwell" if is_target else "glance"
        if is_target:
            hold = _hold_length(rng, config.dwell_time, config.dwell_median, config.dwell_log_sigma)
        else:
            hold = _hold_length(
                rng, config.glance_time, config.glance_median, config.glance_log_sigma
            )
        if k == 0 and wrong_first is not None:  # held like a target, for a share of a dwell
            hold = _uniform(rng, config.wrong_first_hold) * _hold_length(
                rng, config.dwell_time, config.dwell_median, config.dwell_log_sigma
            )
        release = rng.uniform() < (
            config.release_during_dwell if is_target else _RELEASE_DURING_GLANCE
        )
        start = arrived + config.settle_time
        planner.segments.append(PlannedSegment(kind, name, start, start + hold))
        not_before = start + hold
        if is_target and (config.drift_speed[1] > 0 or config.recentre_probability > 0):
            _restless_hold(
                planner, rng, goal=pans[name], start=start, hold=hold, release=release,
                guard_high=high,
            )  # fmt: skip
            not_before = max(not_before, planner.t)
        if k + 1 < len(reaches):
            d_next = planner.to_hand @ (reaches[k + 1][2][0] - planner.pan)
            planner.prepare(d_next, release)
        elif release:
            planner.release()
    end = planner.on_grid(max(not_before, planner.t) + config.final_hold)
    _close_holds(planner.segments, end)
    script = planner.script(end)
    segments = sorted(planner.segments, key=lambda s: (s.t_start, SEGMENT_KINDS.index(s.kind)))
    return ExpertPlan(
        script=script,
        segments=segments,
        tour=tour,
        targets=targets,
        wrong_first=wrong_first,
        pans={n: [float(v) for v in p] for n, p in pans.items()},
        seed=int(seed),
        reaction_delay=reaction,
        tremor_frequency=planner.tremor_frequency,
        tremor_amplitude=planner.tremor_amplitude,
    )


_PLAN_STREAM = 0x45585054
"""Mixed into the plan's seed so that its stream differs from the scene generator's."""


def _close_holds(segments: list[PlannedSegment], end: float) -> None:
    """A dwell or glance lasts until the next reach starts (the last: the script's end);
    a re-clutch still open at the end closes there."""
    starts = sorted(s.t_start for s in segments if s.kind == "reach")
    for segment in segments:
        if segment.kind in ("dwell", "glance"):
            later = [t for t in starts if t >= segment.t_start]
            segment.t_end = later[0] if later else end
        elif segment.kind == "reclutch" and math.isnan(segment.t_end):
            segment.t_end = end


# ---------------------------------------------------------------------------- prediction


@dataclasses.dataclass
class PlatformPrediction:
    """Platform offsets (x, y, m) over time predicted from a script."""

    times: np.ndarray
    """(T,) s, the control steps."""
    desired: np.ndarray
    """(T, 2) what the clutch asks for."""
    commanded: np.ndarray
    """(T, 2) what the guard lets through."""
    measured: np.ndarray
    """(T, 2) the command through a first-order lag (the servos' time constant)."""
    limited: np.ndarray
    """(T,) bool: the guard changed the request."""


def predict_platform(
    script: MtmScript,
    *,
    clutch: ClutchConfig,
    guard: GuardConfig,
    geometry: StewartGeometry | None = None,
    control_period: float = 0.005,
    servo_time_constant: float = 0.2,
) -> PlatformPrediction:
    """Replays a script through the clutch (analysis/control/clutch.py) and the guard logic
    (analysis/control/guard.py) at the control period, then a first-order lag per axis standing in
    for the servos (exact for small pans, where the IK is nearly linear; the Diagram's servo
    quantisation and the one-step delays between its stages are left out)."""
    geometry = geometry or StewartGeometry.sprk()
    arrays = script.arrays()
    packed = PackedClutch(clutch)
    logic = WorkspaceGuardLogic(geometry=geometry, config=guard)
    n = math.floor(arrays.t[-1] / control_period + _ON_SAMPLE) + 1
    times = np.arange(n) * control_period
    state = packed.initial_vector()
    safe = np.zeros(6)
    lag = np.zeros(2)
    alpha = 1.0 - math.exp(-control_period / servo_time_constant)
    desired = np.zeros((n, 2))
    commanded = np.zeros((n, 2))
    measured = np.zeros((n, 2))
    limited = np.zeros(n, dtype=bool)
    T = np.eye(4)
    for k, time in enumerate(times):
        pose, pedal, valid = arrays.sample(float(time))
        T[:3, :3] = rpy_to_rotation(pose[3:])
        T[:3, 3] = pose[:3]
        state = packed.step(state, T, pedal_pressed=pedal, valid=valid)
        request = packed.offsets(state)
        safe, limited[k] = logic.step(request, safe, control_period)
        lag = lag + alpha * (safe[:2] - lag)
        desired[k] = request[:2]
        commanded[k] = safe[:2]
        measured[k] = lag
    return PlatformPrediction(
        times=times, desired=desired, commanded=commanded, measured=measured, limited=limited
    )
