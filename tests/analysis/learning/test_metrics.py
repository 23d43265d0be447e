import numpy as np
import pytest

from dwellcam.analysis.learning.metrics import (
    assign_boxes,
    box_accuracy,
    correctly_boxed,
    learning_curve,
    mse,
    pixels_inside,
    plot_learning_curve,
    rank_accuracy,
    rank_correct,
)
from dwellcam.analysis.learning.regions import Region

SHAPE = (100, 200)


def rect_mask(x, y, w, h):
    m = np.zeros(SHAPE, bool)
    m[y : y + h, x : x + w] = True
    return m


A = rect_mask(10, 10, 40, 30)  # box (10, 10, 40, 30)
B = rect_mask(100, 50, 30, 30)  # box (100, 50, 30, 30)


def test_mse():
    assert mse([1.0, 2.0], [1.0, 4.0]) == 2.0
    with pytest.raises(ValueError):
        mse([1.0], [1.0, 2.0])


def test_pixels_inside_counts_clipped_boxes():
    np.testing.assert_array_equal(
        pixels_inside(A, np.array([[10, 10, 40, 30], [0, 0, 30, 20], [-5, -5, 500, 500]])),
        [1200, 20 * 10, 1200],
    )


def test_pixels_inside_equals_counting_every_pixel():
    """The integral image over the mask's bounding rectangle counts exactly what counting
    the mask's pixels in each box would, for boxes inside, across and outside the mask's
    rectangle and the image, and for an empty mask."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        mask = np.zeros((60, 90), bool)
        x, y = rng.integers(0, 80), rng.integers(0, 50)
        mask[y : y + rng.integers(1, 15), x : x + rng.integers(1, 15)] = True
        mask &= rng.random(mask.shape) < 0.7
        boxes = np.column_stack(
            [rng.integers(-20, 100, 30), rng.integers(-20, 70, 30), rng.integers(1, 60, (30, 2))]
        )
        expected = [
            int(mask[max(by, 0) : max(by + bh, 0), max(bx, 0) : max(bx + bw, 0)].sum())
            for bx, by, bw, bh in boxes
        ]
        np.testing.assert_array_equal(pixels_inside(mask, boxes), expected)
    np.testing.assert_array_equal(pixels_inside(np.zeros((5, 5), bool), [[0, 0, 5, 5]]), [0])


def test_tight_boxes_are_correct():
    assert correctly_boxed([(10, 10, 40, 30), (100, 50, 30, 30)], [A, B]).tolist() == [True, True]
    # Regions work as well as plain boxes.
    region = Region(box=(9, 9, 42, 32), contour=np.zeros((1, 2)), mask=np.ones((32, 42), bool))
    assert correctly_boxed([region], [A]).tolist() == [True]


def test_a_split_body_fails_box_accuracy():
    halves = [(10, 10, 20, 30), (30, 10, 20, 30)]  # each holds half of A
    assert correctly_boxed([*halves, (100, 50, 30, 30)], [A, B]).tolist() == [False, True]
    assert box_accuracy([([*halves, (100, 50, 30, 30)], [A, B])]) == 0.5


def test_whole_box_plus_fragment_fails_and_a_small_one_does_not():
    whole = (10, 10, 40, 30)
    assert not correctly_boxed([whole, (10, 10, 15, 30)], [A])[0]  # fragment: 37.5 % of A
    assert correctly_boxed([whole, (10, 10, 4, 30)], [A])[0]  # 10 %: below fragment_share


def test_a_box_missing_part_of_a_body_or_far_too_big_fails():
    assert not correctly_boxed([(10, 10, 38, 30)], [A])[0]  # 95 % of the pixels
    assert correctly_boxed([(10, 10, 40, 30)], [A])[0]
    assert not correctly_boxed([(0, 0, 200, 100)], [A])[0]  # contains A but IoU 0.06
    # One box over two bodies: neither is correctly boxed.
    assert correctly_boxed([(10, 10, 120, 70)], [A, B]).tolist() == [False, False]
    assert not correctly_boxed([], [A])[0]


def test_box_accuracy_averages_over_demonstrations():
    demos = [
        ([(10, 10, 40, 30), (100, 50, 30, 30)], [A, B]),  # 1.0
        ([(10, 10, 20, 30), (30, 10, 20, 30)], [A]),  # 0.0 (split)
        ([(100, 50, 30, 30)], [A, B]),  # 0.5 (A missed)
    ]
    assert box_accuracy(demos) == pytest.approx(0.5)


def test_rank_accuracy():
    boxes = [(10, 10, 40, 30), (100, 50, 30, 30), (150, 0, 20, 20)]
    assert assign_boxes(boxes, [A]) == [0]
    assert rank_correct(boxes, [0.9, 0.2, 0.1], [A])
    assert not rank_correct(boxes, [0.5, 0.7, 0.1], [A])
    assert not rank_correct(boxes, [0.5, 0.5, 0.1], [A])  # a tie is not "above"
    assert rank_correct(boxes, [0.8, 0.9, 0.1], [A, B])  # two targets above the third box
    assert not rank_correct(boxes, [0.8, 0.05, 0.1], [A, B])


def test_a_missed_target_fails_rank_accuracy():
    boxes = [(100, 50, 30, 30), (150, 0, 20, 20)]  # nothing touches A
    assert assign_boxes(boxes, [A]) == [None]
    assert not rank_correct(boxes, [0.9, 0.1], [A])
    demos = [
        ([(10, 10, 40, 30), (100, 50, 30, 30)], [0.9, 0.1], [A]),
        (boxes, [0.9, 0.1], [A]),
    ]
    assert rank_accuracy(demos) == 0.5


def test_split_target_is_assigned_its_larger_part():
    boxes = [(10, 10, 28, 30), (38, 10, 12, 30), (100, 50, 30, 30)]
    assert assign_boxes(boxes, [A]) == [0]
    # The smaller half is a non-target box; if it outscores the rest the ranking fails.
    assert rank_correct(boxes, [0.9, 0.3, 0.1], [A])
    assert not rank_correct(boxes, [0.9, 0.95, 0.1], [A])


def test_learning_curve_and_plot(tmp_path):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(125, 3))
    y = 0.5 + 0.2 * X[:, 0] + rng.normal(0, 0.05, 125)
    curve = learning_curve(
        X[:100], y[:100], X[100:], y[100:], sizes=[5, 20, 100], n_resamples=20, seed=1
    )
    assert curve.sizes.tolist() == [5, 20, 100]
    # More data: test error falls towards the noise floor (0.05^2), training error rises to it.
    assert curve.test_mse_mean[0] > curve.test_mse_mean[-1]
    assert curve.test_mse_mean[-1] == pytest.approx(0.0025, rel=0.6)
    assert curve.train_mse_mean[0] < curve.train_mse_mean[-1]
    assert curve.test_mse_std[-1] < 1e-12  # every re-sample of size 100 is the whole set
    assert curve.test_mse_std[0] > 0
    path = plot_learning_curve(curve, tmp_path / "curve.png", paper_test_mse=0.021)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["curve.png"]
    with pytest.raises(ValueError, match="sizes"):
        learning_curve(X[:10], y[:10], X[10:], y[10:], sizes=[20])


def test_box_accuracy_at_two_ious_tells_a_padded_box_from_a_tight_one():
    from dwellcam.analysis.learning.metrics import box_accuracy_at

    padded = [(4, 4, 52, 42)]  # A's box (40 x 30) padded by 6 px: IoU 0.55
    tight = [(10, 10, 40, 30)]
    result = box_accuracy_at([(padded, [A]), (tight, [A])], ious=(0.5, 0.7))
    assert result == {0.5: 1.0, 0.7: 0.5}


def test_a_distractor_without_a_box_of_its_own_fails_and_chance_level():
    from dwellcam.analysis.learning.metrics import chance_rank_accuracy, chance_rank_correct

    one_box_over_both = [(5, 5, 140, 90)]  # covers A and B
    assert rank_correct(one_box_over_both, [0.9], [A])  # the lenient rule passes it
    assert not rank_correct(one_box_over_both, [0.9], [A], [B])
    boxes = [(10, 10, 40, 30), (150, 0, 20, 20)]  # B missed
    assert not rank_correct(boxes, [0.9, 0.1], [A], [B])
    boxes = [(10, 10, 40, 30), (100, 50, 30, 30), (150, 0, 20, 20)]
    assert rank_correct(boxes, [0.9, 0.2, 0.1], [A], [B])
    assert chance_rank_correct(boxes, [A], [B]) == pytest.approx(1 / 3)
    assert chance_rank_correct(boxes, [A, B]) == pytest.approx(1 / 3)  # C(3, 2) orders
    assert chance_rank_correct(one_box_over_both, [A], [B]) == 0.0
    assert chance_rank_accuracy([(boxes, [A], [B]), (one_box_over_both, [A], [B])]) == (
        pytest.approx(1 / 6)
    )
