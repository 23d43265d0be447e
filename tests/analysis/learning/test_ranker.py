import json

import numpy as np
import pytest
from sklearn.linear_model import ElasticNet

from dwellcam.analysis.learning.features import feature_names
from dwellcam.analysis.learning.ranker import (
    FORMAT_VERSION,
    Ranker,
    RankerConfig,
    make_pipeline,
    paper_to_sklearn,
    select_hyperparameters,
)

NAMES = feature_names("paper")


def data(n=60, seed=0, noise=0.02):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, len(NAMES))) * [1e4, 300, 0.3, 20, 5e3, 5e3, 5e3] + [
        3e4,
        700,
        1.0,
        150,
        1e4,
        1e3,
        1e4,
    ]
    z = (X[:, 6] - 1e4) / 5e3  # labels follow the blue count
    y = 1 / (1 + np.exp(-2 * z)) + rng.normal(0, noise, n)
    return X, y


def paper_objective(beta, b0, X, y, lam, alp):
    r = X @ beta + b0 - y
    return r @ r + lam * beta @ beta + alp * np.abs(beta).sum()


def test_mapping_minimises_the_papers_objective():
    X, y = data()
    Xs = (X - X.mean(0)) / X.std(0)
    lam, alp = 0.7, 0.4
    a, r = paper_to_sklearn(lam, alp, len(y))
    assert a == pytest.approx((alp + 2 * lam) / (2 * len(y))) and r == pytest.approx(alp / 1.8)
    model = ElasticNet(alpha=a, l1_ratio=r, tol=1e-12, max_iter=100000).fit(Xs, y)
    best = paper_objective(model.coef_, model.intercept_, Xs, y, lam, alp)
    rng = np.random.default_rng(1)
    for _ in range(200):  # no nearby point does better
        d = rng.normal(0, 1e-3, Xs.shape[1])
        assert paper_objective(model.coef_ + d, model.intercept_, Xs, y, lam, alp) >= best - 1e-9
    # alpha = 0: ridge with the same lambda minimises it too.
    ridge = make_pipeline(lam, 0.0, len(y)).fit(X, y).named_steps["model"]
    best = paper_objective(ridge.coef_, ridge.intercept_, Xs, y, lam, 0.0)
    d = rng.normal(0, 1e-3, Xs.shape[1])
    assert paper_objective(ridge.coef_ + d, ridge.intercept_, Xs, y, lam, 0.0) > best
    with pytest.raises(ValueError, match="ridge"):
        paper_to_sklearn(1.0, 0.0, 10)


def test_fit_predicts_and_ranks():
    X, y = data()
    ranker = Ranker.fit(X, y, feature_names=NAMES)
    assert ranker.holdout_mse is not None and ranker.holdout_mse < 0.01
    Xt, yt = data(seed=5)
    assert np.mean((ranker.predict(Xt) - yt) ** 2) < 0.01
    # Same predictions as the sklearn pipeline fitted with the selected hyper-parameters (on
    # features clipped to the training range, see the next test).
    pipe = make_pipeline(ranker.lambda_l2, ranker.alpha_l1, len(y)).fit(X, y)
    inside = np.clip(Xt, X.min(axis=0), X.max(axis=0))
    np.testing.assert_allclose(ranker.predict(Xt), pipe.predict(inside), rtol=1e-9, atol=1e-12)


def test_out_of_range_features_are_clipped_to_the_training_range(tmp_path):
    X, y = data()
    ranker = Ranker.fit(X, y, feature_names=NAMES, lambda_l2=0.0, alpha_l1=0.0)
    np.testing.assert_array_equal(ranker.feature_min, X.min(axis=0))
    np.testing.assert_array_equal(ranker.feature_max, X.max(axis=0))
    # Inside the range nothing changes: the training rows score as the plain linear model.
    pipe = make_pipeline(0.0, 0.0, len(y)).fit(X, y)
    np.testing.assert_allclose(ranker.predict(X), pipe.predict(X), rtol=1e-9, atol=1e-12)
    # A row far outside in the feature the labels follow (like the sliver whose features were
    # far outside the training range): the linear model alone extrapolates far beyond every
    # label; clipped, the row scores as the range's edge, near the labels' range.
    edge = X[np.argmax(y)].copy()
    wild = edge.copy()
    wild[6] = X[:, 6].max() + 100 * X[:, 6].std()
    edge[6] = X[:, 6].max()
    assert pipe.predict(wild[None])[0] > 10 * y.max()
    assert ranker.predict(wild[None])[0] == pytest.approx(ranker.predict(edge[None])[0])
    assert ranker.predict(wild[None])[0] < 2 * y.max()
    # The range survives the JSON round trip; a file saved without it loads and does not clip.
    path = tmp_path / "ranker.json"
    ranker.save(path)
    assert Ranker.load(path).predict(wild[None])[0] == ranker.predict(wild[None])[0]
    old = json.loads(path.read_text())
    del old["feature_min"], old["feature_max"]
    path.write_text(json.dumps(old))
    unclipped = Ranker.load(path)
    assert unclipped.feature_min is None
    assert unclipped.predict(wild[None])[0] == pytest.approx(pipe.predict(wild[None])[0])


def test_hyperparameters_by_holdout_and_by_group():
    X, y = data(n=80)
    config = RankerConfig(lambdas=[0.0, 1.0, 1e6], alphas=[0.0, 1e3])
    search = select_hyperparameters(X, y, config=config)
    assert len(search.table) == 6
    assert search.holdout_mse == min(row[2] for row in search.table)
    assert search.lambda_l2 != 1e6 and search.alpha_l1 == 0.0  # huge penalties predict the mean
    groups = np.repeat(np.arange(20), 4)
    grouped = select_hyperparameters(X, y, groups=groups, config=config)
    assert grouped.alpha_l1 == 0.0
    with pytest.raises(ValueError, match="2 demonstrations"):
        select_hyperparameters(X, y, groups=np.zeros(80))


def test_json_round_trip_gives_the_same_predictions(tmp_path):
    X, y = data()
    ranker = Ranker.fit(X, y, feature_names=NAMES, lambda_l2=0.48, alpha_l1=0.01)
    path = tmp_path / "ranker.json"
    ranker.save(path)
    loaded = Ranker.load(path)
    Xt, _ = data(seed=9)
    np.testing.assert_array_equal(loaded.predict(Xt), ranker.predict(Xt))
    assert loaded.feature_names == NAMES and loaded.feature_set == "paper"
    saved = json.loads(path.read_text())
    assert saved["format_version"] == FORMAT_VERSION
    assert saved["hyperparameters"]["sklearn"]["estimator"] == "ElasticNet"
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def write(tmp_path, data):
    path = tmp_path / "model.json"
    path.write_text(json.dumps(data))
    return path


def test_load_refuses_bad_files(tmp_path):
    X, y = data()
    good = Ranker.fit(X, y, feature_names=NAMES, lambda_l2=1.0, alpha_l1=0.0).to_dict()
    with pytest.raises(ValueError, match=r"format_version' is 2; this dwellcam reads version 1"):
        Ranker.load(write(tmp_path, {**good, "format_version": 2}))
    with pytest.raises(ValueError, match="'coef' must have 7 values"):
        Ranker.load(write(tmp_path, {**good, "coef": good["coef"][:3]}))
    bad = {**good, "scaler_mean": [*good["scaler_mean"][:-1], "x"]}
    with pytest.raises(ValueError, match="scaler_mean"):
        Ranker.load(write(tmp_path, bad))
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(good).replace(str(good["intercept"]), "NaN"))
    with pytest.raises(ValueError, match="intercept"):
        Ranker.load(path)
    with pytest.raises(ValueError, match="scaler_scale' must be > 0"):
        Ranker.load(write(tmp_path, {**good, "scaler_scale": [0.0] * 7}))
    with pytest.raises(ValueError, match="format"):
        Ranker.load(write(tmp_path, {**good, "format": "pickle"}))
    with pytest.raises(ValueError, match="does not match feature set"):
        Ranker.load(write(tmp_path, {**good, "feature_set": "extended"}))
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a JSON ranker file"):
        Ranker.load(tmp_path / "junk.json")


def test_constant_labels_and_nan_features_raise():
    X, y = data()
    with pytest.raises(ValueError, match="labels are constant"):
        Ranker.fit(X, np.full(len(y), 0.3), feature_names=NAMES)
    X_nan = X.copy()
    X_nan[3, 2] = np.nan
    X_nan[7, 2] = np.inf
    with pytest.raises(ValueError, match=r"2 rows, columns \['height_width_ratio'\]"):
        Ranker.fit(X_nan, y, feature_names=NAMES)
    y_nan = y.copy()
    y_nan[0] = np.nan
    with pytest.raises(ValueError, match="labels have 1 NaN"):
        Ranker.fit(X, y_nan, feature_names=NAMES)
    ranker = Ranker.fit(X, y, feature_names=NAMES, lambda_l2=1.0, alpha_l1=0.0)
    with pytest.raises(ValueError, match="NaN"):
        ranker.predict(X_nan)
    with pytest.raises(ValueError, match=r"shape \(n, 7\)"):
        ranker.predict(X[:, :3])


def test_a_constant_feature_gets_no_weight():
    X, y = data()
    X[:, 0] = 5.0
    ranker = Ranker.fit(X, y, feature_names=NAMES, lambda_l2=0.1, alpha_l1=0.01)
    assert ranker.coef[0] == 0.0 and ranker.scaler_scale[0] == 1.0
    assert np.all(np.isfinite(ranker.predict(X)))


def test_ranker_config_yaml_round_trip_and_validation(tmp_path):
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    config = RankerConfig(lambdas=[0.0, 0.48], alphas=[0.0], holdout_fraction=0.25)
    path = tmp_path / "ranker.yaml"
    path.write_text(yaml_dump_typed(config))
    assert yaml_load_typed(schema=RankerConfig, filename=str(path)) == config
    with pytest.raises(ValueError, match="holdout_fraction"):
        RankerConfig(holdout_fraction=1.0).validate()
    with pytest.raises(ValueError, match="lambdas"):
        RankerConfig(lambdas=[-1.0]).validate()
