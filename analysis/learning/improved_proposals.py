"""The improved region proposals, method ``improved`` (the default) of
analysis/learning/proposals.py: robust to the specular highlights that split bodies in the
paper's method (analysis/learning/paper_proposals.py).

1. Works at reduced resolution (about 480 px wide, an integer factor of the frame; bilinear
   resizing averages 2x2 of every 4x4 pixels at 1080p) and estimates the slab from the
   frame itself: its chromaticity ``rgb / (r + g + b)`` (median, so white balance and gain
   changes do not matter) and its brightness as a quadratic surface over the image (the
   light sits at the lens, so the slab darkens outwards).
2. Pixel classes (chromaticity ``rgb / (r + g + b + 1)``; threshold: the larger of
   ``min_chroma_distance`` and ``noise_k`` robust standard deviations of the slab's chroma
   distance). *Body colour*: far from the segment between the slab's chromaticity and
   white. Slab under any amount of specular white stays on that segment (additive mixtures
   have chromaticities on the segment between their parts'), a body's colour mixed with
   white (the pale edges of a highlight) stays off it until nearly white, so a streak no
   longer cuts a body into cores along its pale edges. *Highlight*: not body colour, not
   strongly saturated, and brighter than the slab there (``highlight_margin`` above the
   fitted surface) or whiter than it (on a bright slab a clipped highlight is not much
   brighter). *Plain slab*: within a tighter chroma distance of the slab
   (``min_slab_chroma_distance``) and not brighter. The rest are ambiguous: the pale
   tones between a body's colour and white, the blend at a body's rim. Connected
   body-colour pixels form "cores"; chromaticity ignores shading on rounded bodies.
3. A highlight that touches (within ``link_reach_px``) two cores of similar colour joins
   them into one body if the union is convex: at most 1 - ``merge_min_solidity`` of its
   convex hull is *plain slab* (ambiguous pixels inside the hull count as filled). A
   streak that cuts a disc joins its halves, a bright slab patch between two separate
   bodies does not. Cores of similar colour within ``merge_gap_px`` whose union is convex
   merge too (a crack through one body). Bodies are convex, so inside the hull of a body's
   parts whatever is not plain slab is body. Highlight pixels belong to a body within
   ``highlight_reach_px`` of that hull; a highlight of that body alone that reaches
   farther (a corner or a rim under the highlight) joins whole if it completes a convex
   outline (at most ``highlight_max_slab_share`` of what the hull gains is plain slab), so
   a bright patch beside a body still does not stretch its box. Components that are mostly
   highlight (a glint on the slab) are not bodies.
4. Fragments: a region near a bigger one (``fragment_reach_px``) merges into it if that
   completes a convex body (the same hull-gain test) and it is of similar colour or tiny
   (``fragment_max_share`` of the bigger one's pixels: the pale tip of a white corner);
   a tiny region that does not merge but lies mostly inside the bigger one's box is dropped.
5. Refinement at full resolution: the band of +-1 coarse pixel around each coarse outline
   is re-classified at full resolution (one vectorised pass over all bodies' bands), holes
   are filled, and the box is the tight bounding box of the refined mask.

For the hard phantoms (analysis/twin/scene_generators.py `HardPhantoms`), between 2 and 3:
cores are connected within one *hue class* (a circular histogram of the body pixels' hue
about the slab's chromaticity, cut at its deep valleys, so two touching bodies of different
colours or a vessel across a body are different cores, with no colour table; pale pixels
near the slab's chromaticity take their strong neighbours' class); the *thin parts* of a core
(what an opening by a disc of 0.4 of its inscribed radius removes, if long) are cut off
(vessels); a core that is two convex blobs joined at a distance-transform *neck* is split and
its parts are never joined again (touching bodies of one colour); a highlight bigger than
every core is *glare* on a wet slab: it links nothing and counts as slab in the convexity
tests; a core set that is a long thin curve (elongation) is no body. Two cores of one colour
also join across a highlight that *cuts* them (ringed by the two cores, little slab around it:
a streak across a star, which the convexity test cannot join). After step 4, *faint bodies*
(a colour nearer the slab's than ``min_chroma_distance``: the hard phantoms' tan) are found in
a second pass at a lower threshold, away from the bodies already found, and refined at that
threshold; the other bodies' classes are not lowered (that splits them along pale bands).

Each region carries a `caveat` when the method knows it may be wrong: cut by the image
border, split from a touching body at a neck, or next to a dark neutral occluder (an
instrument may hide part of it or cut it in two: the method does not join parts across an
occluder; a version that did joined different bodies more often than it mended one).

Its measured box accuracy: DESIGN.md, "Measured figures". Limits: two bodies of one colour
touching each other stay one region when their union is nearly convex (solidity >= 0.93) or
one of them is not convex (a star, a blob); a tiny body (< ``fragment_max_share`` of a
neighbour) is taken for the neighbour's fragment; a body cut in two by an instrument gives two
regions; a star's thin tips can be lost (shorter box); a faint body touching another body is
found only in part (the pass leaves the other body's surroundings to it); blood stains are
proposed as regions (they are body-like).

Images are (H, W, 3) uint8 RGB; regions and their conventions: analysis/learning/regions.py.
"Coarse pixels" are pixels of the reduced working image.
"""

import dataclasses
import functools
import itertools
from collections.abc import Callable

import cv2
import numpy as np

from dwellcam.analysis.common.config import Config, setting
from dwellcam.analysis.learning.regions import (
    Region,
    check_area_fractions,
    prune_regions,
    region_from_mask,
)


@dataclasses.dataclass
class ImprovedProposalConfig(Config):
    """The improved pipeline (module docstring); chroma distances are in rgb/(r+g+b) units."""

    work_width_px: int = setting(480, low=1)
    """width of the coarse working image; the scale factor is round(W / work_width_px)."""
    min_chroma_distance: float = setting(0.06, above=0)
    """floor of the body threshold; the slab-to-white distance is ~0.09, colours 0.2-0.45.
    Bodies of a colour near the slab's (0.04-0.1 from it) fall under it in part: lowering it
    to 0.03 finds them but splits bodies crossed by pale bands (the pale rims of highlights)."""
    min_slab_chroma_distance: float = setting(0.015, above=0)
    """floor of the (tighter) threshold under which a pixel counts as plain slab in the
    convexity tests: the pale tones between a body's colour and white lie between the two."""
    noise_k: float = setting(6.0, above=0)
    """body threshold in robust standard deviations of the slab's chroma distance."""
    highlight_margin: float = setting(18.0, above=0)
    """uint8 levels a highlight must be above the fitted slab brightness."""
    highlight_max_saturation: float = setting(0.55, low=0, high=1)
    """HSV saturation (0..1) above which a bright pixel is not a highlight."""
    highlight_reach_px: int = setting(4, low=0)
    """coarse pixels: highlight pixels join a body up to this far outside the convex hull of
    its body-colour pixels (a streak over a corner), no further (bright slab next to it)."""
    highlight_max_slab_share: float = setting(0.2, low=0, high=1)
    """a highlight that reaches beyond highlight_reach_px joins its body whole if at most this
    share of what the body's convex hull gains is plain slab (it completes the outline)."""
    fragment_reach_px: int = setting(8, low=0)
    """coarse pixels: regions whose boxes are this close are tested for being one body's
    fragments (the plain-slab test below keeps two nearby bodies apart)."""
    fragment_max_share: float = setting(0.1, low=0, high=1)
    """a region with at most this share of a nearby bigger region's pixels is a fragment of it:
    merged if that completes a convex body (whatever its colour), else dropped if it lies
    mostly inside the bigger region's box."""
    min_body_share: float = setting(0.3, low=0, high=1)
    """components with fewer body (non-highlight) pixels than this share are dropped."""
    link_reach_px: int = setting(3, low=0)
    """coarse pixels: a highlight links cores up to this far from it (between a body's colour
    and white lie pale tones near the slab's chromaticity that are neither)."""
    merge_gap_px: int = setting(2, low=0)
    """coarse pixels: same-colour cores closer than this are merged."""
    merge_max_chroma_distance: float = setting(0.08, above=0)
    """cores merge across such a gap only if their mean chromaticities are this close."""
    link_max_chroma_distance: float = setting(0.15, above=0)
    """the same for cores a highlight joins (and for fragments that are not tiny): a thin
    fragment next to a streak is paler (mixed with white and the slab at its rim); the
    convexity test guards these links."""
    merge_min_solidity: float = setting(0.9, low=0, high=1)
    """...and only if their union (with the highlight between them) is this convex (1 - the
    share of its convex hull that is plain slab): one body cut by a streak ~1, two touching
    discs ~0.88."""
    min_area_fraction: float = setting(0.0005, low=0, high=1)
    max_area_fraction: float = setting(0.25, low=0, high=1)
    refine: bool = True
    """re-classify the outline band at full resolution (off: upsampled coarse masks)."""

    def cross_check(self, source: str) -> None:
        super().cross_check(source)
        check_area_fractions(self, source)


# ----------------------------------------------------------------------------- constants
# Fixed numbers of the method, not configuration fields. Unless said otherwise they were
# chosen by hand (the code records no other origin); the module docstring names the renders
# the method was tuned and validated on.

_MIN_COARSE_SIDE_PX = 2
"""coarse pixels: an image that would reduce to fewer rows or columns than this is worked on
at full resolution (no reduction)."""

_DENOMINATOR_OFFSET = 1.0
"""uint8 levels added to the denominators of the colour ratios: r + g + b of a chromaticity
``rgb / (r + g + b + 1)`` and max(r, g, b) of the HSV saturation ``(max - min) / (max + 1)``,
so that a black pixel has defined values (0) rather than 0 / 0."""

_WHITE_CHROMATICITY = 1.0 / 3.0
"""Each channel's share of r + g + b for white (or any grey): the far end of the segment from
the slab's chromaticity that slab under specular white stays on."""

_MIN_SEGMENT_LENGTH2 = 1e-12
"""Floor of the squared length of the slab-to-white chromaticity segment, so that a slab of
exactly white chromaticity (a zero-length segment) does not divide by zero."""

_BACKGROUND_SAMPLES = 5000
"""About this many pixels of the coarse image, on a regular grid, estimate the slab (its
chromaticity, the noise of its chroma distance and its brightness surface)."""

_MAD_TO_SIGMA = 1.4826
"""Standard deviations per median absolute deviation for normally distributed values
(1 / 0.6745, 0.6745 the normal's 75th percentile): the robust standard deviation of the slab
samples' chroma distance, which bodies in the frame do not inflate."""

_MIN_FIT_SAMPLES = 12
"""Fewest slab-coloured samples to fit the brightness surface (6 coefficients) to; with fewer,
the surface is flat at the median brightness of all samples."""

_FIT_RIDGE = 1e-9
"""Ridge added to the diagonal of the brightness fit's normal equations, so that they stay
solvable when the samples do not determine the quadratic (e.g. all on one row or column)."""

_DESPECKLE_RADIUS_PX = 1
"""pixels: an opening with a (2 r + 1)-pixel square removes isolated pixels and lines one
pixel thick from the coarse body-colour mask (before cores are formed) and from each refined
full-resolution mask."""

_MIN_CORE_SHARE = 0.25
"""Cores with fewer pixels than this share of the smallest region's (``min_area_fraction`` of
the coarse image's pixels) are dropped as noise."""

_MIN_CLOSING_GAP_PX = 2
"""coarse pixels: the closing that joins a body's parts (`_Closing`) bridges gaps of
``merge_gap_px``, but at least this much, so that it bridges the thin unclassified band between
a core and its highlight also when ``merge_gap_px`` is smaller."""

_HULL_MARGIN_PX = 1
"""coarse pixels: a convex hull in which highlight pixels may join a body (the linking
highlights between its cores; with ``highlight_reach_px`` added, its other highlights) is the
filled hull polygon through the outline's pixel centres grown by this much."""

_CONTAINED_SHARE = 0.5
"""A tiny fragment that does not merge into a bigger region is dropped if at least this
share of its pixels lies inside that region's box ("mostly inside")."""


# ----------------------------------------------------------------------------- pipeline


def improved_regions(image_rgb: np.ndarray, cfg: ImprovedProposalConfig) -> list[Region]:
    """The improved method's candidate regions of a validated (H, W, 3) uint8 RGB image
    (module docstring, steps 1-5), pruned for size; in no particular order."""
    H, W = image_rgb.shape[:2]
    small, f = _coarse_image(image_rgb, cfg.work_width_px)
    h, w = small.shape[:2]
    bg = _estimate_background(small, cfg)
    bright_level = _value_grid(bg.value_coeffs, h, w)
    bright_level += cfg.highlight_margin
    body, highlight, slab = _classify(small, bright_level, bg, cfg, with_slab=True)
    despeckle = _square_kernel(_DESPECKLE_RADIUS_PX)
    core = cv2.morphologyEx(body.view(np.uint8), cv2.MORPH_OPEN, despeckle)
    groups, apart, slab = _group_cores(small, core, highlight.view(np.uint8), slab, bg, cfg)
    groups = _absorb_fragments(small, groups, slab, cfg, apart)
    weak_bg = _weak_background(bg)
    weak = [] if weak_bg is None else _faint_bodies(small, bright_level, groups, slab, weak_bg, cfg)
    windows = [_upsample_window(g.mask, g.origin, f, (H, W)) for g in groups + weak]
    allowed = [_upsample_window(g.hull, g.origin, f, (H, W))[0] for g in groups + weak]
    if cfg.refine and f > 1:
        n = len(groups)
        strong_windows, faint_windows = windows[:n], windows[n:]
        _refine_bands(image_rgb, strong_windows, allowed[:n], f, bg, bright_level, cfg)
        if weak:
            _refine_bands(image_rgb, faint_windows, allowed[n:], f, weak_bg, bright_level, cfg)
        windows = strong_windows + faint_windows
    groups = groups + weak
    regions = []
    for (m, origin), group in zip(windows, groups, strict=True):
        region = region_from_mask(m, origin)
        if region is not None and not _curvilinear(region):
            regions.append(_with_caveat(region, group.caveat, (H, W)))
    return prune_regions(
        regions,
        image_area=H * W,
        min_area_fraction=cfg.min_area_fraction,
        max_area_fraction=cfg.max_area_fraction,
    )


def _inscribed_radius(mask: np.ndarray) -> float:
    """Pixels: the largest inscribed radius of a (bool or uint8) mask (its distance
    transform's maximum, zeros beyond the edge)."""
    padded = cv2.copyMakeBorder(mask.view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    return float(cv2.distanceTransform(padded, cv2.DIST_L2, 5).max())


def _weak_background(bg: "_Background") -> "_Background | None":
    """The background with the body threshold lowered to the faint-body level
    (`_FAINT_CHROMA_DISTANCE`, or the slab's noise if higher); None when that is not lower
    than the body threshold (nothing to gain)."""
    threshold = max(_FAINT_CHROMA_DISTANCE, bg.noise, bg.slab_threshold * _FAINT_OVER_SLAB)
    if threshold >= bg.threshold:
        return None
    return dataclasses.replace(bg, threshold=threshold)


def _faint_bodies(
    small: np.ndarray,
    bright_level: np.ndarray,
    groups: list["_Group"],
    slab: np.ndarray,
    weak_bg: "_Background",
    cfg: ImprovedProposalConfig,
) -> list["_Group"]:
    """Bodies of a colour close to the slab's (chroma distance between the faint level and the
    body threshold: the ``tan`` of the hard phantoms), found apart from the others: the
    pixels off the slab's colour at the faint level, away from every body found
    (``_FAINT_CLEARANCE_PX``: the pale rims and blends around a body's colour are its own),
    opened by a disc (``_FAINT_OPENING_PX``: thin rims, vessels, noise), each component kept
    if it is big enough (a region's smallest area), not a curve, and convex once what is not
    plain slab inside its hull is filled (its glints, its shaded side; solidity
    ``_FAINT_MIN_SOLIDITY``). The strong bodies' classes are not
    lowered: a lower threshold everywhere splits bodies along the pale bands of highlights.
    bright_level: the slab's fitted brightness plus highlight_margin (`_classify`)."""
    h, w = small.shape[:2]
    faint, _ = _classify(small, bright_level, weak_bg, cfg)
    taken = np.zeros((h, w), np.uint8)
    for g in groups:
        (x, y), (gh, gw) = g.origin, g.mask.shape
        taken[y : y + gh, x : x + gw] |= g.mask
    taken = cv2.dilate(taken, _square_kernel(_FAINT_CLEARANCE_PX))
    candidate = (faint & (taken == 0)).view(np.uint8)
    disc = cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * _FAINT_OPENING_PX + 1, 2 * _FAINT_OPENING_PX + 1)
    )
    candidate = cv2.morphologyEx(candidate, cv2.MORPH_OPEN, disc)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(candidate, 8)
    min_area = max(cfg.min_area_fraction * h * w, 1)
    out = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < min_area:
            continue
        x, y, bw, bh = (int(v) for v in stats[k, :4])
        piece = _filled(_piece(labels, stats, k))
        if _elongation(piece) > _MAX_ELONGATION:
            continue
        body = _fill_convex_hull(piece > 0, slab[y : y + bh, x : x + bw])
        if _solidity(body.view(np.uint8)) < _FAINT_MIN_SOLIDITY:
            continue
        out.append(_Group(origin=(x, y), mask=body.view(np.uint8), hull=_highlight_hull(body, cfg)))
    return out


_FAINT_CHROMA_DISTANCE = 0.025
"""Chroma distance from the slab-to-white segment above which a pixel may belong to a faint
body (the hard phantoms' tan lies 0.03-0.05 from the slab; the body threshold's floor is
``min_chroma_distance``; chosen on the hard-proposals design seeds)."""

_FAINT_OVER_SLAB = 1.5
"""...and at least this many times the plain-slab threshold (noisy slabs)."""

_FAINT_CLEARANCE_PX = 3
"""coarse pixels: faint pixels this close to a body found are left to it."""

_FAINT_OPENING_PX = 2
"""coarse pixels: radius of the disc opening the faint pixels (removes rims and vessels)."""

_FAINT_MIN_SOLIDITY = 0.8
"""Least solidity of a faint body (discs, rectangles, ellipses; a stain or the slab's tint in
a corner is ragged)."""


def _elongation(mask: np.ndarray) -> float:
    """Area over the squared largest inscribed radius of a (bool or uint8) mask: pi for a
    disc, 4 length / width for a strip, hundreds for a vessel."""
    return int(np.count_nonzero(mask)) / max(_inscribed_radius(mask), 1.0) ** 2


def _curvilinear(region: Region) -> bool:
    """Whether a region is a long thin curve (a vessel), not a body (`_elongation`)."""
    return _elongation(region.mask) > _MAX_ELONGATION


_MAX_ELONGATION = 100.0
"""Elongation (`_elongation`) above which a body-colour shape is a curve (a vessel): a strip,
the longest body (aspect up to 13), has about 52."""

_BORDER_CAVEAT = "cut by the image border"
"""`Region.caveat` of a region that touches the image's edge (its box may be too short)."""


def _with_caveat(region: Region, caveat: str | None, shape: tuple[int, int]) -> Region:
    """The region with the caveat (or, touching the image border, `_BORDER_CAVEAT`)."""
    x, y, w, h = region.box
    H, W = shape
    if x <= 0 or y <= 0 or x + w >= W or y + h >= H:
        caveat = _BORDER_CAVEAT if caveat is None else f"{caveat}; {_BORDER_CAVEAT}"
    return region if caveat is None else dataclasses.replace(region, caveat=caveat)


def _coarse_image(image_rgb: np.ndarray, work_width_px: int) -> tuple[np.ndarray, int]:
    """(the working image, its integer reduction factor f): with f = round(W / work_width_px)
    (at least 1), the image's top-left (H // f) f x (W // f) f pixels bilinearly resized by
    1 / f; the image itself (f = 1) when that would leave too few rows or columns."""
    H, W = image_rgb.shape[:2]
    f = max(1, round(W / work_width_px))
    h, w = H // f, W // f
    if h < _MIN_COARSE_SIDE_PX or w < _MIN_COARSE_SIDE_PX or f == 1:
        return image_rgb, 1
    small = cv2.resize(image_rgb[: h * f, : w * f], (w, h), interpolation=cv2.INTER_LINEAR)
    return small, f


def _square_kernel(radius_px: int) -> np.ndarray:
    """uint8 all-ones (2 radius + 1)-pixel square structuring element."""
    return np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)


# ----------------------------------------------------------------------------- background


@dataclasses.dataclass
class _Background:
    chroma: np.ndarray  # (3,) slab chromaticity
    value_coeffs: np.ndarray  # (6,) quadratic surface of the slab's HSV value over (x/W, y/H)
    threshold: float  # chroma distance above which a pixel is body colour
    slab_threshold: float  # chroma distance below which a pixel may be plain slab
    noise: float = 0.0  # noise_k robust standard deviations of the slab's chroma distance


def _quad_basis(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)


def _value_grid(coeffs: np.ndarray, h: int, w: int) -> np.ndarray:
    """(h, w) float32 quadratic surface at the pixel centres of an h x w grid (x, y in 0..1)."""
    c = [float(v) for v in coeffs]
    x = ((np.arange(w) + 0.5) / w).astype(np.float32)
    y = ((np.arange(h) + 0.5) / h).astype(np.float32)
    row = c[0] + c[1] * x + c[3] * x * x
    col = c[2] * y + c[5] * y * y
    grid = np.multiply.outer(c[4] * y, x)
    grid += row[None, :]
    grid += col[:, None]
    return grid


def _estimate_background(small: np.ndarray, cfg: ImprovedProposalConfig) -> _Background:
    """Slab chromaticity (median), body threshold, and brightness surface from a grid of
    about _BACKGROUND_SAMPLES samples."""
    h, w = small.shape[:2]
    step = max(1, int(np.sqrt(h * w / _BACKGROUND_SAMPLES)))
    sample = small[step // 2 :: step, step // 2 :: step]
    ys, xs = np.mgrid[step // 2 : h : step, step // 2 : w : step]
    r, g, b = (sample[..., i].reshape(-1).astype(np.float32) for i in range(3))
    inv_total = 1.0 / (r + g + b + _DENOMINATOR_OFFSET)
    cr, cg, cb = r * inv_total, g * inv_total, b * inv_total
    bg_chroma = np.array([np.median(cr), np.median(cg), np.median(cb)])
    d = np.sqrt((cr - bg_chroma[0]) ** 2 + (cg - bg_chroma[1]) ** 2 + (cb - bg_chroma[2]) ** 2)
    sigma = _MAD_TO_SIGMA * float(np.median(np.abs(d - np.median(d))))
    threshold = max(cfg.min_chroma_distance, cfg.noise_k * sigma)
    value = np.maximum(np.maximum(r, g), b).astype(np.float64)
    coeffs = _fit_slab_brightness(
        value, (xs.reshape(-1) + 0.5) / w, (ys.reshape(-1) + 0.5) / h, slab=d <= threshold
    )
    slab_threshold = min(threshold, max(cfg.min_slab_chroma_distance, cfg.noise_k * sigma))
    return _Background(
        chroma=bg_chroma,
        value_coeffs=coeffs,
        threshold=threshold,
        slab_threshold=slab_threshold,
        noise=cfg.noise_k * sigma,
    )


def _fit_slab_brightness(
    value: np.ndarray, x: np.ndarray, y: np.ndarray, *, slab: np.ndarray
) -> np.ndarray:
    """(6,) coefficients of the slab brightness over the image: the least-squares quadratic
    (`_quad_basis`) of the samples' HSV value (N,) at (x, y) (N,) in 0..1 over the samples
    that are slab-coloured (slab (N,) bool); flat at the median value with too few of those."""
    if np.count_nonzero(slab) < _MIN_FIT_SAMPLES:
        return np.array([float(np.median(value)), 0, 0, 0, 0, 0])
    A = _quad_basis(x[slab], y[slab])
    return np.linalg.solve(A.T @ A + _FIT_RIDGE * np.eye(6), A.T @ value[slab])


def _classify(
    rgb: np.ndarray,
    bright_level: np.ndarray,
    bg: _Background,
    cfg: ImprovedProposalConfig,
    *,
    with_slab: bool = False,
) -> tuple[np.ndarray, ...]:
    """(body, highlight) bool arrays for pixels rgb (..., 3), and slab if with_slab;
    bright_level (...) is the slab's fitted value there plus highlight_margin.

    body: the chromaticity ``p = rgb / T`` (``T = r + g + b + 1``) is farther than the threshold
    from the segment between the slab's chromaticity ``c`` and white ``w = (1, 1, 1) / 3``.
    Additive mixtures of two colours have chromaticities on the segment between theirs, so slab
    under any amount of specular white stays near that segment, while a body's colour mixed
    with white (the pale rim of a highlight) stays off it until it is nearly white. Evaluated
    without divisions: with ``e = rgb - c T``, ``d = w - c``, ``p = e . d`` and
    ``q = clip(p, 0, T |d|^2)``, ``|e|^2 - q (2 p - q) / |d|^2 > threshold^2 T^2``.
    highlight: not body, HSV saturation ``(max - min) / max <= highlight_max_saturation``, and
    either brighter than the slab (``max(rgb) > slab value(x, y) + highlight_margin``) or whiter
    (chromaticity farther than the threshold from the slab's, along the segment to white: a
    highlight on a bright slab or body may be clipped at 255 and not much brighter), and not
    dark (``max(rgb)`` at least _OCCLUDER_DARKNESS of the slab's value: a dark grey instrument
    shaft has a grey's chromaticity, but it is no highlight, and as one it was taken for glare
    that counted as slab in the convexity tests).
    slab: plain slab for certain: chromaticity within the (tighter) slab threshold of the slab's
    and not brighter than the slab. The rest (neither body, highlight nor slab) are the pale
    tones between a body's colour and white, or slab in shade: ambiguous on their own.
    """
    r, g, b = (rgb[..., i].astype(np.float32) for i in range(3))
    total = r + g + b
    total += _DENOMINATOR_OFFSET
    c0, c1, c2 = (float(v) for v in bg.chroma)
    d0, d1, d2 = (_WHITE_CHROMATICITY - c0, _WHITE_CHROMATICITY - c1, _WHITE_CHROMATICITY - c2)
    dd = max(d0 * d0 + d1 * d1 + d2 * d2, _MIN_SEGMENT_LENGTH2)
    # e = rgb - c T; |e|^2 (slab_dist2) and p = e . d = rgb . d - (c . d) T.
    e = r - c0 * total
    slab_dist2 = e * e
    e = g - c1 * total
    slab_dist2 += e * e
    e = b - c2 * total
    slab_dist2 += e * e
    p = r * d0
    p += g * d1
    p += b * d2
    p -= (c0 * d0 + c1 * d1 + c2 * d2) * total
    # The nearest point of the segment is at q / |d|^2 along d, q = clip(p, 0, T |d|^2):
    # |e - (q / dd) d|^2 = |e|^2 - q (2 p - q) / dd.
    q = np.clip(p, 0.0, total * dd)
    p *= 2.0
    p -= q
    p *= q
    p *= 1.0 / dd
    dist2 = slab_dist2 - p
    total *= bg.threshold
    body = dist2 > total * total
    vmax = np.maximum(np.maximum(r, g), b)
    vmin = np.minimum(np.minimum(r, g), b)
    whiter = slab_dist2 > total * total  # off the slab's colour, towards white
    highlight = (vmax > bright_level) | whiter
    highlight &= vmax - vmin <= cfg.highlight_max_saturation * (vmax + _DENOMINATOR_OFFSET)
    highlight &= ~body
    # A dark grey (an instrument shaft) is "whiter" by chromaticity but no highlight.
    highlight &= vmax >= _OCCLUDER_DARKNESS * (bright_level - cfg.highlight_margin)
    if not with_slab:
        return body, highlight
    total *= bg.slab_threshold / bg.threshold
    slab = (slab_dist2 <= total * total) & (vmax <= bright_level) & ~body
    return body, highlight, slab


def _mean_chromaticity(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(3,) chromaticity of the mean colour of an (h, w, 3) image's pixels under a uint8
    (h, w) mask."""
    mean = np.array(cv2.mean(rgb, mask=mask)[:3])
    return mean / (mean.sum() + _DENOMINATOR_OFFSET)


def _chroma_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance of two chromaticities."""
    return float(np.linalg.norm(a - b))


# ----------------------------------------------------------------------------- convex hulls


def _label_in(labels: np.ndarray, values: list[int]) -> np.ndarray:
    """labels == any of values (np.isin without its overhead for one or two values)."""
    if len(values) == 1:
        return labels == values[0]
    if len(values) == 2:
        return (labels == values[0]) | (labels == values[1])
    return np.isin(labels, values)


def _hull_polygon(mask: np.ndarray) -> np.ndarray | None:
    """Convex hull (points through pixel centres) of a uint8 mask's outer contours."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    return cv2.convexHull(np.concatenate(contours))


def _hull_mask(mask: np.ndarray, *, grow: int) -> np.ndarray:
    """uint8 filled convex hull of a mask, grown by `grow` pixels."""
    out = np.zeros_like(mask)
    hull = _hull_polygon(mask)
    if hull is not None:
        cv2.fillConvexPoly(out, hull, 1)
        if grow > 0:
            out = cv2.dilate(out, _square_kernel(grow))
    return out


def _highlight_hull(body: np.ndarray, cfg: ImprovedProposalConfig) -> np.ndarray:
    """uint8: where a body's highlight pixels may join it, its convex hull grown by
    _HULL_MARGIN_PX + highlight_reach_px."""
    return _hull_mask(body.view(np.uint8), grow=_HULL_MARGIN_PX + cfg.highlight_reach_px)


def _fill_convex_hull(body: np.ndarray, slab: np.ndarray) -> np.ndarray:
    """A body is convex: inside the hull of its parts (bool mask, changed in place and
    returned), whatever is not plain slab is body (the pale tones between its colour and a
    highlight's white)."""
    body |= (_hull_mask(body.view(np.uint8), grow=0) > 0) & ~slab
    return body


def _convexity(mask: np.ndarray, slab: np.ndarray) -> float:
    """1 - the share of the mask's convex hull that is plain slab (outside the mask): the
    solidity of the mask, with the ambiguous pale pixels inside the hull counted as filled."""
    hull = _hull_mask(mask, grow=0)
    n_hull = int(np.count_nonzero(hull))
    if n_hull == 0:
        return 0.0
    empty = int(np.count_nonzero(slab & (hull > 0) & (mask == 0)))
    return 1.0 - empty / n_hull


def _growth_slab_share(mask: np.ndarray, extra: np.ndarray, slab: np.ndarray) -> float:
    """Share of plain slab in what the convex hull gains when `extra` joins `mask`."""
    before = _hull_mask(mask.view(np.uint8), grow=0) > 0
    union = mask | extra
    after = _hull_mask(union.view(np.uint8), grow=0) > 0
    gained = after & ~before
    n_gained = int(np.count_nonzero(gained))
    if n_gained == 0:
        return 0.0
    return int(np.count_nonzero(gained & slab & ~union)) / n_gained


def _union_box(boxes) -> tuple[int, int, int, int]:
    """(x, y, w, h) bounding box of (x, y, w, h) boxes."""
    x0 = min(b[0] for b in boxes)
    y0 = min(b[1] for b in boxes)
    x1 = max(b[0] + b[2] for b in boxes)
    y1 = max(b[1] + b[3] for b in boxes)
    return x0, y0, x1 - x0, y1 - y0


def _apart(a: tuple[int, int, int, int], b: tuple[int, int, int, int], reach: int) -> bool:
    """Whether two (x0, y0, x1, y1) boxes (x1, y1 exclusive) are more than reach pixels apart
    along x or y."""
    return a[0] > b[2] + reach or b[0] > a[2] + reach or a[1] > b[3] + reach or b[1] > a[3] + reach


def _corners(box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1), x1 and y1 exclusive, of an (x, y, w, h) box."""
    x, y, w, h = box
    return x, y, x + w, y + h


# ----------------------------------------------------------------------------- grouping


@dataclasses.dataclass
class _Group:
    origin: tuple[int, int]  # (x, y) of the window in coarse pixels
    mask: np.ndarray  # uint8 coarse mask of the body in the window
    hull: np.ndarray  # uint8 coarse mask where highlight pixels may join (`_highlight_hull`)
    cores: frozenset = frozenset()  # the core labels it was made of
    caveat: str | None = None  # why it may not be one whole body (`Region.caveat`)


@dataclasses.dataclass
class _Cores:
    """The body-colour components ("cores") of the coarse image."""

    labels: np.ndarray
    """(h, w) int32 component labels, 0 where not body colour."""
    count: int
    """Number of labels, 0 included."""
    kept: list[int]
    """Labels of the cores big enough to count (`_MIN_CORE_SHARE`), ascending."""
    box: dict[int, tuple[int, int, int, int]]
    """Kept label -> its (x, y, w, h) box."""
    chroma: dict[int, np.ndarray]
    """Kept label -> (3,) chromaticity of its mean colour."""
    apart: set[frozenset] = dataclasses.field(default_factory=set)
    """Pairs of kept labels split at a neck with no highlight near it (`_split_at_necks`):
    two touching bodies of one colour, never to be joined again."""
    split: set[int] = dataclasses.field(default_factory=set)
    """Kept labels that came out of a neck split (their regions carry a caveat)."""


@dataclasses.dataclass
class _Highlights:
    """The highlight components of the coarse image and the cores they touch."""

    labels: np.ndarray
    """(h, w) int32 component labels, 0 where not highlight."""
    stats: np.ndarray
    """OpenCV's component statistics (x, y, w, h, area) per label."""
    touching: dict[int, list[int]]
    """Highlight label -> the kept cores within link_reach_px of it (ascending; empty when it
    is near dropped cores only), for every highlight near a core, in ascending label order."""
    glare: np.ndarray
    """(h, w) bool: the highlights too big to be a body's glint (glare on the slab)."""

    def box(self, k: int) -> tuple[int, int, int, int]:
        """(x, y, w, h) box of highlight k."""
        return tuple(int(v) for v in self.stats[k, :4])


class _DisjointSets:
    """Union-find over core labels (path halving): which cores are one body so far."""

    def __init__(self, items: list[int]):
        self.parent = {i: i for i in items}

    def find(self, i: int) -> int:
        """The representative (root) of i's set."""
        parent = self.parent
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def join(self, i: int, j: int) -> None:
        """Puts j's set under the root of i's."""
        root = self.find(i)
        self.parent[self.find(j)] = root

    def members(self, items: list[int]) -> dict[int, list[int]]:
        """Root -> its items, in the order of items (roots in the order of their first item)."""
        out: dict[int, list[int]] = {}
        for i in items:
            out.setdefault(self.find(i), []).append(i)
        return out


@dataclasses.dataclass(frozen=True)
class _Closing:
    """The morphological closing that joins a body's parts: it bridges the thin unclassified
    bands between a core and its highlight (pale, slab-like tones on the way from body colour
    to white) and cracks up to merge_gap_px."""

    gap_px: int
    kernel: np.ndarray

    @staticmethod
    def for_gap(merge_gap_px: int) -> "_Closing":
        gap = max(merge_gap_px, _MIN_CLOSING_GAP_PX)
        return _Closing(gap_px=gap, kernel=_square_kernel(gap))

    def apply(self, mask: np.ndarray) -> np.ndarray:
        """uint8 closing of a bool mask (OpenCV's default border)."""
        return cv2.morphologyEx(mask.view(np.uint8), cv2.MORPH_CLOSE, self.kernel)

    def apply_padded(self, mask: np.ndarray) -> np.ndarray:
        """bool closing of a bool mask with zeros beyond its edge (the window edge does not
        get in the way)."""
        pad = self.gap_px + 1
        padded = cv2.copyMakeBorder(
            mask.view(np.uint8), pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0
        )
        closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, self.kernel)
        return closed[pad:-pad, pad:-pad] > 0


def _group_cores(
    small: np.ndarray,
    core: np.ndarray,
    hl: np.ndarray,
    slab: np.ndarray,
    bg: _Background,
    cfg: ImprovedProposalConfig,
) -> tuple[list[_Group], set[frozenset], np.ndarray]:
    """Bodies at the coarse scale: body-colour components ("cores") joined by highlights.

    small: the coarse image; core, hl: uint8 masks of its body-colour and highlight pixels;
    slab: bool mask of its plain slab. Two cores of similar mean chromaticity become one body
    if a highlight component touches both (within link_reach_px), or if they come within
    merge_gap_px of each other, and in either case the union (with the highlight) is convex
    enough (convexity >= merge_min_solidity): a streak that cuts a disc joins its halves, a
    bright slab patch between two bodies does not. A highlight pixel joins a body only inside
    the (grown) convex hull of the body's cores and linking highlights, so a bright slab patch
    next to a body does not stretch its box (`_body_group`).
    """
    cores = _label_cores(small, core, hl, bg, cfg)
    if not cores.kept:
        return [], set(), slab
    highlights = _label_highlights(core, hl, cores, reach_px=cfg.link_reach_px)
    slab = slab | highlights.glare  # glare lies on the slab: the convexity tests count it so
    closing = _Closing.for_gap(cfg.merge_gap_px)
    convex = functools.partial(
        _convex_union,
        cores,
        highlights,
        slab=slab,
        closing=closing,
        min_solidity=cfg.merge_min_solidity,
    )
    sets = _DisjointSets(cores.kept)
    cut = functools.partial(_cuts_between, cores, highlights, slab=slab, reach_px=cfg.link_reach_px)
    links = _join_across_highlights(
        cores, highlights, sets, convex, cut, max_chroma_distance=cfg.link_max_chroma_distance
    )
    _join_across_gaps(
        cores,
        sets,
        convex,
        gap_px=cfg.merge_gap_px,
        max_chroma_distance=cfg.merge_max_chroma_distance,
    )
    groups = _bodies(cores, highlights, sets, links=links, slab=slab, closing=closing, cfg=cfg)
    occluder = _occluders(small, bg)
    for k, group in enumerate(groups):
        if _next_to(group, occluder, reach_px=cfg.link_reach_px):
            caveat = (
                _OCCLUDER_CAVEAT if group.caveat is None else f"{group.caveat}; {_OCCLUDER_CAVEAT}"
            )
            groups[k] = dataclasses.replace(group, caveat=caveat)
    return groups, cores.apart, slab


_OCCLUDER_CAVEAT = "next to an occluder: an instrument may hide part of it or cut it in two"
"""`Region.caveat` of a region beside a dark occluder (the method does not join a body's
parts across one: tried, it joined different bodies more often than it mended one)."""


def _next_to(group: "_Group", mask: np.ndarray, *, reach_px: int) -> bool:
    """Whether any pixel of a (coarse) mask lies within reach_px of the group's mask."""
    (x, y), (gh, gw) = group.origin, group.mask.shape
    h, w = mask.shape
    x0, y0 = max(x - reach_px, 0), max(y - reach_px, 0)
    x1, y1 = min(x + gw + reach_px, w), min(y + gh + reach_px, h)
    grown = np.zeros((y1 - y0, x1 - x0), np.uint8)
    grown[y - y0 : y - y0 + gh, x - x0 : x - x0 + gw] = group.mask
    grown = cv2.dilate(grown, _square_kernel(reach_px))
    return bool(np.any(grown & mask[y0:y1, x0:x1]))


def _occluders(small: np.ndarray, bg: _Background) -> np.ndarray:
    """(h, w) uint8: dark, colourless pixels (an instrument shaft over the phantom): HSV value
    below _OCCLUDER_DARKNESS of the fitted slab brightness, saturation at most
    _OCCLUDER_MAX_SATURATION."""
    h, w = small.shape[:2]
    slab_value = _value_grid(bg.value_coeffs, h, w)
    vmax = small.max(axis=2).astype(np.float32)
    vmin = small.min(axis=2).astype(np.float32)
    dark = vmax < _OCCLUDER_DARKNESS * slab_value
    neutral = vmax - vmin <= _OCCLUDER_MAX_SATURATION * (vmax + _DENOMINATOR_OFFSET)
    return (dark & neutral).view(np.uint8)


_OCCLUDER_DARKNESS = 0.35
"""A pixel this much darker than the slab there may be an occluder (the bodies' shaded walls
are darker still only at their foot; chosen by hand)."""

_OCCLUDER_MAX_SATURATION = 0.35
"""HSV saturation (0..1) above which a dark pixel is a body's shaded colour, not an occluder."""


def _bodies(
    cores: _Cores,
    highlights: _Highlights,
    sets: _DisjointSets,
    *,
    links: list[tuple[int, int, int]],
    slab: np.ndarray,
    closing: _Closing,
    cfg: ImprovedProposalConfig,
) -> list[_Group]:
    """One group per set of joined cores (`_body_group`), in the order of their first core,
    given the highlight links made (core, core, highlight); glints are left out."""
    linking = _highlights_by_root(((i, k) for i, _, k in links), sets)
    adjacent = _highlights_by_root(
        ((c, k) for k, near in highlights.touching.items() for c in near), sets
    )
    groups = []
    for root, members in sets.members(cores.kept).items():
        hls = sorted(adjacent.get(root, ()))
        exclusive = {k for k in hls if all(sets.find(c) == root for c in highlights.touching[k])}
        group = _body_group(
            cores,
            highlights,
            members,
            link=sorted(linking.get(root, ())),
            hls=hls,
            exclusive=exclusive,
            slab=slab,
            closing=closing,
            cfg=cfg,
        )
        if group is not None:
            caveat = _SPLIT_CAVEAT if cores.split & set(members) else None
            groups.append(dataclasses.replace(group, cores=frozenset(members), caveat=caveat))
    return groups


_SPLIT_CAVEAT = "split from a touching body of its colour at a neck"
"""`Region.caveat` of a region cut out of a core at a neck (`_split_at_necks`)."""


def _kept_apart(a: "_Group", b: "_Group", apart: set[frozenset]) -> bool:
    """Whether two groups hold cores that a neck split keeps apart."""
    return any(frozenset((i, j)) in apart for i in a.cores for j in b.cores)


def _label_cores(
    small: np.ndarray,
    core: np.ndarray,
    hl: np.ndarray,
    bg: _Background,
    cfg: ImprovedProposalConfig,
) -> _Cores:
    """Connected components (8-connected) of the body-colour mask within one hue class
    (`_hue_classes`: bodies of different colours that touch, or a vessel across a body, are
    different cores), with the box and mean chromaticity of each one big enough to count
    (smaller ones are noise)."""
    h, w = core.shape
    classes = _hue_classes(small, core, chroma=bg.chroma)
    count, labels, stats = _components_by_class(core, classes)
    if _remove_thin_parts(labels, stats, count, classes):
        count, labels, stats = _components_by_class(labels > 0, classes * (labels > 0))
    min_core = _MIN_CORE_SHARE * cfg.min_area_fraction * h * w
    count, labels, stats, apart, split = _split_at_necks(
        labels, stats, count, highlight=hl, min_area=max(min_core, 1)
    )
    kept = [i for i in range(1, count) if stats[i, cv2.CC_STAT_AREA] >= max(min_core, 1)]
    box = {i: tuple(int(v) for v in stats[i, :4]) for i in kept}
    chroma = {}
    for i in kept:
        x, y, bw, bh = box[i]
        m = (labels[y : y + bh, x : x + bw] == i).view(np.uint8)
        chroma[i] = _mean_chromaticity(small[y : y + bh, x : x + bw], m)
    kept_set = set(kept)
    apart = {pair for pair in apart if pair <= kept_set}
    return _Cores(
        labels=labels,
        count=count,
        kept=kept,
        box=box,
        chroma=chroma,
        apart=apart,
        split=split & kept_set,
    )


def _remove_thin_parts(
    labels: np.ndarray, stats: np.ndarray, count: int, classes: np.ndarray
) -> bool:
    """Removes, in place (labels set to 0), the long thin parts of every core: what an
    opening by a disc of _THIN_SHARE of the core's largest inscribed radius takes away, where
    that is a long piece (more than _THIN_MAX_PIECE times the disc's area: a vessel running
    into a body), not a short one (a star's tip, a triangle's corner). Returns whether
    anything was removed (then the cores must be labelled again)."""
    changed = False
    for i in range(1, count):
        x, y, bw, bh = (int(v) for v in stats[i, :4])
        window = labels[y : y + bh, x : x + bw]
        m = (window == i).astype(np.uint8)
        padded = cv2.copyMakeBorder(m, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
        t = int(_THIN_SHARE * _inscribed_radius(m))
        if t < _THIN_MIN_RADIUS_PX:
            continue
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * t + 1, 2 * t + 1))
        opened = cv2.morphologyEx(padded, cv2.MORPH_OPEN, disc)[1:-1, 1:-1]
        residual = (m > 0) & (opened == 0)
        if not residual.any():
            continue
        n, pieces, piece_stats, _ = cv2.connectedComponentsWithStats(residual.view(np.uint8), 8)
        long = [
            k
            for k in range(1, n)
            if piece_stats[k, 4] > _THIN_MAX_PIECE * np.pi * t * t
            and _inscribed_radius(_piece(pieces, piece_stats, k)) <= _THIN_PIECE_RADIUS_SHARE * t
        ]
        if long:
            window[np.isin(pieces, long)] = 0
            changed = True
    return changed


def _piece(labels: np.ndarray, stats: np.ndarray, k: int) -> np.ndarray:
    """uint8 mask of component k in its box (OpenCV statistics)."""
    x, y, bw, bh = (int(v) for v in stats[k, :4])
    return (labels[y : y + bh, x : x + bw] == k).view(np.uint8)


_THIN_PIECE_RADIUS_SHARE = 0.5
"""...and only if the piece is thin against the opening disc (its largest inscribed radius at
most this share of the disc's): a vessel (a few coarse pixels wide), not a sliver of a body
(a triangle's side beyond a highlight streak) that is just too thin for the disc (chosen on
the hard-proposals design seeds)."""

_THIN_SHARE = 0.4
"""Radius, as a share of a core's largest inscribed radius, of the disc whose opening finds
its thin parts (a vessel is far thinner than the body it runs into; a strip alone is as thick
as itself)."""

_THIN_MIN_RADIUS_PX = 2
"""coarse pixels: cores whose opening disc would be smaller are left alone."""

_THIN_MAX_PIECE = 3.0
"""A thin part is removed if its area exceeds this many times the opening disc's: a vessel's
run, not a tip or a corner (chosen by hand on the design seeds)."""


def _split_at_necks(
    labels: np.ndarray,
    stats: np.ndarray,
    count: int,
    *,
    highlight: np.ndarray,
    min_area: float,
):
    """Splits every core that is two or more convex blobs joined at necks (touching or
    overlapping bodies of one colour). The core with the highlight pixels inside its convex
    hull (a body's glints and streaks) and its holes filled is tested: if it is not convex
    (solidity below _SPLIT_MAX_SOLIDITY), its distance transform's parts above _NECK_SHARE of
    the maximum are the blobs' middles; each pixel goes to the nearest middle, and if every
    part is convex (solidity at least _SPLIT_PART_SOLIDITY: not the arms of a star) the core
    is split and its parts kept apart. Returns (count, labels, stats, apart pairs, split
    labels), the new parts appended as new labels."""
    apart: set[frozenset] = set()
    split: set[int] = set()
    new_stats = [stats[i] for i in range(count)]
    for i in range(1, count):
        x, y, bw, bh, area = (int(v) for v in stats[i])
        if area < _NECK_MIN_AREA_FACTOR * min_area:
            continue
        window = labels[y : y + bh, x : x + bw]
        m = (window == i).astype(np.uint8)
        whole = _filled(m | (highlight[y : y + bh, x : x + bw] & _hull_mask(m, grow=0)))
        if _solidity(whole) >= _SPLIT_MAX_SOLIDITY:
            continue
        padded = cv2.copyMakeBorder(whole, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
        dt = cv2.distanceTransform(padded, cv2.DIST_L2, 5)[1:-1, 1:-1]
        n_seeds, seeds = cv2.connectedComponents((dt > _NECK_SHARE * dt.max()).view(np.uint8))
        if n_seeds < 3:
            continue
        nearest = _nearest_seed(seeds)
        blobs = [(nearest == k) & (whole > 0) for k in range(1, n_seeds)]
        if min(_solidity(b.view(np.uint8)) for b in blobs) < _SPLIT_PART_SOLIDITY:
            continue
        parts = [b & (m > 0) for b in blobs]
        if min(int(p.sum()) for p in parts) < min_area:
            continue
        ids = [i]
        for part in parts[1:]:
            window[part] = count
            ids.append(count)
            count += 1
        for k, part in zip(ids, parts, strict=True):
            ys, xs = np.nonzero(part)
            stat = [x + xs.min(), y + ys.min(), np.ptp(xs) + 1, np.ptp(ys) + 1, part.sum()]
            if k == i:
                new_stats[i] = np.array(stat, np.int32)
            else:
                new_stats.append(np.array(stat, np.int32))
        apart.update(frozenset(pair) for pair in itertools.combinations(ids, 2))
        split.update(ids)
    return count, labels, np.array(new_stats), apart, split


def _filled(mask: np.ndarray) -> np.ndarray:
    """uint8 mask with its holes filled (what the outside cannot reach)."""
    padded = cv2.copyMakeBorder(mask, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    outside = padded.copy()
    cv2.floodFill(outside, None, (0, 0), 2)
    return ((outside != 2)[1:-1, 1:-1]).astype(np.uint8)


def _solidity(mask: np.ndarray) -> float:
    """Area over convex-hull area of a uint8 mask (1 for a convex one)."""
    hull = int(np.count_nonzero(_hull_mask(mask, grow=0)))
    return int(np.count_nonzero(mask)) / hull if hull else 0.0


def _nearest_seed(seeds: np.ndarray) -> np.ndarray:
    """(h, w) int32: each pixel's nearest seed component's label (Euclidean)."""
    inverse = (seeds == 0).astype(np.uint8)
    _, nearest = cv2.distanceTransformWithLabels(
        inverse, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_CCOMP
    )
    # DIST_LABEL_CCOMP numbers the zero components itself; map them to the seed labels.
    mapping = np.zeros(int(nearest.max()) + 1, np.int32)
    on_seed = seeds > 0
    mapping[nearest[on_seed]] = seeds[on_seed]
    return mapping[nearest]


_NECK_SHARE = 0.7
"""A core's distance-transform parts above this share of its maximum are the middles of the
blobs it is made of: two discs overlapping by a fifth of their radius still show two; a
star's arms or a strip's length show one (chosen by hand on the design seeds)."""

_SPLIT_MAX_SOLIDITY = 0.93
"""A core (its glints and holes filled) at least this convex is one body, never split: one
body's core is ~0.97 and up, two touching discs ~0.8-0.9 (chosen by hand on the design
seeds)."""

_SPLIT_PART_SOLIDITY = 0.85
"""...and it is split only if every part is at least this convex (two bodies' blobs, not
the arms of a star or the lobes of a blob)."""

_NECK_MIN_AREA_FACTOR = 2.0
"""Only cores with at least this many times the smallest core's area are tested for necks."""


def _hue_classes(small: np.ndarray, core: np.ndarray, *, chroma: np.ndarray) -> np.ndarray:
    """(h, w) int32 hue class of each body-colour pixel (0 elsewhere), found in the frame:
    the circular histogram of the pixels' hue about the slab's chromaticity (the direction
    of rgb / (r + g + b) - slab's; mixing with the slab keeps it) is cut at its deep valleys
    (below _HUE_VALLEY_SHARE of the lower neighbouring peak), so every colour present gets a
    class and no colour table is needed."""
    ys, xs = np.nonzero(core)
    classes = np.zeros(core.shape, np.int32)
    if len(ys) == 0:
        return classes
    rgb = small[ys, xs].astype(np.float32)
    p = rgb / (rgb.sum(axis=1, keepdims=True) + _DENOMINATOR_OFFSET) - chroma[None, :]
    a = (p[:, 0] - p[:, 1]) / np.sqrt(2.0)
    b = (p[:, 0] + p[:, 1] - 2 * p[:, 2]) / np.sqrt(6.0)
    hue = np.mod(np.arctan2(b, a), 2 * np.pi)
    bins = _HUE_BINS
    index = np.minimum((hue / (2 * np.pi) * bins).astype(int), bins - 1)
    histogram = np.bincount(index, minlength=bins).astype(float)
    kernel = np.array([1.0, 2.0, 3.0, 2.0, 1.0])
    smooth = np.convolve(
        np.concatenate([histogram[-2:], histogram, histogram[:2]]), kernel, "valid"
    )
    cuts = _hue_cuts(smooth)
    if len(cuts) < 2:
        classes[ys, xs] = 1
        return classes
    # the class of a bin: how many cuts lie at or below it (cyclically: the last class wraps)
    bin_class = np.searchsorted(np.array(cuts), np.arange(bins), side="right") % len(cuts)
    classes[ys, xs] = bin_class[index] + 1
    return _pale_to_neighbours(classes, ys, xs, weak=np.hypot(a, b) < _PALE_CHROMA)


def _pale_to_neighbours(classes, ys, xs, *, weak) -> np.ndarray:
    """Pale body pixels (chromaticity within _PALE_CHROMA of the slab's: a body's colour
    blended with white or the slab, or a body close to the slab's colour) take the class of
    a strong pixel within _PALE_REACH_PX (the pale tones inside a body belong to it), else a
    class of their own (a body of a colour near the slab's)."""
    if not weak.any():
        return classes
    spread = classes.astype(np.float32)  # OpenCV dilates float32, not int32
    spread[ys[weak], xs[weak]] = 0
    for _ in range(_PALE_REACH_PX):
        spread = np.where(spread > 0, spread, cv2.dilate(spread, _square_kernel(1)))
    reached = spread[ys[weak], xs[weak]].astype(np.int32)
    classes[ys[weak], xs[weak]] = np.where(reached > 0, reached, classes.max() + 1)
    return classes


_PALE_CHROMA = 0.06
"""Chromaticity distance from the slab's under which a body pixel is pale (`_pale_to_neighbours`;
strong colours lie 0.2-0.5 away)."""

_PALE_REACH_PX = 12
"""coarse pixels: how far a strong colour's class reaches into pale pixels next to it."""


def _hue_cuts(smooth: np.ndarray) -> list[int]:
    """Bins (ascending) at which a circular histogram is cut: between two neighbouring peaks
    that hold at least _HUE_MIN_PEAK_SHARE of the histogram's largest bin (smaller bumps are
    the blends at rims and highlights), the lowest bin, if it undercuts the lower peak to
    _HUE_VALLEY_SHARE."""
    n = len(smooth)
    floor = _HUE_MIN_PEAK_SHARE * smooth.max()
    peaks = [
        i
        for i in range(n)
        if smooth[i] >= floor and smooth[i] >= smooth[i - 1] and smooth[i] > smooth[(i + 1) % n]
    ]
    if len(peaks) < 2:
        return []
    cuts = []
    for k, start in enumerate(peaks):
        end = peaks[(k + 1) % len(peaks)]
        span = [(start + j) % n for j in range(1, (end - start) % n or n)]
        if not span:
            continue
        valley = min(span, key=lambda i: smooth[i])
        if smooth[valley] <= _HUE_VALLEY_SHARE * min(smooth[start], smooth[end]):
            cuts.append(valley)
    return sorted(set(cuts))


def _components_by_class(core: np.ndarray, classes: np.ndarray):
    """(count, labels, stats) like OpenCV's connected components (8-connected) of the core
    mask (the pixels with a class > 0), but never joining pixels of different hue classes."""
    labels = np.zeros(core.shape, np.int32)
    stats = [np.zeros(5, np.int32)]
    count = 1
    for c in np.unique(classes[classes > 0]).tolist():
        n, lab, st, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
            (classes == c).view(np.uint8), 8, cv2.CV_32S, cv2.CCL_GRANA
        )
        if n > 1:
            labels[lab > 0] = lab[lab > 0] + (count - 1)
            stats.extend(st[1:])
            count += n - 1
    return count, labels, np.array(stats)


_HUE_BINS = 72
"""Bins (5 degrees each) of the hue histogram that finds the frame's colour classes."""

_HUE_MIN_PEAK_SHARE = 0.02
"""A hue histogram peak counts as a colour if it reaches this share of the highest bin (a
body of a twentieth of the largest one's area, in one colour, still does)."""

_HUE_VALLEY_SHARE = 0.15
"""A hue histogram valley separates two colours if it is at most this share of the lower
of the two peaks beside it (chosen by hand on the design seeds)."""


def _label_highlights(
    core: np.ndarray, hl: np.ndarray, cores: _Cores, *, reach_px: int
) -> _Highlights:
    """Connected components (8-connected) of the highlight mask, and which kept cores each
    touches (within reach_px). A highlight bigger than the biggest core (`_MAX_GLINT_SHARE`)
    is a glare on the slab (a wet slab under the lens light), not a glint on a body: it
    touches no core, so it neither joins bodies nor becomes part of one."""
    _, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
        hl, 8, cv2.CV_32S, cv2.CCL_GRANA
    )
    touching = _cores_near_highlights(core, hl, labels, cores, reach_px=reach_px)
    biggest = max(
        (cores_area for cores_area in (_core_area(cores, i) for i in cores.kept)), default=0
    )
    glare = [
        k for k in range(1, len(stats)) if stats[k, cv2.CC_STAT_AREA] > _MAX_GLINT_SHARE * biggest
    ]
    touching = {k: near for k, near in touching.items() if k not in set(glare)}
    glare_mask = np.isin(labels, glare) if glare else np.zeros(labels.shape, bool)
    return _Highlights(labels=labels, stats=stats, touching=touching, glare=glare_mask)


def _core_area(cores: _Cores, i: int) -> int:
    """Pixels of kept core i."""
    x, y, bw, bh = cores.box[i]
    return int(np.count_nonzero(cores.labels[y : y + bh, x : x + bw] == i))


def _cores_near_highlights(
    core: np.ndarray, hl: np.ndarray, hl_labels: np.ndarray, cores: _Cores, *, reach_px: int
) -> dict[int, list[int]]:
    """Highlight label -> the kept cores within reach_px of one of its pixels (ascending
    labels), for every highlight near some core.

    At each highlight pixel: the largest and the smallest core label within reach (max filters
    of the labels and of their complement, n - label on the cores), so a thin highlight between
    two cores sees both. Pairs are encoded as highlight * n + core for one np.unique.
    """
    n = cores.count
    reach = _square_kernel(reach_px)
    labels_f = cores.labels.astype(np.float32)
    near_max = cv2.dilate(labels_f, reach)
    flipped = np.zeros_like(labels_f)
    cv2.subtract(np.full_like(labels_f, n), labels_f, dst=flipped, mask=core)
    near_min = cv2.dilate(flipped, reach)
    at = np.flatnonzero(hl)  # highlight pixels
    hl_at = hl_labels.reshape(-1)[at].astype(np.int64)
    codes = []
    for near in (near_max.reshape(-1)[at], n - near_min.reshape(-1)[at]):
        sel = (near > 0) & (near < n)
        codes.append(hl_at[sel] * n + near[sel].astype(np.int64))
    touching: dict[int, list[int]] = {}
    for code in np.unique(np.concatenate(codes)).tolist():
        touching.setdefault(code // n, []).append(code % n)
    kept = set(cores.kept)
    return {k: [c for c in near if c in kept] for k, near in touching.items()}


def _convex_union(
    cores: _Cores,
    highlights: _Highlights,
    i: int,
    j: int,
    k: int | None,
    *,
    slab: np.ndarray,
    closing: _Closing,
    min_solidity: float,
) -> bool:
    """Whether cores i and j, with highlight k's part between them if k is not None (not its
    glints on the slab beyond), make a convex enough body once closed: convexity (1 - the plain
    slab share of its hull) >= min_solidity. Bodies are convex: one cut by a streak gives ~1,
    two touching discs ~0.88, so two bodies are not joined through a bright patch."""
    boxes = [cores.box[i], cores.box[j]] + ([highlights.box(k)] if k is not None else [])
    x, y, bw, bh = _union_box(boxes)
    win_core = cores.labels[y : y + bh, x : x + bw]
    m = (win_core == i) | (win_core == j)
    if k is not None:
        between = _hull_mask(m.view(np.uint8), grow=_HULL_MARGIN_PX) > 0
        m |= (highlights.labels[y : y + bh, x : x + bw] == k) & between
    return _convexity(closing.apply(m), slab[y : y + bh, x : x + bw]) >= min_solidity


def _join_across_highlights(
    cores: _Cores,
    highlights: _Highlights,
    sets: _DisjointSets,
    convex: Callable[[int, int, int | None], bool],
    cut: Callable[[int, int, int], bool],
    *,
    max_chroma_distance: float,
) -> list[tuple[int, int, int]]:
    """Joins every two cores (of different bodies so far) that one highlight touches, when
    their colours are within max_chroma_distance and their union with the highlight is convex
    (`convex(i, j, k)`): the halves of a body a streak cuts. Returns the links made, (core,
    core, highlight)."""
    links = []
    for k, near in highlights.touching.items():
        for i, j in itertools.combinations(near, 2):
            if (
                frozenset((i, j)) not in cores.apart
                and sets.find(i) != sets.find(j)
                and _chroma_distance(cores.chroma[i], cores.chroma[j]) <= max_chroma_distance
                and (convex(i, j, k) or cut(i, j, k))
            ):
                sets.join(i, j)
                links.append((i, j, k))
    return links


def _cuts_between(
    cores: _Cores,
    highlights: _Highlights,
    i: int,
    j: int,
    k: int,
    *,
    slab: np.ndarray,
    reach_px: int,
) -> bool:
    """Whether highlight k lies between cores i and j like a streak that cuts one body in two
    (a non-convex body, a star, that the convexity test cannot join): of the pixels within
    reach_px around the highlight, at most _CUT_MAX_SLAB_SHARE are plain slab (a glint on the
    slab between two bodies is ringed by slab) and each core holds at least _CUT_MIN_SIDE_SHARE
    (the streak runs between them, not into one at a corner)."""
    x, y, bw, bh = _union_box([cores.box[i], cores.box[j], highlights.box(k)])
    h, w = cores.labels.shape
    x0, y0 = max(x - reach_px, 0), max(y - reach_px, 0)
    x1, y1 = min(x + bw + reach_px, w), min(y + bh + reach_px, h)
    hl = (highlights.labels[y0:y1, x0:x1] == k).view(np.uint8)
    ring = (cv2.dilate(hl, _square_kernel(max(reach_px, 1))) > 0) & (hl == 0)
    n_ring = int(np.count_nonzero(ring))
    if n_ring == 0:
        return False
    win_core = cores.labels[y0:y1, x0:x1]
    on_slab = np.count_nonzero(ring & slab[y0:y1, x0:x1]) / n_ring
    side_i = np.count_nonzero(ring & (win_core == i)) / n_ring
    side_j = np.count_nonzero(ring & (win_core == j)) / n_ring
    return on_slab <= _CUT_MAX_SLAB_SHARE and min(side_i, side_j) >= _CUT_MIN_SIDE_SHARE


_CUT_MAX_SLAB_SHARE = 0.3
"""Most plain slab around a highlight that cuts a body: only where the streak leaves the body
(chosen on the hard-proposals design seeds)."""

_CUT_MIN_SIDE_SHARE = 0.2
"""Least share of the ring around a cutting highlight that each of the two parts holds."""


def _join_across_gaps(
    cores: _Cores,
    sets: _DisjointSets,
    convex: Callable[[int, int, int | None], bool],
    *,
    gap_px: int,
    max_chroma_distance: float,
) -> None:
    """Joins every two cores (of different bodies so far) whose boxes come within gap_px,
    when their colours are within max_chroma_distance and their union is convex (a crack
    through one body); nothing when gap_px is 0."""
    if gap_px <= 0:
        return
    for i, j in itertools.combinations(cores.kept, 2):
        if _apart(_corners(cores.box[i]), _corners(cores.box[j]), gap_px):
            continue
        if (
            frozenset((i, j)) not in cores.apart
            and sets.find(i) != sets.find(j)
            and _chroma_distance(cores.chroma[i], cores.chroma[j]) <= max_chroma_distance
            and convex(i, j, None)
        ):
            sets.join(i, j)


def _highlights_by_root(pairs, sets: _DisjointSets) -> dict[int, set[int]]:
    """Body root -> the highlights of (core, highlight) pairs whose core is in that body."""
    out: dict[int, set[int]] = {}
    for c, k in pairs:
        out.setdefault(sets.find(c), set()).add(k)
    return out


def _body_group(
    cores: _Cores,
    highlights: _Highlights,
    members: list[int],
    *,
    link: list[int],
    hls: list[int],
    exclusive: set[int],
    slab: np.ndarray,
    closing: _Closing,
    cfg: ImprovedProposalConfig,
) -> _Group | None:
    """One body's coarse mask and highlight hull, from its cores (members), the highlights
    that linked them (link) and every highlight near them (hls; exclusive: those near no other
    body): the parts joined, the hull filled (bodies are convex), then the highlights on it,
    which a body's colour pixels miss. None when fewer than min_body_share of its pixels are
    body colour (a glint on the slab, not a body)."""
    boxes = [cores.box[c] for c in members] + [highlights.box(k) for k in hls]
    x, y, bw, bh = _union_box(boxes)
    win_hl = highlights.labels[y : y + bh, x : x + bw]
    win_slab = slab[y : y + bh, x : x + bw]
    body = _label_in(cores.labels[y : y + bh, x : x + bw], members)
    n_core_px = int(np.count_nonzero(body))
    if _elongation(body) > _MAX_ELONGATION:
        return None  # a vessel, not a body
    body = _join_parts(body, win_hl, link=link, several=len(members) > 1, closing=closing)
    body = _fill_convex_hull(body, win_slab)
    hull = _highlight_hull(body, cfg)
    mask = _with_highlights(
        body,
        hull,
        win_hl,
        hls=hls,
        exclusive=exclusive,
        slab=win_slab,
        max_slab_share=cfg.highlight_max_slab_share,
    )
    if n_core_px < cfg.min_body_share * np.count_nonzero(mask):
        return None
    return _cropped_group(mask, hull, origin=(x, y))


def _join_parts(
    body: np.ndarray, win_hl: np.ndarray, *, link: list[int], several: bool, closing: _Closing
) -> np.ndarray:
    """A body's cores (bool mask) with the pixels of its linking highlights inside the cores'
    hull, closed when it has several cores (the bands and cracks between the parts)."""
    if link:
        hull = _hull_mask(body.view(np.uint8), grow=_HULL_MARGIN_PX) > 0
        body |= _label_in(win_hl, link) & hull
    if several:
        body = closing.apply_padded(body)
    return body


def _with_highlights(
    body: np.ndarray,
    hull: np.ndarray,
    win_hl: np.ndarray,
    *,
    hls: list[int],
    exclusive: set[int],
    slab: np.ndarray,
    max_slab_share: float,
) -> np.ndarray:
    """The body's mask with its highlights: the pixels of the highlights near it (hls) inside
    its grown hull, and whole, a highlight of this body alone (exclusive) that reaches beyond
    the hull (a corner or a rim under the highlight) if it completes a convex outline (the hull
    grows by at most max_slab_share of plain slab) and is no bigger than the body
    (`_MAX_GLINT_SHARE`). A bright patch beside the body does not."""
    mask = body.copy()
    if not hls:
        return mask
    mask |= _label_in(win_hl, hls) & (hull > 0)
    beyond = set(np.unique(win_hl[hull == 0]).tolist()) & exclusive
    body_px = int(np.count_nonzero(body))
    for k in sorted(beyond):
        comp = win_hl == k
        if (
            np.count_nonzero(comp) <= _MAX_GLINT_SHARE * body_px
            and _growth_slab_share(mask, comp, slab) <= max_slab_share
        ):
            mask |= comp
    return mask


_MAX_GLINT_SHARE = 1.0
"""A highlight beyond a body's hull joins it whole only if it has at most this share of the
body's pixels: a glint on a body is smaller than the body, a glare on a wet slab is not."""


def _cropped_group(mask: np.ndarray, hull: np.ndarray, *, origin: tuple[int, int]) -> _Group:
    """The group of a window's mask and hull (window at origin), cropped to the mask (the
    highlight boxes may reach beyond the hull)."""
    ys, xs = np.nonzero(mask)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    x, y = origin
    return _Group(
        origin=(x + int(x0), y + int(y0)),
        mask=mask[y0:y1, x0:x1].view(np.uint8),
        hull=hull[y0:y1, x0:x1],
    )


# ----------------------------------------------------------------------------- fragments


def _absorb_fragments(
    small: np.ndarray,
    groups: list[_Group],
    slab: np.ndarray,
    cfg: ImprovedProposalConfig,
    apart: set[frozenset] = frozenset(),
) -> list[_Group]:
    """Merges fragments into the body they belong to, or drops them.

    A group is a fragment of a bigger one nearby (boxes within fragment_reach_px) if joining it
    completes a convex body: what the bigger group's hull gains takes in at most
    highlight_max_slab_share of plain slab (a corner cut off by a highlight's pale rim, the far
    side of a streak). It must be of similar colour (link_max_chroma_distance) unless it is
    tiny (at most fragment_max_share of the bigger group's pixels; such pieces are whitish or
    pale). A tiny group that does not join but lies mostly (_CONTAINED_SHARE of its pixels)
    inside the bigger group's box is dropped (containment); anything else stays a region of
    its own. Smallest groups first, each tried against the biggest first.
    """
    n = len(groups)
    if n < 2:
        return groups
    area = [int(np.count_nonzero(g.mask)) for g in groups]
    chroma = [_mean_chromaticity(_window(small, g), g.mask) for g in groups]
    alive = [True] * n
    for a in sorted(range(n), key=lambda i: area[i]):
        for b in sorted(range(n), key=lambda i: -area[i]):
            if b == a or not alive[b] or area[b] <= area[a]:
                continue
            if _kept_apart(groups[a], groups[b], apart):
                continue
            if _apart(_group_corners(groups[a]), _group_corners(groups[b]), cfg.fragment_reach_px):
                continue
            tiny = area[a] <= cfg.fragment_max_share * area[b]
            if not tiny and _chroma_distance(chroma[a], chroma[b]) > cfg.link_max_chroma_distance:
                continue
            ma, mb, (x0, y0, x1, y1) = _pair_window(groups[a], groups[b])
            win_slab = slab[y0:y1, x0:x1]
            if _growth_slab_share(mb, ma, win_slab) <= cfg.highlight_max_slab_share:
                merged = _merged_group(ma, mb, win_slab, origin=(x0, y0), cfg=cfg)
                groups[b] = dataclasses.replace(
                    merged, cores=groups[a].cores | groups[b].cores, caveat=groups[b].caveat
                )
                area[b] = int(np.count_nonzero(groups[b].mask))
                alive[a] = False
                break
            bx0, by0, bx1, by1 = _group_corners(groups[b])
            inside = np.count_nonzero(ma[by0 - y0 : by1 - y0, bx0 - x0 : bx1 - x0])
            if tiny and inside >= _CONTAINED_SHARE * area[a]:
                alive[a] = False
                break
    return [g for g, keep in zip(groups, alive, strict=True) if keep]


def _window(image: np.ndarray, group: _Group) -> np.ndarray:
    """The part of a coarse image under a group's window."""
    (x, y), (gh, gw) = group.origin, group.mask.shape
    return image[y : y + gh, x : x + gw]


def _group_corners(group: _Group) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1), x1 and y1 exclusive, of a group's window."""
    (x, y), (gh, gw) = group.origin, group.mask.shape
    return x, y, x + gw, y + gh


def _pair_window(a: _Group, b: _Group) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int, int]]:
    """(a's mask, b's mask, window): both groups' masks (bool) in the window of their joint
    box, window = (x0, y0, x1, y1), x1 and y1 exclusive."""
    ax0, ay0, ax1, ay1 = _group_corners(a)
    bx0, by0, bx1, by1 = _group_corners(b)
    x0, y0, x1, y1 = min(ax0, bx0), min(ay0, by0), max(ax1, bx1), max(ay1, by1)
    ma = np.zeros((y1 - y0, x1 - x0), bool)
    mb = np.zeros_like(ma)
    ma[ay0 - y0 : ay1 - y0, ax0 - x0 : ax1 - x0] = a.mask > 0
    mb[by0 - y0 : by1 - y0, bx0 - x0 : bx1 - x0] = b.mask > 0
    return ma, mb, (x0, y0, x1, y1)


def _merged_group(
    ma: np.ndarray,
    mb: np.ndarray,
    slab: np.ndarray,
    *,
    origin: tuple[int, int],
    cfg: ImprovedProposalConfig,
) -> _Group:
    """The group of two masks in one window (at origin) joined into one convex body."""
    union = _fill_convex_hull(ma | mb, slab)
    return _Group(origin=origin, mask=union.view(np.uint8), hull=_highlight_hull(union, cfg))


# ----------------------------------------------------------------------------- refinement


def _upsample_window(
    coarse: np.ndarray, origin: tuple[int, int], f: int, shape: tuple[int, int]
) -> tuple[np.ndarray, tuple[int, int]]:
    """(uint8 full-resolution mask, (x0, y0)) of a coarse box-cropped mask, padded by one coarse
    pixel and clipped to the image; the rows/columns beyond (H // f) f, (W // f) f copy the last
    coarse row/column."""
    H, W = shape
    x, y = origin
    ch, cw = coarse.shape
    padded = np.zeros((ch + 2, cw + 2), np.uint8)
    padded[1 : 1 + ch, 1 : 1 + cw] = coarse
    X0, Y0 = (x - 1) * f, (y - 1) * f  # full-resolution origin of the padded window
    up = cv2.resize(padded, ((cw + 2) * f, (ch + 2) * f), interpolation=cv2.INTER_NEAREST)
    cx0, cy0 = max(X0, 0), max(Y0, 0)
    cx1, cy1 = min(X0 + up.shape[1], W), min(Y0 + up.shape[0], H)
    if x + cw >= W // f:
        cx1 = W
    if y + ch >= H // f:
        cy1 = H
    mask = np.zeros((cy1 - cy0, cx1 - cx0), np.uint8)
    sub = up[cy0 - Y0 : cy1 - Y0, cx0 - X0 : cx1 - X0]
    mask[: sub.shape[0], : sub.shape[1]] = sub
    if sub.shape[1] < mask.shape[1]:
        mask[: sub.shape[0], sub.shape[1] :] = sub[:, -1:]
    if sub.shape[0] < mask.shape[0]:
        mask[sub.shape[0] :, :] = mask[sub.shape[0] - 1 : sub.shape[0], :]
    return mask, (cx0, cy0)


def _refine_bands(
    image_rgb: np.ndarray,
    windows: list[tuple[np.ndarray, tuple[int, int]]],
    allowed: list[np.ndarray],
    f: int,
    bg: _Background,
    bright_level: np.ndarray,
    cfg: ImprovedProposalConfig,
) -> None:
    """Re-classifies, at full resolution and in place, the band of +-f pixels around each
    window's coarse outline (all windows' band pixels in one vectorised pass). Highlight
    pixels count only inside the window's ``allowed`` mask (the body's grown hull)."""
    inners, points, hl_ok = _outline_bands(windows, allowed, f)
    counts = [len(p) for p in points]
    if sum(counts) == 0:
        return
    allp = np.concatenate(points)
    body, highlight = _classify_points(image_rgb, allp, f, bg, bright_level, cfg)
    keep = body | (highlight & np.concatenate(hl_ok))
    despeckle = _square_kernel(_DESPECKLE_RADIUS_PX)
    start = 0
    for i, ((_, (x0, y0)), inner, n) in enumerate(zip(windows, inners, counts, strict=True)):
        sel = keep[start : start + n]
        p = allp[start : start + n][sel]
        start += n
        inner[p[:, 1] - y0, p[:, 0] - x0] = 1
        windows[i] = (cv2.morphologyEx(inner, cv2.MORPH_OPEN, despeckle), (x0, y0))


def _outline_bands(
    windows: list[tuple[np.ndarray, tuple[int, int]]], allowed: list[np.ndarray], f: int
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Per window: (the mask eroded by f, the image pixels (N, 2) (x, y) of the band between
    the mask dilated and eroded by f, whether each lies inside the window's allowed mask)."""
    kernel = _square_kernel(f)
    inners, points, hl_ok = [], [], []
    for (mask, (x0, y0)), allow in zip(windows, allowed, strict=True):
        outer = cv2.dilate(mask, kernel)
        inner = cv2.erode(mask, kernel, borderType=cv2.BORDER_REPLICATE)
        nz = cv2.findNonZero(cv2.subtract(outer, inner))
        inners.append(inner)
        local = np.empty((0, 2), np.int32) if nz is None else nz.reshape(-1, 2)
        hl_ok.append(allow[local[:, 1], local[:, 0]] > 0)
        points.append(local + np.array([x0, y0], np.int32))
    return inners, points, hl_ok


def _classify_points(
    image_rgb: np.ndarray,
    points: np.ndarray,
    f: int,
    bg: _Background,
    bright_level: np.ndarray,
    cfg: ImprovedProposalConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """(body, highlight) (N,) bool of the full-resolution pixels (N, 2) (x, y), against the
    coarse image's bright_level (the slab brightness is smooth: its value at the enclosing
    coarse pixel is enough)."""
    W = image_rgb.shape[1]
    pixels = np.take(image_rgb.reshape(-1, 3), points[:, 1] * W + points[:, 0], axis=0)
    h, w = bright_level.shape
    coarse_index = np.minimum(points[:, 1] // f, h - 1) * w + np.minimum(points[:, 0] // f, w - 1)
    return _classify(pixels, np.take(bright_level, coarse_index), bg, cfg)
