"""The paper's evaluation protocol (section VI) on a dataset of demonstrations.

For every demonstration: region proposals on its first left image are the *candidate
viewpoints*; each is tracked through the recorded platform poses and scored (dwell filter,
gamma*, label = exp(-gamma*); analysis/learning/scoring.py); its features are computed
(analysis/learning/features.py). Candidates of demonstrations without any dwell have no label and
are dropped (counted in `ExperimentResult.unlabelled`).

Split: as the paper, 100 training and 25 test candidate viewpoints. We split by whole
demonstrations (rank accuracy is per test demonstration, so a test demonstration's candidates
must all be in the test set): demonstrations, shuffled with the seed, go to the test set until
it holds at least `n_test` candidates, then to the training set until it holds at least
`n_train`; the exact counts are reported.

Metrics (analysis/learning/metrics.py): MSE of the labels on the training and test candidates; box
accuracy and rank accuracy on the test demonstrations, against the simulation's ground truth;
learning curves of train/test MSE over training-set sizes with re-sampling (the paper's
figures 6, 7 and 9). Beside the ranker's rank accuracy, every split reports two baselines on
the same test demonstrations: chance level (random scores) and the best single raw feature,
chosen on the training split (analysis/learning/baselines.py).
"""

import dataclasses
import math

import numpy as np

from dwellcam.analysis.camera.lens import undistort_pixels
from dwellcam.analysis.demonstrations.dataset import Demonstration
from dwellcam.analysis.learning.baselines import SingleFeature, best_single_feature
from dwellcam.analysis.learning.features import feature_names
from dwellcam.analysis.learning.intervals import bootstrap_interval, wilson_interval
from dwellcam.analysis.learning.metrics import (
    LearningCurve,
    box_accuracy,
    chance_rank_accuracy,
    demonstration_box_accuracy,
    learning_curve,
    mse,
    rank_accuracy,
)
from dwellcam.analysis.learning.ranker import Ranker
from dwellcam.analysis.learning.regions import Region
from dwellcam.analysis.learning.scoring import score_regions
from dwellcam.analysis.learning.viewpoint_model import Pipeline, ViewpointModel

PAPER_RESULTS = {
    # experiment: (box accuracy, rank accuracy, test MSE, train MSE) after 100 training points
    1: (0.80, 1.00, 0.021, 0.021),
    2: (0.708, 1.00, 0.017, 0.016),
    3: (0.705, 0.90, 0.021, 0.021),
}

HARD_SCENES = "hard_phantoms"
"""The scene preset of the experiment with the person-like expert: scene_generators'
``hard_phantoms`` (the ``hard`` preset's light, gloss, texture and camera ranges with the
hard-phantom options: touching, border-cut bodies, an instrument shaft, a wet curved slab,
vessels and stains, working distance; the task decides shapes and colours,
analysis/twin/task_scenes.py)."""


@dataclasses.dataclass(frozen=True)
class ExperimentDefinition:
    """What an experiment records: its scenes (analysis/twin/task_scenes.py, one of the scene
    generator's presets) and its expert (analysis/demonstrations/expert.py presets)."""

    number: int
    title: str
    scenes: str
    """Scene-generator preset (analysis/twin/scene_generators.py `preset`)."""
    expert: str
    """Expert preset (analysis/demonstrations/expert.py `expert_preset`)."""
    demos: int
    """Demonstrations recorded for the protocol: enough for 125 labelled candidates with
    margin."""

    @property
    def paper(self) -> tuple | None:
        """The paper's figures (box, rank, test MSE, train MSE), for experiments 1-3."""
        return PAPER_RESULTS.get(self.number)


EXPERIMENTS = {
    e.number: e
    for e in (
        ExperimentDefinition(1, "the blue disc among yellow ones", "paper", "ideal", 56),
        ExperimentDefinition(2, "every blue disc among yellow ones", "paper", "ideal", 32),
        ExperimentDefinition(3, "the disc among rectangles", "paper", "ideal", 48),
        # Beyond the paper: tasks that need learning (no single feature decides them).
        ExperimentDefinition(
            4,
            "conjunction: the blue disc among blue rectangles and yellow / orange discs",
            "paper",
            "ideal",
            40,
        ),
        ExperimentDefinition(5, "size: the largest of same-coloured discs", "paper", "ideal", 48),
        ExperimentDefinition(
            6, "conjunction, person-like expert, hard scenes", HARD_SCENES, "expert", 44
        ),
    )
}
"""Experiments 1-3 are the paper's; 4-6 (analysis/twin/task_scenes.py) need learning:
experiment 4 is decided by the conjunction of colour and shape only, 5 by size only, 6 is 4
with the person-like expert on hard scenes."""


@dataclasses.dataclass
class DemoCandidates:
    """The candidate viewpoints of one demonstration under one pipeline."""

    name: str
    experiment: int | None
    regions: list[Region]
    features: np.ndarray
    """(N, F)."""
    labels: np.ndarray
    """(N,) exp(-gamma*), NaN without a dwell."""
    body_masks: list[np.ndarray]
    """Ground truth: every body's mask in the first image."""
    target_masks: list[np.ndarray]
    """Ground truth: the targets' masks."""
    distractor_masks: list[np.ndarray] = dataclasses.field(default_factory=list)
    """Ground truth: the other bodies' masks."""

    @property
    def boxes(self) -> list[tuple[int, int, int, int]]:
        return [r.box for r in self.regions]

    @property
    def labelled(self) -> bool:
        return len(self.regions) > 0 and bool(np.all(np.isfinite(self.labels)))


def extract_candidates(demo: Demonstration, pipeline: Pipeline) -> DemoCandidates:
    """Proposals, labels and features of one demonstration."""
    regions = pipeline.propose(demo.left)
    if regions:
        centroids = undistort_pixels(
            pipeline.centroids(regions), K=demo.K, distortion=demo.distortion
        )  # the recording's calibration: a distorting lens's pixels to pinhole ones
        scored = score_regions(
            centroids,
            times=demo.times,
            X_BP=demo.X_BP,
            K=demo.K,
            X_WC=demo.X_WC,
            plane_height_W=demo.plane_height_W,
            config=pipeline.scoring,
        )
        labels = scored.labels
        features = pipeline.describe(demo.left, regions)
    else:
        labels = np.zeros(0)
        features = np.zeros((0, len(feature_names(pipeline.features))))
    return DemoCandidates(
        name=demo.name,
        experiment=demo.meta.get("experiment"),
        regions=regions,
        features=features,
        labels=labels,
        body_masks=[b.mask for b in demo.bodies if b.mask is not None],
        target_masks=[b.mask for b in demo.bodies if b.is_target and b.mask is not None],
        distractor_masks=[b.mask for b in demo.bodies if not b.is_target and b.mask is not None],
    )


def split_by_demonstration(
    demos: list[DemoCandidates], *, n_train: int, n_test: int, seed: int
) -> tuple[list[DemoCandidates], list[DemoCandidates]]:
    """(train, test) demonstrations holding >= n_train and >= n_test candidates (see module)."""
    order = np.random.default_rng(seed).permutation(len(demos))
    train, test = [], []
    n_tr = n_te = 0
    for index in order:
        demo = demos[index]
        if n_te < n_test:
            test.append(demo)
            n_te += len(demo.regions)
        elif n_tr < n_train:
            train.append(demo)
            n_tr += len(demo.regions)
    if n_te < n_test or n_tr < n_train:
        raise ValueError(
            f"not enough labelled candidates: {n_tr + n_te} in {len(demos)} demonstrations, "
            f"the protocol needs {n_train} + {n_test}; record more demonstrations"
        )
    return train, test


def stack(demos: list[DemoCandidates]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, y, groups) over demonstrations (groups: demonstration index)."""
    X = np.vstack([d.features for d in demos])
    y = np.concatenate([d.labels for d in demos])
    groups = np.concatenate([np.full(len(d.labels), i) for i, d in enumerate(demos)])
    return X, y, groups


@dataclasses.dataclass
class ExperimentResult:
    pipeline: str
    n_demonstrations: int
    unlabelled: int
    """Demonstrations dropped: no proposals, or no dwell (no labels)."""
    n_train: int
    n_test: int
    n_test_demonstrations: int
    lambda_l2: float
    alpha_l1: float
    mse_train: float
    mse_test: float
    box_accuracy: float
    rank_accuracy: float
    curve: LearningCurve | None
    model: ViewpointModel
    chance_rank_accuracy: float = math.nan
    """Rank accuracy of random scores on the same test demonstrations."""
    best_feature: str = ""
    """The best single feature chosen on the training split, with its sign (+ larger first)."""
    best_feature_rank_accuracy: float = math.nan
    """Its rank accuracy on the test demonstrations."""

    def row(self) -> dict:
        return {
            "pipeline": self.pipeline,
            "box_accuracy": self.box_accuracy,
            "rank_accuracy": self.rank_accuracy,
            "chance_rank_accuracy": self.chance_rank_accuracy,
            "best_feature": self.best_feature,
            "best_feature_rank_accuracy": self.best_feature_rank_accuracy,
            "mse_test": self.mse_test,
            "mse_train": self.mse_train,
            "lambda": self.lambda_l2,
            "alpha": self.alpha_l1,
            "n_train": self.n_train,
            "n_test": self.n_test,
            "n_test_demonstrations": self.n_test_demonstrations,
            "n_demonstrations": self.n_demonstrations,
            "unlabelled": self.unlabelled,
        }


def fit_model(
    pipeline: Pipeline, demos: list[DemoCandidates], *, meta: dict | None = None
) -> ViewpointModel:
    """The pipeline's ranker fitted on labelled demonstrations (hyper-parameters by the
    hold-out search; grouped by demonstration when the pipeline says so)."""
    X, y, groups = stack(demos)
    ranker = Ranker.fit(
        X,
        y,
        feature_names=feature_names(pipeline.features),
        feature_set=pipeline.features,
        groups=groups if pipeline.grouped_holdout else None,
        config=pipeline.ranker,
    )
    return ViewpointModel(pipeline=pipeline, ranker=ranker, meta=dict(meta or {}))


def training_meta(demos: list[DemoCandidates]) -> dict:
    """The model file's record of its training data."""
    experiments = sorted({d.experiment for d in demos if d.experiment is not None})
    return {
        "experiments": experiments,
        "demonstrations": len(demos),
        "candidates": int(sum(len(d.labels) for d in demos)),
    }


def ranked(demos: list[DemoCandidates], score) -> float:
    """Rank accuracy of scores `score(features)` on demonstrations (the strict metric: a
    distractor without a box of its own fails the demonstration)."""
    rows = []
    for d in demos:
        scores = score(d.features) if len(d.regions) else np.zeros(0)
        rows.append((d.boxes, scores, d.target_masks, d.distractor_masks))
    return rank_accuracy(rows)


def chance_level(demos: list[DemoCandidates]) -> float:
    """Rank accuracy that random scores reach on these demonstrations, in expectation."""
    return chance_rank_accuracy([(d.boxes, d.target_masks, d.distractor_masks) for d in demos])


def single_feature_baseline(pipeline: Pipeline, train: list[DemoCandidates]) -> SingleFeature:
    """The best single feature on the training demonstrations (analysis/learning/baselines)."""
    return best_single_feature(
        [(d.features, d.labels) for d in train if d.labelled], feature_names(pipeline.features)
    )


def evaluate_model(model: ViewpointModel, demos: list[DemoCandidates]) -> dict:
    """MSE, box accuracy, rank accuracy and its chance level of a model on demonstrations'
    candidates."""
    scored = [
        (d, model.ranker.predict(d.features) if len(d.regions) else np.zeros(0)) for d in demos
    ]
    labelled = [(d, s) for d, s in scored if d.labelled]
    result = {
        "box_accuracy": box_accuracy([(d.boxes, d.body_masks) for d in demos]),
        "rank_accuracy": ranked(demos, model.ranker.predict),
        "chance_rank_accuracy": chance_level(demos),
        "mse": math.nan,
    }
    if labelled:
        result["mse"] = mse(
            np.concatenate([d.labels for d, _ in labelled]),
            np.concatenate([s for _, s in labelled]),
        )
    return result


def run_experiment(
    demos: list[Demonstration] | list[DemoCandidates],
    pipeline: Pipeline,
    *,
    n_train: int = 100,
    n_test: int = 25,
    seed: int = 0,
    curve_sizes: list[int] | None = None,
    n_resamples: int = 20,
) -> ExperimentResult:
    """The paper's protocol with one pipeline (see the module docstring)."""
    candidates = [
        d if isinstance(d, DemoCandidates) else extract_candidates(d, pipeline) for d in demos
    ]
    labelled = [d for d in candidates if d.labelled]
    train, test = split_by_demonstration(labelled, n_train=n_train, n_test=n_test, seed=seed)
    model = fit_model(pipeline, train, meta=training_meta(train))
    X_train, y_train, _ = stack(train)
    X_test, y_test, _ = stack(test)
    metrics = evaluate_model(model, test)
    baseline = single_feature_baseline(pipeline, train)
    curve = None
    if curve_sizes is None:
        curve_sizes = sorted({max(5, round(len(y_train) * f)) for f in np.linspace(0.1, 1.0, 10)})
    curve_sizes = [s for s in curve_sizes if 2 <= s <= len(y_train)]
    if curve_sizes and n_resamples > 0:
        curve = learning_curve(
            X_train,
            y_train,
            X_test,
            y_test,
            sizes=curve_sizes,
            n_resamples=n_resamples,
            lambda_l2=model.ranker.lambda_l2,
            alpha_l1=model.ranker.alpha_l1,
            seed=seed,
        )
    return ExperimentResult(
        pipeline=pipeline.name,
        n_demonstrations=len(candidates),
        unlabelled=len(candidates) - len(labelled),
        n_train=len(y_train),
        n_test=len(y_test),
        n_test_demonstrations=len(test),
        lambda_l2=model.ranker.lambda_l2,
        alpha_l1=model.ranker.alpha_l1,
        mse_train=mse(y_train, model.ranker.predict(X_train)),
        mse_test=mse(y_test, model.ranker.predict(X_test)),
        box_accuracy=metrics["box_accuracy"],
        rank_accuracy=metrics["rank_accuracy"],
        curve=curve,
        model=model,
        chance_rank_accuracy=metrics["chance_rank_accuracy"],
        best_feature=baseline.label,
        best_feature_rank_accuracy=ranked(test, baseline.score),
    )


@dataclasses.dataclass
class ProtocolResult:
    """The protocol repeated over random splits (the paper reports one split, whose small
    test set - 25 candidates are 3 to 10 demonstrations - makes its figures coarse)."""

    pipeline: str
    splits: list[ExperimentResult]
    box_accuracy_all: float
    """Box accuracy over every recorded demonstration (proposals need no training)."""
    model: ViewpointModel
    """Fitted on every labelled demonstration (the model to use on new scenes)."""
    baseline: SingleFeature | None = None
    """The best single feature on every labelled demonstration (the baseline on new scenes)."""

    def mean(self, field: str) -> float:
        return float(np.mean([getattr(r, field) for r in self.splits]))

    def std(self, field: str) -> float:
        return float(np.std([getattr(r, field) for r in self.splits]))

    @property
    def curve(self) -> LearningCurve | None:
        """The first split's learning curve."""
        return self.splits[0].curve

    def row(self) -> dict:
        first = self.splits[0].row()
        row = {
            "pipeline": self.pipeline,
            "splits": len(self.splits),
            "box_accuracy_all_demonstrations": self.box_accuracy_all,
        }
        for field in (
            "box_accuracy",
            "rank_accuracy",
            "chance_rank_accuracy",
            "best_feature_rank_accuracy",
            "mse_test",
            "mse_train",
        ):
            row[field] = self.mean(field)
            row[f"{field}_std"] = self.std(field)
            row[f"{field}_per_split"] = [getattr(r, field) for r in self.splits]
        for key in ("n_train", "n_test", "n_test_demonstrations", "n_demonstrations", "unlabelled"):
            row[key] = first[key]
        row["lambda_alpha_per_split"] = [(r.lambda_l2, r.alpha_l1) for r in self.splits]
        row["best_feature_per_split"] = [r.best_feature for r in self.splits]
        return row

    @property
    def best_features(self) -> str:
        """The single features chosen over the splits, most frequent first ("f x3, g x1")."""
        names = [r.best_feature for r in self.splits]
        counts = {n: names.count(n) for n in dict.fromkeys(names)}
        ordered = sorted(counts, key=lambda n: -counts[n])
        return ", ".join(n if counts[n] == 1 else f"{n} x{counts[n]}" for n in ordered)


class _Done:
    """A result computed here, shaped like a future (`result()`)."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def _run_here(function, *args, **kwargs) -> _Done:
    return _Done(function(*args, **kwargs))


def fit_on_all(candidates: list[DemoCandidates], pipeline: Pipeline) -> dict:
    """The protocol's figures over every demonstration: box accuracy (proposals need no
    training), the model and the best single feature fitted on every labelled one
    (`ProtocolResult`'s fields)."""
    labelled = [d for d in candidates if d.labelled]
    return {
        "box_accuracy_all": box_accuracy([(d.boxes, d.body_masks) for d in candidates]),
        "model": fit_model(pipeline, labelled, meta=training_meta(labelled)),
        "baseline": single_feature_baseline(pipeline, labelled),
    }


def run_protocol(
    demos: list[Demonstration] | list[DemoCandidates],
    pipeline: Pipeline,
    *,
    n_splits: int = 10,
    seed: int = 0,
    n_resamples: int = 20,
    n_train: int = 100,
    n_test: int = 25,
    submit=None,
) -> ProtocolResult:
    """`run_experiment` over n_splits random splits (seeds seed, seed + 1, ...; the learning
    curve on the first only), box accuracy over all demonstrations, and the model fitted on
    all labelled demonstrations (`fit_on_all`).

    These n_splits + 1 parts are independent and deterministic: `submit(function, *args,
    **kwargs)`, returning a future (`result()`), runs them elsewhere, e.g. a Dask client's
    (diagrams/reproduction.py), with `demos` then the candidates or anything `submit`
    resolves to them (a Dask future of the list); None: here, one after another. The result
    is the same either way."""
    if submit is None:
        demos = [
            d if isinstance(d, DemoCandidates) else extract_candidates(d, pipeline) for d in demos
        ]
        submit = _run_here
    splits = [
        submit(
            run_experiment,
            demos,
            pipeline,
            n_train=n_train,
            n_test=n_test,
            seed=seed + k,
            n_resamples=n_resamples if k == 0 else 0,
        )
        for k in range(n_splits)
    ]
    whole = submit(fit_on_all, demos, pipeline)
    return ProtocolResult(
        pipeline=pipeline.name, splits=[s.result() for s in splits], **whole.result()
    )


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A figure with its 95 % interval and what it is over."""

    value: float
    low: float
    high: float
    n: int
    """Demonstrations it is over."""

    def row(self) -> dict:
        return {"value": self.value, "low": self.low, "high": self.high, "n": self.n}


def evaluate_held_out(
    model: ViewpointModel, baseline: SingleFeature | None, demos: list[DemoCandidates]
) -> dict[str, Estimate]:
    """Rank accuracy (Wilson interval), box accuracy and MSE (bootstrap over
    demonstrations), the best single feature's rank accuracy (Wilson) and chance level, of a
    model on held-out demonstrations."""
    n = len(demos)
    if n == 0:
        raise ValueError("evaluate_held_out needs demonstrations")

    def correct(score) -> np.ndarray:
        return np.array([ranked([d], score) for d in demos])

    def proportion(hits: np.ndarray) -> Estimate:
        return Estimate(float(hits.mean()), *wilson_interval(int(hits.sum()), n), n)

    out = {"rank_accuracy": proportion(correct(model.ranker.predict))}
    if baseline is not None:
        out["best_feature_rank_accuracy"] = proportion(correct(baseline.score))
    chance = np.array([chance_level([d]) for d in demos])
    out["chance_rank_accuracy"] = Estimate(
        float(chance.mean()), *bootstrap_interval(lambda i: chance[i].mean(), n), n
    )
    shares = np.array([demonstration_box_accuracy(d.boxes, d.body_masks) for d in demos])
    out["box_accuracy"] = Estimate(
        float(shares.mean()), *bootstrap_interval(lambda i: shares[i].mean(), n), n
    )
    labelled = [d for d in demos if d.labelled]
    if labelled:
        sse = np.array(
            [np.sum((d.labels - model.ranker.predict(d.features)) ** 2) for d in labelled]
        )
        count = np.array([len(d.labels) for d in labelled])
        out["mse"] = Estimate(
            float(sse.sum() / count.sum()),
            *bootstrap_interval(lambda i: sse[i].sum() / count[i].sum(), len(labelled)),
            len(labelled),
        )
    return out
