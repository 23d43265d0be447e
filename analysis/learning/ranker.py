"""The ranker: an elastic net from region features to labels (paper section IV-D).

The paper fits

    beta* = argmin_beta  sum_i (beta^T f_i - l_i)^2 + lambda ||beta||_2 + alpha ||beta||_1

and calls it an elastic net fitted with scikit-learn. The paper writes the L2 term unsquared;
an unsquared norm would make a different (group-lasso-like, non-elastic-net) estimator that
scikit-learn does not offer, so we read it as the elastic net's usual **squared** norm,
``lambda ||beta||_2^2``. scikit-learn's ElasticNet minimises

    1 / (2 n) ||y - X w||^2 + a r ||w||_1 + a (1 - r) / 2 ||w||_2^2,

so dividing the paper's objective by 2 n gives the same minimiser with

    a = (alpha + 2 lambda) / (2 n),    r = l1_ratio = alpha / (alpha + 2 lambda)

(`paper_to_sklearn`). Because n enters, (lambda, alpha) are kept in the paper's units and
mapped at each fit. With alpha = 0 the problem is ridge regression, fitted with sklearn's Ridge
(``||y - X w||^2 + lambda ||w||^2``, lambda unchanged); with both zero, ordinary least squares
(sklearn's coordinate descent is neither meant for nor accurate at r = 0 or a = 0). The paper's
reported values: experiment 1 lambda = 0.48, alpha = 0; 2: lambda = 1.33, alpha = 0; 3:
lambda = 0, alpha = 1e-25 (effectively least squares).

Two choices beyond the paper: features are standardised first (a Pipeline with
StandardScaler; the penalty then weighs every feature alike, which raw pixel counts in the
tens of thousands next to ratios near 1 would not), and an unpenalised intercept is fitted
(labels lie in (0, 1], not around 0). A constant feature gets scale 1 (sklearn) and
coefficient 0.

Hyper-parameters: the (lambda, alpha) pair with the lowest MSE on a random 20 % hold-out of the
training data (the paper's procedure), optionally holding out whole demonstrations
(GroupShuffleSplit on ``groups``, so a demonstration's regions are never on both sides); the
model is then refitted on all the training data.

Out-of-range features: a linear model extrapolates without bound, so one region whose
features lie far outside anything seen in training (a thin sliver at the shaded rim of a glossy
disc had a prediction of 12.8 for labels in [0, 1]) can outrank every real body. The ranker
keeps each feature's training range (min and max over the training rows) and `predict` clips
features to it first: inside the range nothing changes, beyond it the score is that of the
nearest edge of the range. Models saved before the range was kept (no ``feature_min`` /
``feature_max`` fields) do not clip.

Saved as a small JSON file (no pickle): coefficients, intercept, scaler mean and scale, the
features' training range, feature names and set, hyper-parameters, format version.
`Ranker.load` validates it.

Bad data: NaN / inf features or labels raise ValueError naming the columns (drop regions of
demonstrations without a dwell, whose labels are NaN, before fitting); constant labels raise
ValueError (there is nothing to rank; the fitted model would be a constant).
"""

import dataclasses
import json
import math
import warnings
from pathlib import Path

import numpy as np
import sklearn
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import ElasticNet, LinearRegression, Ridge
from sklearn.model_selection import GroupShuffleSplit, ShuffleSplit
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from dwellcam.analysis.common.config import Config, setting
from dwellcam.analysis.common.files import write_atomically
from dwellcam.analysis.learning.features import FEATURE_SETS

FORMAT = "dwellcam-ranker"
FORMAT_VERSION = 1

_OPTIONAL_ARRAYS = ("feature_min", "feature_max")
"""Per-feature fields a version-1 file may lack (saved before they were kept): then None."""


def paper_to_sklearn(lambda_l2: float, alpha_l1: float, n_samples: int) -> tuple[float, float]:
    """scikit-learn ElasticNet (alpha, l1_ratio) for the paper's (lambda, alpha) on n samples.

    Raises ValueError for alpha_l1 == 0 (use Ridge / least squares; see the module docstring).
    """
    if alpha_l1 <= 0:
        raise ValueError("alpha_l1 = 0 is ridge regression (or least squares), not ElasticNet")
    total = alpha_l1 + 2.0 * lambda_l2
    return total / (2.0 * n_samples), alpha_l1 / total


def make_pipeline(
    lambda_l2: float, alpha_l1: float, n_samples: int, *, max_iter: int = 100_000, tol=1e-4
) -> Pipeline:
    """StandardScaler + the estimator that minimises the paper's objective (module docstring)."""
    if not (math.isfinite(lambda_l2) and lambda_l2 >= 0):
        raise ValueError(f"lambda_l2 must be a finite number >= 0, got {lambda_l2!r}")
    if not (math.isfinite(alpha_l1) and alpha_l1 >= 0):
        raise ValueError(f"alpha_l1 must be a finite number >= 0, got {alpha_l1!r}")
    if alpha_l1 > 0:
        a, r = paper_to_sklearn(lambda_l2, alpha_l1, n_samples)
        model = ElasticNet(alpha=a, l1_ratio=r, max_iter=max_iter, tol=tol)
    elif lambda_l2 > 0:
        model = Ridge(alpha=lambda_l2)
    else:
        model = LinearRegression()
    return Pipeline([("scaler", StandardScaler()), ("model", model)])


def checked_fits():
    """scikit-learn without its per-call input and parameter checks, for the many small fits
    of a search or a learning curve on data checked once (`check_training_data`; the
    parameters by `make_pipeline`): the same numbers, about a third less time per fit (at
    100 samples the checks cost about as much as the fit)."""
    return sklearn.config_context(assume_finite=True, skip_parameter_validation=True)


@dataclasses.dataclass
class RankerConfig(Config):
    """Hyper-parameter grid (paper units) and hold-out settings."""

    lambdas: list[float] = setting(
        [0.0, 0.01, 0.03, 0.1, 0.3, 0.48, 1.0, 1.33, 3.0, 10.0, 30.0], min_length=1, low=0
    )
    """The paper's lambda (L2 weight) values tried."""
    alphas: list[float] = setting([0.0, 1e-4, 1e-3, 1e-2, 0.1, 1.0], min_length=1, low=0)
    """The paper's alpha (L1 weight) values tried."""
    holdout_fraction: float = setting(0.2, above=0, below=1)
    seed: int = 0
    max_iter: int = 100_000


@dataclasses.dataclass(frozen=True)
class HyperparameterSearch:
    lambda_l2: float
    alpha_l1: float
    holdout_mse: float
    table: tuple[tuple[float, float, float], ...]
    """(lambda, alpha, hold-out MSE) for every grid point."""


def check_training_data(
    X: np.ndarray, y: np.ndarray | None, feature_names: tuple[str, ...] | list[str]
) -> tuple[np.ndarray, np.ndarray | None]:
    """Float arrays X (n, F), y (n,), checked: shapes, finite values (errors name columns)."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != len(feature_names):
        raise ValueError(
            f"features must have shape (n, {len(feature_names)}) for {len(feature_names)} "
            f"feature names, got {X.shape}"
        )
    bad = ~np.isfinite(X)
    if bad.any():
        cols = [feature_names[j] for j in np.nonzero(bad.any(axis=0))[0]]
        raise ValueError(
            f"features have NaN or inf values in {int(bad.any(axis=1).sum())} rows, "
            f"columns {cols}; drop or fix those regions first"
        )
    if y is None:
        return X, None
    y = np.asarray(y, dtype=float).reshape(-1)
    if y.shape[0] != X.shape[0]:
        raise ValueError(f"labels have {y.shape[0]} values for {X.shape[0]} feature rows")
    if not np.all(np.isfinite(y)):
        raise ValueError(
            f"labels have {int((~np.isfinite(y)).sum())} NaN or inf values (regions of "
            "demonstrations without a dwell?); drop them before fitting"
        )
    return X, y


def select_hyperparameters(
    X: np.ndarray,
    y: np.ndarray,
    *,
    groups: np.ndarray | None = None,
    config: RankerConfig | None = None,
) -> HyperparameterSearch:
    """The grid point with the lowest MSE on one random hold-out (by group if groups given)."""
    config = (config or RankerConfig()).validate()
    X, y = check_training_data(X, y, [f"feature {j}" for j in range(np.shape(X)[-1])])
    n = X.shape[0]
    if groups is None:
        splitter = ShuffleSplit(
            n_splits=1, test_size=config.holdout_fraction, random_state=config.seed
        )
        train, hold = next(splitter.split(X))
    else:
        groups = np.asarray(groups).reshape(-1)
        if groups.shape[0] != n:
            raise ValueError(f"groups has {groups.shape[0]} values for {n} feature rows")
        if len(np.unique(groups)) < 2:
            raise ValueError("a grouped hold-out needs at least 2 demonstrations (groups)")
        splitter = GroupShuffleSplit(
            n_splits=1, test_size=config.holdout_fraction, random_state=config.seed
        )
        train, hold = next(splitter.split(X, groups=groups))
    if len(train) < 2 or len(hold) < 1:
        raise ValueError(f"too few samples ({n}) for a {config.holdout_fraction:.0%} hold-out")
    table = []
    for lam in config.lambdas:
        for alp in config.alphas:
            model = make_pipeline(lam, alp, len(train), max_iter=config.max_iter)
            with warnings.catch_warnings(), checked_fits():
                # A grid point that has not fully converged (tiny penalties on collinear
                # features, e.g. area and the colour counts) is still judged by its MSE.
                warnings.simplefilter("ignore", ConvergenceWarning)
                model.fit(X[train], y[train])
                mse = float(np.mean((model.predict(X[hold]) - y[hold]) ** 2))
            table.append((float(lam), float(alp), mse))
    best = min(table, key=lambda row: (row[2], -row[0], -row[1]))  # ties: more regularised
    return HyperparameterSearch(
        lambda_l2=best[0], alpha_l1=best[1], holdout_mse=best[2], table=tuple(table)
    )


class Ranker:
    """A fitted linear ranker: score = ((x - mean) / scale) . coef + intercept."""

    def __init__(
        self,
        *,
        feature_names,
        feature_set: str,
        coef,
        intercept: float,
        scaler_mean,
        scaler_scale,
        lambda_l2: float,
        alpha_l1: float,
        n_train: int = 0,
        holdout_mse: float | None = None,
        feature_min=None,
        feature_max=None,
    ):
        self.feature_names = tuple(str(n) for n in feature_names)
        self.feature_set = str(feature_set)
        self.coef = np.asarray(coef, dtype=float).reshape(-1)
        self.intercept = float(intercept)
        self.scaler_mean = np.asarray(scaler_mean, dtype=float).reshape(-1)
        self.scaler_scale = np.asarray(scaler_scale, dtype=float).reshape(-1)
        self.lambda_l2 = float(lambda_l2)
        self.alpha_l1 = float(alpha_l1)
        self.n_train = int(n_train)
        self.holdout_mse = None if holdout_mse is None else float(holdout_mse)
        if (feature_min is None) != (feature_max is None):
            raise ValueError("give both feature_min and feature_max, or neither")
        self.feature_min = None if feature_min is None else np.asarray(feature_min, float)
        self.feature_max = None if feature_max is None else np.asarray(feature_max, float)
        """Per feature, the smallest and largest training value (None: not known, no clip)."""

    @classmethod
    def fit(
        cls,
        X: np.ndarray,
        y: np.ndarray,
        *,
        feature_names,
        feature_set: str = "paper",
        lambda_l2: float | None = None,
        alpha_l1: float | None = None,
        groups: np.ndarray | None = None,
        config: RankerConfig | None = None,
    ) -> "Ranker":
        """Fits on (X, y); hyper-parameters by hold-out search unless both are given."""
        feature_names = tuple(feature_names)
        X, y = check_training_data(X, y, feature_names)
        if X.shape[0] < 2:
            raise ValueError(f"need at least 2 training samples, got {X.shape[0]}")
        if np.ptp(y) == 0:
            raise ValueError(
                f"labels are constant ({y[0]!r} for all {len(y)} samples): nothing to rank"
            )
        config = (config or RankerConfig()).validate()
        holdout_mse = None
        if lambda_l2 is None or alpha_l1 is None:
            search = select_hyperparameters(X, y, groups=groups, config=config)
            lambda_l2 = search.lambda_l2 if lambda_l2 is None else lambda_l2
            alpha_l1 = search.alpha_l1 if alpha_l1 is None else alpha_l1
            holdout_mse = search.holdout_mse
        pipeline = make_pipeline(lambda_l2, alpha_l1, X.shape[0], max_iter=config.max_iter)
        pipeline.fit(X, y)
        scaler, model = pipeline.named_steps["scaler"], pipeline.named_steps["model"]
        return cls(
            feature_names=feature_names,
            feature_set=feature_set,
            coef=model.coef_,
            intercept=float(model.intercept_),
            scaler_mean=scaler.mean_,
            scaler_scale=scaler.scale_,
            lambda_l2=lambda_l2,
            alpha_l1=alpha_l1,
            n_train=X.shape[0],
            holdout_mse=holdout_mse,
            feature_min=X.min(axis=0),
            feature_max=X.max(axis=0),
        )

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(n,) scores of feature rows X (n, F), each feature first clipped to its training
        range when that is known (module docstring, "Out-of-range features")."""
        X, _ = check_training_data(X, None, self.feature_names)
        if self.feature_min is not None:
            X = np.clip(X, self.feature_min, self.feature_max)
        return ((X - self.scaler_mean) / self.scaler_scale) @ self.coef + self.intercept

    # ------------------------------------------------------------------------- JSON
    def to_dict(self) -> dict:
        hyper = {"lambda_l2": self.lambda_l2, "alpha_l1": self.alpha_l1}
        if self.alpha_l1 > 0 and self.n_train > 0:
            a, r = paper_to_sklearn(self.lambda_l2, self.alpha_l1, self.n_train)
            hyper["sklearn"] = {"estimator": "ElasticNet", "alpha": a, "l1_ratio": r}
        elif self.lambda_l2 > 0:
            hyper["sklearn"] = {"estimator": "Ridge", "alpha": self.lambda_l2}
        else:
            hyper["sklearn"] = {"estimator": "LinearRegression"}
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "feature_set": self.feature_set,
            "feature_names": list(self.feature_names),
            "coef": self.coef.tolist(),
            "intercept": self.intercept,
            "scaler_mean": self.scaler_mean.tolist(),
            "scaler_scale": self.scaler_scale.tolist(),
            "hyperparameters": hyper,
            "n_train": self.n_train,
            "holdout_mse": self.holdout_mse,
            **(
                {}
                if self.feature_min is None
                else {
                    "feature_min": self.feature_min.tolist(),
                    "feature_max": self.feature_max.tolist(),
                }
            ),
        }

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "ranker") -> "Ranker":
        """Validates a dict as written by `to_dict` (errors name the source and field)."""

        def fail(message: str):
            raise ValueError(f"{source}: {message}")

        if not isinstance(data, dict):
            fail(f"expected a JSON object, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            fail(f"field 'format' must be {FORMAT!r}, got {data.get('format')!r}")
        version = data.get("format_version")
        if version != FORMAT_VERSION:
            fail(
                f"field 'format_version' is {version!r}; this dwellcam reads version "
                f"{FORMAT_VERSION} only"
            )
        names = data.get("feature_names")
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            fail("field 'feature_names' must be a non-empty list of strings")
        feature_set = data.get("feature_set")
        if not isinstance(feature_set, str):
            fail("field 'feature_set' must be a string")
        if feature_set in FEATURE_SETS and tuple(names) != FEATURE_SETS[feature_set]:
            fail(f"field 'feature_names' does not match feature set {feature_set!r}")

        def numbers(field: str, length: int | None) -> np.ndarray:
            value = data.get(field)
            if value is None and field in _OPTIONAL_ARRAYS:
                return None
            if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
            ):
                fail(f"field {field!r} must be a list of numbers")
            array = np.asarray(value, dtype=float)
            if length is not None and array.shape != (length,):
                fail(
                    f"field {field!r} must have {length} values (one per feature), got {len(value)}"
                )
            if not np.all(np.isfinite(array)):
                fail(f"field {field!r} must be finite")
            return array

        n = len(names)
        coef = numbers("coef", n)
        mean = numbers("scaler_mean", n)
        scale = numbers("scaler_scale", n)
        if np.any(scale <= 0):
            fail("field 'scaler_scale' must be > 0")
        low, high = numbers("feature_min", n), numbers("feature_max", n)
        if (low is None) != (high is None):
            fail("fields 'feature_min' and 'feature_max' come together")
        if low is not None and np.any(low > high):
            fail("field 'feature_min' must not exceed 'feature_max'")
        intercept = data.get("intercept")
        if not isinstance(intercept, (int, float)) or not math.isfinite(intercept):
            fail(f"field 'intercept' must be a finite number, got {intercept!r}")
        hyper = data.get("hyperparameters")
        if not isinstance(hyper, dict):
            fail("field 'hyperparameters' must be an object")
        lam, alp = hyper.get("lambda_l2"), hyper.get("alpha_l1")
        for key, v in (("lambda_l2", lam), ("alpha_l1", alp)):
            if not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                fail(f"field 'hyperparameters.{key}' must be a finite number >= 0, got {v!r}")
        n_train = data.get("n_train", 0)
        if not isinstance(n_train, int) or n_train < 0:
            fail(f"field 'n_train' must be an integer >= 0, got {n_train!r}")
        holdout = data.get("holdout_mse")
        if holdout is not None and not (isinstance(holdout, (int, float)) and holdout >= 0):
            fail(f"field 'holdout_mse' must be null or a number >= 0, got {holdout!r}")
        return cls(
            feature_names=names,
            feature_set=feature_set,
            coef=coef,
            intercept=intercept,
            scaler_mean=mean,
            scaler_scale=scale,
            lambda_l2=lam,
            alpha_l1=alp,
            n_train=n_train,
            holdout_mse=holdout,
            feature_min=low,
            feature_max=high,
        )

    def save(self, path: str | Path) -> None:
        """Writes JSON atomically (temporary file in the same folder, then rename)."""
        write_atomically(path, json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> "Ranker":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{path}: not a JSON ranker file: {error}") from error
        return cls.from_dict(data, source=str(path))
