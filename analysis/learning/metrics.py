"""Evaluation (paper section VI): MSE, box accuracy, rank accuracy, learning curves.

Boxes are ``(x, y, w, h)`` pixels (as `Region.box`); ground truth is one (H, W) bool mask per
foreign body. Definitions (the paper gives them in words; these are ours, precisely):

**Box accuracy.** "An object's viewpoint is accurate if the object has one unique bounding box
that encompasses the entire object." With b's mask M_b and its tight box G_b:

* a box B *encompasses* b if it contains at least ``min_coverage`` (98 %) of M_b's pixels
  (the entire body, up to anti-aliased rim pixels) **and** IoU(B, G_b) >= ``min_iou`` (0.5), so
  a box spanning several bodies or half the image does not count (`box_accuracy_at` reports
  it at several thresholds, `BOX_IOU_LEVELS`: 0.5 and 0.7);
* b is *correctly boxed* if exactly one box encompasses it **and** no other box holds
  ``fragment_share`` (20 %) or more of M_b's pixels. A body split by a highlight into two boxes
  fails (neither box holds 98 %), and so does a body with a whole box plus a fragment box.

Per demonstration: the share of its bodies correctly boxed; `box_accuracy` averages that over
demonstrations (the paper: "percentage of foreign objects in a demonstration with accurate
bounding boxes, averaged over the total number of demonstrations").

**Rank accuracy.** Each target body (one the expert was told to centre on) is assigned the box
with the largest overlap with its mask (the most target pixels inside the box; ties: the
higher IoU with the target's tight box). A target whose mask no box touches has no box: the
demonstration fails. When the distractors' masks are given (the protocol always gives them),
each distractor is assigned the best of the boxes left over in the same way, and a distractor
left without a box fails the demonstration too: one box over a target and a distractor, or a
distractor the proposals missed, leaves nothing to rank it against, so it is no evidence of
ranking. The demonstration is correct if every target's box scores strictly above every box
not assigned to a target. `rank_accuracy` is the share of correct demonstrations.

**Chance level** of rank accuracy (`chance_rank_correct`): the probability that a uniformly
random order of a demonstration's boxes ranks it correctly, 1 / C(n, t) for n boxes of which
t are the targets' (0 when the demonstration fails whatever the scores).

**Learning curves** (figures 6, 7, 9): for each training-set size, the model is refitted on
``n_resamples`` random subsets (without replacement) of the training set and its MSE on the
subset and on the fixed test set is averaged.
"""

import dataclasses
import io
import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from dwellcam.analysis.common.files import write_atomically
from dwellcam.analysis.learning.ranker import checked_fits, make_pipeline


def mse(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Mean squared error."""
    y_true = np.asarray(y_true, dtype=float).reshape(-1)
    y_pred = np.asarray(y_pred, dtype=float).reshape(-1)
    if y_true.shape != y_pred.shape or y_true.size == 0:
        raise ValueError(f"mse needs equal, non-empty shapes, got {y_true.shape}, {y_pred.shape}")
    return float(np.mean((y_true - y_pred) ** 2))


# ----------------------------------------------------------------------------- boxes


@dataclasses.dataclass(frozen=True)
class BoxMatchConfig:
    min_coverage: float = 0.98
    min_iou: float = 0.5
    fragment_share: float = 0.2


def as_boxes(boxes) -> np.ndarray:
    """(N, 4) int array from Regions (anything with .box) or (x, y, w, h) rows."""
    rows = [b.box if hasattr(b, "box") else b for b in boxes]
    array = np.asarray(rows, dtype=np.int64).reshape(-1, 4)
    if np.any(array[:, 2:] < 1):
        raise ValueError("boxes must have w, h >= 1")
    return array


def mask_bounding_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        raise ValueError("an empty ground-truth mask has no box")
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


def box_iou(a, b) -> float:
    ax, ay, aw, ah = (int(v) for v in a)
    bx, by, bw, bh = (int(v) for v in b)
    iw = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    ih = max(0, min(ay + ah, by + bh) - max(ay, by))
    inter = iw * ih
    return inter / float(aw * ah + bw * bh - inter)


def pixels_inside(mask: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(N,) number of the mask's pixels inside each box (via an integral image of the
    mask's bounding rectangle only: a body covers a small part of a 1080p mask, and the
    count outside that rectangle is zero anyway)."""
    boxes = np.asarray(boxes, dtype=np.int64).reshape(-1, 4)
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    if rows.size == 0:
        return np.zeros(len(boxes), np.int64)
    top, left = int(rows[0]), int(cols[0])
    crop = mask[top : int(rows[-1]) + 1, left : int(cols[-1]) + 1]
    H, W = crop.shape
    integral = np.zeros((H + 1, W + 1), np.int64)
    integral[1:, 1:] = np.cumsum(np.cumsum(crop.astype(np.int64), axis=0), axis=1)
    x0 = np.clip(boxes[:, 0] - left, 0, W)
    y0 = np.clip(boxes[:, 1] - top, 0, H)
    x1 = np.clip(boxes[:, 0] + boxes[:, 2] - left, 0, W)
    y1 = np.clip(boxes[:, 1] + boxes[:, 3] - top, 0, H)
    return integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]


def correctly_boxed(
    boxes, body_masks: Sequence[np.ndarray], *, config: BoxMatchConfig = BoxMatchConfig()
) -> np.ndarray:
    """(n_bodies,) bool: which bodies have one unique box encompassing them (module docstring)."""
    boxes = as_boxes(boxes)
    result = np.zeros(len(body_masks), dtype=bool)
    for i, mask in enumerate(body_masks):
        mask = np.asarray(mask, dtype=bool)
        total = int(mask.sum())
        if total == 0:
            raise ValueError(f"body_masks[{i}] is empty")
        if len(boxes) == 0:
            continue
        share = pixels_inside(mask, boxes) / total
        gt = mask_bounding_box(mask)
        iou = np.array([box_iou(b, gt) for b in boxes])
        encompassing = (share >= config.min_coverage) & (iou >= config.min_iou)
        if np.count_nonzero(encompassing) != 1:
            continue
        others = ~encompassing & (share >= config.fragment_share)
        result[i] = not others.any()
    return result


def demonstration_box_accuracy(boxes, body_masks, *, config=BoxMatchConfig()) -> float:
    """Share of one demonstration's bodies that are correctly boxed."""
    if len(body_masks) == 0:
        raise ValueError("a demonstration without ground-truth bodies has no box accuracy")
    return float(np.mean(correctly_boxed(boxes, body_masks, config=config)))


def box_accuracy(demonstrations: Iterable[tuple], *, config=BoxMatchConfig()) -> float:
    """Mean over demonstrations (boxes, body_masks) of the share of bodies correctly boxed."""
    shares = [demonstration_box_accuracy(b, m, config=config) for b, m in demonstrations]
    if not shares:
        raise ValueError("box_accuracy needs at least one demonstration")
    return float(np.mean(shares))


BOX_IOU_LEVELS = (0.5, 0.7)
"""The IoU thresholds box accuracy is reported at (issue 14: 0.5 passes a box padded by 8 px
on a 41 px disc; 0.7 asks for a tight box)."""


def box_accuracy_at(
    demonstrations: Iterable[tuple],
    *,
    ious: Sequence[float] = BOX_IOU_LEVELS,
    config: BoxMatchConfig = BoxMatchConfig(),
) -> dict[float, float]:
    """{min_iou: box accuracy} of demonstrations (boxes, body_masks), the same matching
    (`config`) at each IoU threshold."""
    demonstrations = list(demonstrations)
    return {
        float(iou): box_accuracy(
            demonstrations, config=dataclasses.replace(config, min_iou=float(iou))
        )
        for iou in ious
    }


# ----------------------------------------------------------------------------- ranking


def assign_boxes(boxes, target_masks: Sequence[np.ndarray]) -> list[int | None]:
    """Index of each target's best box (largest overlap; ties by IoU), None if none touches."""
    boxes = as_boxes(boxes)
    out: list[int | None] = []
    for mask in target_masks:
        mask = np.asarray(mask, dtype=bool)
        if len(boxes) == 0:
            out.append(None)
            continue
        inside = pixels_inside(mask, boxes)
        if inside.max() <= 0:
            out.append(None)
            continue
        gt = mask_bounding_box(mask)
        candidates = np.nonzero(inside == inside.max())[0]
        out.append(int(max(candidates, key=lambda j: box_iou(boxes[j], gt))))
    return out


def target_boxes(
    boxes, target_masks: Sequence[np.ndarray], distractor_masks: Sequence[np.ndarray] | None = None
) -> np.ndarray | None:
    """(N,) bool: the boxes assigned to targets, or None when the demonstration cannot be
    ranked (a target without a box; with distractor masks given, a distractor without a box
    of its own). See the module docstring."""
    boxes = as_boxes(boxes)
    if len(target_masks) == 0:
        raise ValueError("a demonstration without targets has no rank accuracy")
    assigned = assign_boxes(boxes, target_masks)
    if any(a is None for a in assigned):
        return None
    is_target = np.zeros(len(boxes), dtype=bool)
    is_target[list(assigned)] = True
    if distractor_masks is not None and len(distractor_masks):
        left = np.nonzero(~is_target)[0]
        if len(left) == 0:
            return None
        if any(a is None for a in assign_boxes(boxes[left], distractor_masks)):
            return None
    return is_target


def rank_correct(
    boxes,
    scores: np.ndarray,
    target_masks: Sequence[np.ndarray],
    distractor_masks: Sequence[np.ndarray] | None = None,
) -> bool:
    """Every target's box scores strictly above every non-target box (module docstring)."""
    boxes = as_boxes(boxes)
    scores = np.asarray(scores, dtype=float).reshape(-1)
    if scores.shape[0] != len(boxes):
        raise ValueError(f"{scores.shape[0]} scores for {len(boxes)} boxes")
    is_target = target_boxes(boxes, target_masks, distractor_masks)
    if is_target is None:
        return False
    if not (~is_target).any():
        return True
    return bool(scores[is_target].min() > scores[~is_target].max())


def chance_rank_correct(
    boxes,
    target_masks: Sequence[np.ndarray],
    distractor_masks: Sequence[np.ndarray] | None = None,
) -> float:
    """Probability that random scores rank a demonstration correctly (module docstring)."""
    is_target = target_boxes(boxes, target_masks, distractor_masks)
    if is_target is None:
        return 0.0
    return 1.0 / math.comb(len(is_target), int(is_target.sum()))


def rank_accuracy(demonstrations: Iterable[tuple]) -> float:
    """Share of demonstrations (boxes, scores, target_masks[, distractor_masks]) ranked
    correctly."""
    results = [rank_correct(*demo) for demo in demonstrations]
    if not results:
        raise ValueError("rank_accuracy needs at least one demonstration")
    return float(np.mean(results))


def chance_rank_accuracy(demonstrations: Iterable[tuple]) -> float:
    """Expected rank accuracy of random scores over demonstrations (boxes, target_masks[,
    distractor_masks])."""
    results = [chance_rank_correct(*demo) for demo in demonstrations]
    if not results:
        raise ValueError("chance_rank_accuracy needs at least one demonstration")
    return float(np.mean(results))


# ----------------------------------------------------------------------------- learning curves


@dataclasses.dataclass(frozen=True)
class LearningCurve:
    sizes: np.ndarray
    train_mse_mean: np.ndarray
    train_mse_std: np.ndarray
    test_mse_mean: np.ndarray
    test_mse_std: np.ndarray
    n_resamples: int


def learning_curve(
    X_train: np.ndarray,
    y_train: np.ndarray,
    X_test: np.ndarray,
    y_test: np.ndarray,
    *,
    sizes: Sequence[int],
    n_resamples: int = 20,
    fit: Callable[[np.ndarray, np.ndarray], object] | None = None,
    lambda_l2: float = 0.48,
    alpha_l1: float = 0.0,
    seed: int = 0,
) -> LearningCurve:
    """Train / test MSE (mean, std over n_resamples random subsets) per training-set size.

    ``fit(X, y)`` returns a model with ``predict``; by default the scaled elastic net with
    fixed (lambda_l2, alpha_l1) in the paper's units (default: experiment 1's 0.48, 0).
    """
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be >= 1, got {n_resamples}")
    X_train, X_test = np.asarray(X_train, float), np.asarray(X_test, float)
    y_train, y_test = np.asarray(y_train, float), np.asarray(y_test, float)
    n = X_train.shape[0]
    sizes = np.asarray(sorted(int(s) for s in sizes))
    if sizes.size == 0 or sizes[0] < 2 or sizes[-1] > n:
        raise ValueError(f"sizes must lie in 2..{n} (the training set), got {sizes.tolist()}")
    for name, array in (
        ("X_train", X_train),
        ("y_train", y_train),
        ("X_test", X_test),
        ("y_test", y_test),
    ):
        if not np.all(np.isfinite(array)):
            raise ValueError(f"learning_curve: {name} has NaN or inf values")
    if fit is None:

        def fit(X, y):
            return make_pipeline(lambda_l2, alpha_l1, len(y)).fit(X, y)

    rng = np.random.default_rng(seed)
    stats = np.zeros((len(sizes), 4))
    with checked_fits():  # the inputs are checked above
        for k, size in enumerate(sizes):
            train, test = [], []
            for _ in range(n_resamples):
                idx = rng.choice(n, size=size, replace=False)
                model = fit(X_train[idx], y_train[idx])
                train.append(mse(y_train[idx], model.predict(X_train[idx])))
                test.append(mse(y_test, model.predict(X_test)))
            stats[k] = np.mean(train), np.std(train), np.mean(test), np.std(test)
    return LearningCurve(
        sizes=sizes,
        train_mse_mean=stats[:, 0],
        train_mse_std=stats[:, 1],
        test_mse_mean=stats[:, 2],
        test_mse_std=stats[:, 3],
        n_resamples=n_resamples,
    )


def plot_learning_curve(
    curve: LearningCurve,
    path: str | Path,
    *,
    title: str = "",
    paper_test_mse: float | None = None,
) -> Path:
    """Writes a PNG like the paper's figures 6/7/9 (mean +- std bands), atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    fig = Figure(figsize=(6.0, 4.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for mean, std, label, colour in (
        (curve.train_mse_mean, curve.train_mse_std, "training", "tab:blue"),
        (curve.test_mse_mean, curve.test_mse_std, "test", "tab:orange"),
    ):
        ax.plot(curve.sizes, mean, "o-", color=colour, label=f"{label} MSE")
        ax.fill_between(curve.sizes, mean - std, mean + std, color=colour, alpha=0.2)
    if paper_test_mse is not None:
        ax.axhline(paper_test_mse, color="grey", ls="--", label=f"paper test MSE {paper_test_mse}")
    ax.set_xlabel("training set size (candidate viewpoints)")
    ax.set_ylabel("mean squared error")
    ax.set_title(title or f"learning curve ({curve.n_resamples} re-samples per size)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png")
    return write_atomically(path, png.getvalue())
