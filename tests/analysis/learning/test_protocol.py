"""The protocol's splits and its fit on all demonstrations are independent tasks: run through
a `submit` (here a thread pool's, as a Dask client's would) they give exactly the serial
result."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from dwellcam.analysis.learning.experiments import DemoCandidates, run_protocol
from dwellcam.analysis.learning.features import feature_names
from dwellcam.analysis.learning.regions import Region
from dwellcam.analysis.learning.viewpoint_model import paper_pipeline

SIZE = (40, 60)


def _mask(box) -> np.ndarray:
    x, y, w, h = box
    mask = np.zeros(SIZE, bool)
    mask[y : y + h, x : x + w] = True
    return mask


def _demonstration(k: int, rng) -> DemoCandidates:
    """Three bodies, one box each; the target's (the first) features and label differ."""
    boxes = [(2 + 18 * i, 5 + (k % 3), 12, 10) for i in range(3)]
    masks = [_mask(b) for b in boxes]
    n_features = len(feature_names(paper_pipeline().features))
    features = rng.normal(size=(3, n_features))
    features[0, 0] += 2.0
    labels = np.clip(0.2 + 0.1 * features[:, 0] + 0.02 * rng.normal(size=3), 0.01, 1.0)
    regions = [
        Region(box=b, contour=np.zeros((0, 1, 2), np.int32), mask=np.ones((b[3], b[2]), bool))
        for b in boxes
    ]
    return DemoCandidates(
        name=f"demo{k}",
        experiment=1,
        regions=regions,
        features=features,
        labels=labels,
        body_masks=masks,
        target_masks=masks[:1],
        distractor_masks=masks[1:],
    )


def test_protocol_through_submit_equals_the_serial_one():
    rng = np.random.default_rng(5)
    demos = [_demonstration(k, rng) for k in range(30)]
    options = dict(n_splits=4, seed=2, n_resamples=3, n_train=40, n_test=12)
    serial = run_protocol(demos, paper_pipeline(), **options)
    with ThreadPoolExecutor(max_workers=2) as pool:
        parallel = run_protocol(demos, paper_pipeline(), submit=pool.submit, **options)
    assert parallel.row() == serial.row()
    assert len(parallel.splits) == 4
    assert parallel.model.ranker.to_dict() == serial.model.ranker.to_dict()
    assert parallel.baseline.label == serial.baseline.label
    np.testing.assert_array_equal(parallel.curve.test_mse_mean, serial.curve.test_mse_mean)
